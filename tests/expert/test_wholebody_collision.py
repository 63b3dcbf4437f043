"""The expert's robot and scene model: planning spheres, asset boxes, grouped collision penalty."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.expert.obstacles import (
    CollisionGroup,
    GroupedCollisionPenalty,
    asset_box,
    planning_params,
    rest_slack,
    static_scene,
)
from pipeline.planning import jitswitch
from pipeline.planning.sdf import OrientedBox, SceneGeometry
from pipeline.robot.kinematics import forward_kinematics
from pipeline.robot.params import DEFAULT_PARAMS as P
from pipeline.robot.state import rot_z
from pipeline.scene.randomiser import layout_for_seed
from pipeline.tasks import geometry as G
from tests.planning.helpers import whole_body_trajs
from tests.planning.test_penalties import K, check_penalty_gradients


def _groups(sets) -> tuple[CollisionGroup, ...]:
    crate = SceneGeometry([OrientedBox([0.3, 0.1, -0.2], np.eye(3), [0.2, 0.3, 0.3], "crate")])
    shelf = SceneGeometry([OrientedBox.from_pose([-0.3, 0, -0.5], [1, 0, 0, 0], [0.3, 0.3, 0.1])])
    return (
        CollisionGroup("crate/body", crate, sets.body, 0.3),
        CollisionGroup("crate/grip", crate, sets.gripper + sets.held, 0.2),
        CollisionGroup("shelf/all", shelf, sets.all, 0.25),
    )


@pytest.mark.parametrize("jit", [True, False], ids=["kernels", "numpy"])
@pytest.mark.parametrize("seed", (0, 1))
def test_grouped_penalty_equals_one_collision_penalty_per_group_and_its_gradient(seed, jit):
    rng = np.random.default_rng(seed)
    layout = layout_for_seed("water_plant", 0)
    params, sets = planning_params(P, layout.asset(layout.held_id))
    groups = _groups(sets)
    trajs = whole_body_trajs(rng)
    grouped = GroupedCollisionPenalty(groups, params, weight=3.0)
    with jitswitch.enabled(jit):
        total = grouped.cost_and_grad(trajs, K)
        check_penalty_gradients(grouped, trajs, rtol=2e-6)
    parts = [g.penalty(params, 3.0).cost_and_grad(trajs, K) for g in groups]
    assert total.cost == pytest.approx(sum(p.cost for p in parts), rel=1e-12)
    for name in trajs:
        ref = sum(p.grad_coeffs.get(name, 0.0) for p in parts)
        np.testing.assert_allclose(total.grad_coeffs[name], ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(total.grad_durations, sum(p.grad_durations for p in parts))


def test_planning_spheres_add_gripper_and_held_object_on_the_wrist():
    layout = layout_for_seed("water_plant", 0)
    bottle = layout.asset(layout.held_id)
    params, sets = planning_params(P, bottle)
    n0 = len(P.collision_spheres)
    assert sets.body == (0, 1, 2, 3, 4) and sets.arm == (5, 6, 7, 8)
    assert (
        sets.gripper[0] == 9
        and len(sets.held) == 5
        and sets.all[-1] == len(params.collision_spheres) - 1
    )
    assert params.collision_spheres[:n0] == P.collision_spheres
    # the held spheres lie on the bottle's axis in its held pose (from the randomiser)
    u = layout.uam
    f = forward_kinematics(params, u.pos, rot_z(u.yaw), u.theta)
    axis = f.sphere_centers[list(sets.held)]
    from pipeline.robot.state import quat_to_rot

    R, p = quat_to_rot(bottle.pose.quat), np.asarray(bottle.pose.pos)
    local = (axis - p) @ R  # in the bottle frame: on its z axis, inside its height
    np.testing.assert_allclose(local[:, :2], 0.0, atol=2e-3)  # the arm noise tilts it slightly
    ext = G.extent(bottle)
    assert ext.bottom < local[:, 2].min() and local[:, 2].max() < ext.top


def test_asset_boxes_and_rest_slack():
    layout = layout_for_seed("grasp_bottle", 0)
    bottle = layout.asset(layout.target_id)
    box = asset_box(bottle)
    ext = G.extent(bottle)
    assert box.center[2] == pytest.approx(bottle.pose.pos[2] + 0.5 * (ext.bottom + ext.top))
    assert box.name == bottle.instance_id
    scene = static_scene(layout, exclude=["floor"])
    assert "floor" not in scene.names and "table_a" in scene.names
    params, sets = planning_params(P)
    g = CollisionGroup("static/body", scene, sets.body, 0.05)
    u = layout.uam
    slack, group, obstacle = rest_slack([g], params, u.pos, u.yaw, u.theta)
    assert slack > 0 and group == "static/body" and obstacle in scene.names
    with pytest.raises(ValueError, match="checks no spheres"):
        CollisionGroup("x", scene, (), 0.1)
    with pytest.raises(ValueError, match="spheres must be distinct"):
        GroupedCollisionPenalty((CollisionGroup("x", scene, (0, 0), 0.1),), params)
