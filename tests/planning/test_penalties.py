"""Sampled penalties: values, finite-difference gradients (coefficients and durations)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.planning import penalties as P
from pipeline.planning.bounds import ArmBounds, BaseBounds
from pipeline.planning.poly import PolyTrajectory
from pipeline.planning.polytope import Polyhedron
from pipeline.planning.sampling import SampleGrid, power_tables, sample_hat
from tests.planning.helpers import assert_grad_close, central_diff

K = 6
GRID = [(s, n) for s in (2, 3, 4) for n in (1, 2, 5)]
ARM = ArmBounds((-0.3, -0.2, -0.4), (0.3, 0.4, 0.2), (0.5, 0.6, 0.4))


def _traj(rng, s, n, dim, scale):
    return PolyTrajectory(rng.normal(0.0, scale, (n, 2 * s, dim)), rng.uniform(0.5, 1.2, n))


def check_penalty_gradients(pen, trajs: dict, rtol=1e-6):
    """FD of the weighted cost w.r.t. every coefficient of every trajectory and the durations."""
    val = pen.cost_and_grad(trajs, K)
    assert val.cost > 0, "choose inputs that activate the penalty"
    T = next(iter(trajs.values())).durations
    for name, tr in trajs.items():

        def f(c, name=name, tr=tr):
            return pen.cost_and_grad({**trajs, name: PolyTrajectory(c, tr.durations)}, K).cost

        assert_grad_close(val.grad_coeffs[name], central_diff(f, tr.coeffs), rtol, f"d/dc {name}")

    def f_t(t):
        return pen.cost_and_grad(
            {n: PolyTrajectory(tr.coeffs, t) for n, tr in trajs.items()}, K
        ).cost

    assert_grad_close(val.grad_durations, central_diff(f_t, T), rtol, "d/dT")


@pytest.mark.parametrize("s,n", GRID)
@pytest.mark.parametrize("dim", (1, 3))
def test_velocity_and_acceleration(s, n, dim):
    rng = np.random.default_rng(s * 10 + n + dim)
    tr = {"base": _traj(rng, s, n, dim, 0.5)}
    check_penalty_gradients(P.VelocityPenalty(0.3, weight=2.0), tr)
    check_penalty_gradients(P.AccelerationPenalty(0.6, fn=P.CubicHinge()), tr)


@pytest.mark.parametrize("s,n", GRID)
def test_thrust_tilt_and_body_rate(s, n):
    rng = np.random.default_rng(s * 10 + n)
    tr = {"base": _traj(rng, s, n, 3, 0.6)}
    check_penalty_gradients(P.ThrustPenalty(9.5, 10.2), tr)
    check_penalty_gradients(P.TiltPenalty(0.05), tr)
    check_penalty_gradients(P.BodyRatePenalty(0.2), tr)


@pytest.mark.parametrize("s,n", GRID)
def test_yaw_rate_and_joint_penalties(s, n):
    rng = np.random.default_rng(s * 10 + n + 50)
    check_penalty_gradients(P.YawRatePenalty(0.2), {"yaw": _traj(rng, s, n, 1, 1.0)})
    arm = {"arm": _traj(rng, s, n, 3, 0.4)}
    check_penalty_gradients(P.JointLimitPenalty(ARM), arm)
    check_penalty_gradients(P.JointRatePenalty(ARM, weight=5.0), arm)


@pytest.mark.parametrize("s,n", GRID)
@pytest.mark.parametrize("dim", (1, 3))
def test_corridor(s, n, dim):
    rng = np.random.default_rng(s * 10 + n + 99 + dim)
    eye = np.eye(dim)
    a = np.vstack([eye, -eye, rng.normal(size=(2, dim))])
    b = np.concatenate([np.full(2 * dim, 0.6), [0.3, 0.3]])
    polys = [Polyhedron.box([-0.4] * dim, [0.3] * dim), Polyhedron(a, b)]
    pen = P.CorridorPenalty(polys, [i % 2 for i in range(n)], margin=0.05, weight=10.0)
    check_penalty_gradients(pen, {"base": _traj(rng, s, n, dim, 0.5)})


def test_penalty_is_zero_inside_limits_and_positive_outside():
    tr = PolyTrajectory(np.array([[[0.0], [1.0], [0.0], [0.0]]]), [1.0])  # x = t: speed 1
    assert P.VelocityPenalty(1.5).cost_and_grad(tr).cost == 0.0
    assert P.VelocityPenalty(0.5).cost_and_grad(tr).cost > 0.0
    samples = {
        "base": sample_hat(tr.coeffs.transpose(2, 0, 1), power_tables(tr.durations, 5)[1], 4, 3)
    }
    assert P.VelocityPenalty(0.5).violation(samples) == pytest.approx(0.5)


@pytest.mark.parametrize("fn", (P.SmoothL1(0.1), P.CubicHinge()))
def test_penalty_functions_are_smooth(fn):
    x = np.linspace(-0.3, 0.5, 801)
    f, df = fn(x)
    assert np.all(f[x <= 0] == 0) and np.all(np.diff(f) >= 0)
    h = 1e-7
    fd = (fn(x + h)[0] - fn(x - h)[0]) / (2 * h)
    np.testing.assert_allclose(df, fd, atol=1e-6)
    for knot in (0.0, getattr(fn, "mu", 0.0)):  # C2: f'' continuous across the knots
        below, above = (fn(np.array([knot - e + h, knot - e - h]))[1] for e in (1e-5, -1e-5))
        assert abs((below[0] - below[1]) - (above[0] - above[1])) / (2 * h) < 1e-2
    if isinstance(fn, P.SmoothL1):
        np.testing.assert_allclose(f[x > 0.1], x[x > 0.1] - 0.05)


def test_base_and_arm_penalty_builders():
    pens = P.base_penalties(BaseBounds(body_rate_max=2.0), weight=3.0)
    names = [type(p).__name__ for p in pens]
    assert names == [
        "VelocityPenalty",
        "AccelerationPenalty",
        "ThrustPenalty",
        "TiltPenalty",
        "BodyRatePenalty",
        "YawRatePenalty",
    ]
    assert all(p.weight == 3.0 for p in pens)
    assert (
        len(P.base_penalties(BaseBounds(thrust_min=None, thrust_max=None, tilt_max=None), yaw=None))
        == 2
    )
    assert [type(p).__name__ for p in P.arm_penalties(ARM)] == [
        "JointLimitPenalty",
        "JointRatePenalty",
    ]


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: P.VelocityPenalty(-1.0), "limit must be positive"),
        (lambda: P.VelocityPenalty(float("nan")), "limit must be positive"),
        (lambda: P.AccelerationPenalty(1.0, weight=-2.0), "weight must be finite and >= 0"),
        (lambda: P.TiltPenalty(2.0), "tilt_max must be below"),
        (lambda: P.ThrustPenalty(12.0, 20.0), "must contain hover"),
        (lambda: P.SmoothL1(0.0), "mu must be positive"),
        (lambda: SampleGrid(0), "n_intervals"),
        (
            lambda: P.CorridorPenalty([Polyhedron.box([0, 0], [1, 1])], [0, 1]),
            "assignment must index",
        ),
    ],
)
def test_bad_penalty_parameters(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_penalty_needs_its_trajectories_and_shared_durations():
    tr = PolyTrajectory(np.zeros((2, 4, 3)), [1.0, 1.0])
    with pytest.raises(ValueError, match=r"needs trajectories \['arm'\]"):
        P.JointRatePenalty(ARM).cost_and_grad({"base": tr})
    from pipeline.planning.collision import CollisionPenalty
    from pipeline.planning.sdf import Plane, SceneGeometry

    pen = CollisionPenalty(SceneGeometry(planes=[Plane([0, 0, 1], 0.0)]))
    other = PolyTrajectory(np.zeros((2, 4, 3)), [1.0, 2.0])
    yaw = PolyTrajectory(np.zeros((2, 4, 1)), [1.0, 1.0])
    with pytest.raises(ValueError, match="does not share the durations"):
        pen.cost_and_grad({"base": tr, "yaw": yaw, "arm": other})
    with pytest.raises(ValueError, match="pass a mapping"):
        pen.cost_and_grad(tr)
