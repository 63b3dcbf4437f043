"""Scene SDF (boxes, planes), the flat-attitude VJP and the whole-body collision penalty."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.planning import jitswitch
from pipeline.planning.bounds import ClearanceBounds
from pipeline.planning.collision import (
    CollisionPenalty,
    clearances,
    flat_rotation_vjp,
    sphere_centers,
)
from pipeline.planning.poly import PolyTrajectory
from pipeline.planning.sdf import OrientedBox, Plane, SceneGeometry, quat_to_matrix
from pipeline.robot import flatness
from pipeline.robot.kinematics import forward_kinematics
from pipeline.robot.params import DEFAULT_PARAMS
from tests.planning.helpers import assert_grad_close, central_diff
from tests.planning.test_penalties import check_penalty_gradients


def _scene(rng) -> SceneGeometry:
    return SceneGeometry(
        [
            OrientedBox(
                [0.3, 0.2, 0.0], quat_to_matrix(rng.normal(size=4)), [0.3, 0.2, 0.4], "crate"
            ),
            OrientedBox.from_pose([-0.4, 0.0, -0.3], [1, 0, 0, 0], [0.2, 0.5, 0.1], "shelf"),
        ],
        [Plane([0, 0, 1], -0.6, "floor")],
    )


def test_box_distance_values():
    box = OrientedBox([1.0, 0.0, 0.0], np.eye(3), [0.5, 0.2, 0.1], "b")
    scene = SceneGeometry([box], [Plane([0, 0, 2.0], 0.0, "floor")])
    pts = np.array([[2.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.8, 0.6, 0.0], [1.0, 0.0, -0.5]])
    d = scene.signed_distance(pts)
    np.testing.assert_allclose(d[:, 0], [0.5, -0.1, 0.5, 0.4])
    np.testing.assert_allclose(d[:, 1], pts[:, 2])  # plane normal normalised
    assert scene.names == ("b", "floor")


@pytest.mark.parametrize("jit", [True, False], ids=["kernels", "numpy"])
def test_sdf_gradient_matches_finite_differences(jit):
    rng = np.random.default_rng(0)
    scene = _scene(rng)
    pts = rng.uniform(-1.0, 1.0, (40, 3))
    with jitswitch.enabled(jit):
        _, g = scene.signed_distance_and_grad(pts)
        np.testing.assert_allclose(np.linalg.norm(g, axis=-1), 1.0, atol=1e-12)
        for k in range(scene.n_obstacles):
            for p in range(len(pts)):
                num = central_diff(lambda x, k=k: scene.signed_distance(x)[k], pts[p], 1e-7)
                np.testing.assert_allclose(g[p, k], num, atol=1e-6)


def test_flat_rotation_vjp():
    rng = np.random.default_rng(1)
    acc, yaw, G = rng.normal(0, 3, (6, 3)), rng.uniform(-3, 3, 6), rng.normal(size=(6, 3, 3))
    g_acc, g_yaw = flat_rotation_vjp(acc, yaw, G)
    for i in range(6):
        f_a = lambda a, i=i: float(np.sum(G[i] * flatness.flat_rotation(a, yaw[i])))  # noqa: E731
        f_y = lambda y, i=i: float(np.sum(G[i] * flatness.flat_rotation(acc[i], y[0])))  # noqa: E731
        assert_grad_close(g_acc[i], central_diff(f_a, acc[i]), 1e-7, "acc")
        assert_grad_close(g_yaw[i], central_diff(f_y, yaw[i : i + 1])[0], 1e-7, "yaw")


def test_sphere_centres_match_forward_kinematics():
    rng = np.random.default_rng(2)
    pos, acc, yaw, th = (
        rng.normal(size=(5, 3)),
        rng.normal(size=(5, 3)),
        rng.normal(size=5),
        rng.normal(size=(5, 3)),
    )
    ref = forward_kinematics(
        DEFAULT_PARAMS, pos, flatness.flat_rotation(acc, yaw), th
    ).sphere_centers
    np.testing.assert_allclose(sphere_centers(DEFAULT_PARAMS, pos, acc, yaw, th), ref, atol=1e-12)
    scene = _scene(rng)
    radii = np.array([s.radius for s in DEFAULT_PARAMS.collision_spheres])
    np.testing.assert_allclose(
        clearances(scene, DEFAULT_PARAMS, pos, acc, yaw, th),
        scene.signed_distance(ref) - radii[:, None],
    )


@pytest.mark.parametrize("s,n", [(2, 1), (2, 5), (3, 2), (4, 1), (4, 2)])
def test_collision_penalty_gradient(s, n):
    rng = np.random.default_rng(10 * s + n)
    T = rng.uniform(0.6, 1.0, n)
    trajs = {
        "base": PolyTrajectory(rng.normal(0.0, 0.2, (n, 2 * s, 3)), T),
        "yaw": PolyTrajectory(rng.normal(0.0, 1.0, (n, 2 * s, 1)), T),
        "arm": PolyTrajectory(rng.normal(0.0, 0.5, (n, 2 * s, 3)), T),
    }
    pen = CollisionPenalty(_scene(rng), clearance=ClearanceBounds(0.3), weight=2.0)
    check_penalty_gradients(pen, trajs, rtol=2e-6)


def test_collision_penalty_with_constant_yaw_arm_and_sphere_subset():
    rng = np.random.default_rng(3)
    T = np.array([0.8, 1.1])
    trajs = {"base": PolyTrajectory(rng.normal(0.0, 0.2, (2, 6, 3)), T)}
    pen = CollisionPenalty(_scene(rng), yaw=0.4, arm=(0.3, -0.2, 0.1), spheres=(0, 1, 9))
    assert pen.orders() == {"base": 2}
    check_penalty_gradients(pen, trajs, rtol=2e-6)


def test_collision_violation_is_margin_minus_clearance():
    scene = SceneGeometry(planes=[Plane([0, 0, 1], 0.0, "floor")])
    hover = PolyTrajectory(np.array([[[0.0, 0.0, 2.0]] + [[0.0, 0.0, 0.0]] * 3]), [1.0])
    pen = CollisionPenalty(scene, clearance=ClearanceBounds(0.1), yaw=0.0, arm=(0.0, 0.0, 0.0))
    assert pen.cost_and_grad(hover).cost == 0.0
    low = PolyTrajectory(np.array([[[0.0, 0.0, 0.3]] + [[0.0, 0.0, 0.0]] * 3]), [1.0])
    assert pen.cost_and_grad(low).cost > 0.0
    from pipeline.planning.sampling import power_tables, sample_hat

    x = sample_hat(low.coeffs.transpose(2, 0, 1), power_tables(low.durations, 5)[1], 4, 3)
    lowest = np.min(
        clearances(scene, DEFAULT_PARAMS, x[0, 0], x[2, 0], np.zeros(5), np.zeros((5, 3)))
    )
    assert pen.violation({"base": x}) == pytest.approx(0.1 - lowest)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: OrientedBox([0, 0, 0], np.eye(3) * 2, [1, 1, 1]), "not a proper rotation"),
        (lambda: OrientedBox([0, 0, np.nan], np.eye(3), [1, 1, 1]), "center must be 3 finite"),
        (lambda: OrientedBox([0, 0, 0], np.eye(3), [1, 0, 1]), "half_extents must be positive"),
        (lambda: Plane([0, 0, 0], 1.0), "nonzero normal"),
        (lambda: SceneGeometry(["box"]), "OrientedBox or Plane"),
        (lambda: quat_to_matrix([0, 0, 0, 0]), "quaternion"),
        (lambda: CollisionPenalty(SceneGeometry(), spheres=(99,)), "spheres must index"),
        (lambda: CollisionPenalty(SceneGeometry(), arm=(0.0, np.nan, 0.0)), "constant arm pose"),
        (lambda: ClearanceBounds(-0.1), "margin must be >= 0"),
    ],
)
def test_bad_geometry(make, match):
    with pytest.raises(ValueError, match=match):
        make()
