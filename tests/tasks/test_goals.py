"""Object-relative interaction goals (section IV) and their agreement with the predicates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.constants import WATER_MIN_THETA3
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.layout import Pose, StaticPrim
from pipeline.tasks import geometry as G
from pipeline.tasks.goals import (
    LIFT,
    POUR_MOUTH_PAST,
    POUR_THETA3,
    STANDOFF,
    InteractionGoal,
    closing_axis,
    interaction_goal,
    wrap_half_turn,
)
from pipeline.tasks.monitors import build_predicate
from pipeline.tasks.predicates import DiscardPredicate, StoragePredicate, WateringPredicate
from tests.tasks.layouts import TABLE_TOP, asset, feed, layout, obj, step, table, times

FLOOR = StaticPrim("floor", "floor", "site_a", Pose((0.0, 0.0, -0.01)), (5.0, 5.0, 0.01))
JL = DEFAULT_PARAMS.joint_limits


def _yaw_quat(yaw):
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def test_bottle_grasp_is_a_side_grasp_at_graspable_height():
    bottle = asset("b0", "bottle", "red", (1.0, 0.5), dims={"radius": 0.035, "height": 0.24})
    g = interaction_goal(layout("grasp_bottle", [bottle], target="b0"))
    assert g.approach == "side" and g.grip_close
    np.testing.assert_allclose(g.tcp_pos[:2], [1.0, 0.5])
    assert TABLE_TOP + 0.04 <= g.tcp_pos[2] <= TABLE_TOP + 0.24 - 0.05
    heading = np.array([1.0, 0.5, 0.0]) / np.hypot(1.0, 0.5)
    np.testing.assert_allclose(g.approach_dir, heading, atol=1e-12)
    assert g.base_yaw == pytest.approx(math.atan2(0.5, 1.0))
    assert abs(g.closing_axis @ g.approach_dir) < 1e-12 and abs(g.closing_axis[2]) < 1e-12
    np.testing.assert_allclose(g.pre_pos, g.tcp_pos - STANDOFF * heading)
    np.testing.assert_allclose(g.post_pos, g.tcp_pos + np.array([0.0, 0.0, LIFT]))
    assert g.theta3 == 0.0


@pytest.mark.parametrize("block_yaw", [0.0, 0.5, -1.2, 2.0, math.pi / 2])
def test_block_grasp_is_top_down_across_the_short_axis(block_yaw):
    blk = asset(
        "k0",
        "rect_block",
        "blue",
        (1.1, -0.2),
        quat=_yaw_quat(block_yaw),
        dims={"half_x": 0.05, "half_y": 0.02, "half_z": 0.025},
    )
    g = interaction_goal(layout("grasp_rect_block", [blk], target="k0"))
    assert g.approach == "top"
    np.testing.assert_allclose(g.approach_dir, [0, 0, -1])
    short_axis = np.array([-math.sin(block_yaw), math.cos(block_yaw), 0.0])  # block y
    assert abs(abs(g.closing_axis @ short_axis) - 1.0) < 1e-9
    assert JL.lower[2] <= g.theta3 <= JL.upper[2]
    np.testing.assert_allclose(g.closing_axis, closing_axis(g.base_yaw, g.theta3, "top"))
    assert g.tcp_pos[2] >= TABLE_TOP + 0.028 - 1e-12
    np.testing.assert_allclose(g.pre_pos, g.tcp_pos + np.array([0.0, 0.0, STANDOFF]))


def test_pour_goal_satisfies_the_watering_predicate():
    bottle = asset("b0", "bottle", "red", (0.3, 0.0), support="gripper", z=0.8)
    pot = asset("p0", "plant_pot", "brown", (1.0, 0.4), dims={"radius": 0.1, "height": 0.14})
    lay = layout("water_plant", [bottle, pot], target="b0", receptacle="p0", held="b0")
    g = interaction_goal(lay)
    assert g.theta3 == pytest.approx(POUR_THETA3) and g.approach == "side"
    # tipped past horizontal, with margin over the predicate and below the joint limit
    assert WATER_MIN_THETA3 + 0.1 <= g.theta3 <= JL.upper[2] - 0.05
    dist = np.linalg.norm(g.tcp_pos[:2] - [1.0, 0.4])
    assert 0.0 < dist <= 0.15 - POUR_MOUTH_PAST * 0.1 + 1e-9  # closer than a mouth over the centre
    assert g.tcp_pos[2] > G.top_z(pot) + 0.035
    left = np.array([-math.sin(g.base_yaw), math.cos(g.base_yaw), 0.0])
    axis = math.sin(g.theta3) * left + math.cos(g.theta3) * np.array([0.0, 0.0, 1.0])
    ext = G.extent(bottle)
    mouth = g.tcp_pos + (ext.top - ext.grasp_z) * axis  # the bottle's top, past the TCP
    # over the pot: POUR_MOUTH_PAST of its radius beyond the centre, on the far side from the TCP
    beyond = mouth[:2] - [1.0, 0.4]
    assert np.linalg.norm(beyond) == pytest.approx(POUR_MOUTH_PAST * 0.1, abs=0.02)
    assert np.linalg.norm(beyond) < 0.1 - 0.03 and beyond @ left[:2] > 0
    assert g.tcp_pos[2] - 0.02 < mouth[2] < g.tcp_pos[2]  # tipped down, still above the rim
    pred = build_predicate(lay)
    assert isinstance(pred, WateringPredicate)
    theta = (0.3, 0.4, g.theta3)
    objects = {"b0": obj(g.tcp_pos)}
    feed(
        pred,
        [
            step(t, tcp=g.tcp_pos, theta=theta, objects=objects, pads={"b0": (1, 1)})
            for t in times(0.0, 3.05)
        ],
    )
    assert pred.success


def test_store_goal_releases_above_the_box_inside_the_predicate_region():
    blk = asset("k0", "rect_block", "blue", (0.3, 0.0), support="gripper", z=0.8)
    box = asset("x0", "storage_box", "white", (1.0, -0.3))
    lay = layout("store_block", [blk, box], target="k0", receptacle="x0", held="k0")
    g = interaction_goal(lay)
    assert g.approach == "top" and not g.grip_close
    np.testing.assert_allclose(g.tcp_pos[:2], [1.0, -0.3])
    assert g.tcp_pos[2] - 0.025 > G.top_z(box)
    pred = build_predicate(lay)
    assert isinstance(pred, StoragePredicate)
    np.testing.assert_allclose(pred.box_xy, [1.0, -0.3])


def _bin(dims, **kw):
    """The trash bin t0 on the floor at (1.5, 1.0)."""
    return asset("t0", "trash_bin", "grey", (1.5, 1.0), support="floor", top=0.0, dims=dims, **kw)


def _discard_layout(bottle, bin_):
    """discard_bottle with ``bottle`` (b0, held) and ``bin_`` (t0) beside the table."""
    return layout(
        "discard_bottle",
        [bottle, bin_],
        target="b0",
        receptacle="t0",
        held="b0",
        static=(table(), FLOOR),
    )


def test_discard_goal_releases_above_the_bin():
    bottle = asset("b0", "bottle", "green", (0.3, 0.0), support="gripper", z=0.8)
    bin_ = _bin({"radius": 0.15, "height": 0.3})
    lay = _discard_layout(bottle, bin_)
    g = interaction_goal(lay)
    np.testing.assert_allclose(g.tcp_pos[:2], [1.5, 1.0])
    assert G.grasp_z(bottle) - G.bottom_z(bottle) > 0.05 and g.approach == "side"
    assert g.tcp_pos[2] - (G.grasp_z(bottle) - G.bottom_z(bottle)) > 0.3
    pred = build_predicate(lay)
    assert isinstance(pred, DiscardPredicate)
    assert pred.inner_radius == pytest.approx(0.15) and pred.rim_z == pytest.approx(0.3)


def test_goal_validation_and_errors():
    with pytest.raises(ValueError, match="approach_dir must be a unit vector"):
        InteractionGoal(
            "grasp_bottle",
            "b",
            None,
            "side",
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.array([2.0, 0, 0]),
            np.array([0, 1.0, 0]),
            0.0,
            0.0,
            True,
        )
    lay = layout("grasp_bottle", [asset("b0", "bottle", "red", (1.0, 0.0))], target="b0")
    with pytest.raises(ValueError, match="unknown skill"):
        interaction_goal(lay, skill="juggle")
    with pytest.raises(ValueError, match="expected one of"):
        interaction_goal(lay, skill="grasp_fan_block")
    bad = layout(
        "grasp_bottle", [asset("b0", "bottle", "red", (1.0, 0.0), support="nowhere")], target="b0"
    )
    with pytest.raises(ValueError, match="not a static prim"):
        interaction_goal(bad)


def test_wrap_half_turn():
    for a in np.linspace(-7, 7, 57):
        w = wrap_half_turn(a)
        assert -math.pi / 2 <= w < math.pi / 2
        assert abs(math.sin(w - a)) < 1e-9  # same axis modulo pi


def test_scene_dims_use_the_scene_asset_geometry():
    """Layouts from the randomiser carry the scene's dims: extents come from its geometry."""
    assets = pytest.importorskip("pipeline.scene.assets")
    for category in ("bottle", "rect_block", "fan_block", "plant_pot", "trash_bin", "storage_box"):
        dims = assets.nominal_dims(category)
        geom = assets.build_asset(category, dims)
        a = asset("a0", category, "red", (1.0, 0.0), dims=dims, z=TABLE_TOP - geom.bottom_z)
        assert G.bottom_z(a) == pytest.approx(TABLE_TOP)
        assert G.top_z(a) == pytest.approx(TABLE_TOP + geom.height)
        if geom.grasp_z is not None:
            assert G.grasp_z(a) == pytest.approx(TABLE_TOP - geom.bottom_z + geom.grasp_z)
    bottle_dims = assets.nominal_dims("bottle")
    bottle = asset("b0", "bottle", "red", (1.0, 0.2), dims=bottle_dims, z=TABLE_TOP + 0.11)
    g = interaction_goal(layout("grasp_bottle", [bottle], target="b0"))
    assert g.tcp_pos[2] == pytest.approx(max(G.grasp_z(bottle), TABLE_TOP + 0.04))
    bin_dims = assets.nominal_dims("trash_bin")
    held = asset("b0", "bottle", "red", (0.3, 0.0), support="gripper", z=1.0, dims=bottle_dims)
    bin_ = _bin(bin_dims, z=-assets.build_asset("trash_bin", bin_dims).bottom_z)
    lay = _discard_layout(held, bin_)
    pred = build_predicate(lay)
    assert pred.inner_radius == pytest.approx(bin_dims["radius"])
    assert pred.rim_z == pytest.approx(bin_dims["height"])


@pytest.mark.parametrize(
    ("approach", "arm"), [("top", (0.3, -0.3)), ("side", (1.0, math.pi / 2 - 1.0))]
)
@pytest.mark.parametrize(
    ("yaw", "theta3"), [(0.0, 0.0), (0.7, 0.4), (-2.0, math.pi / 2), (1.1, POUR_THETA3)]
)
def test_closing_axis_matches_the_mujoco_wrist(approach, arm, yaw, theta3):
    """The finger axis (wrist y) of the MJCF agrees with closing_axis() (top: forearm down)."""
    from pipeline.mj import mujoco
    from pipeline.robot.model import hover_qpos_ctrl, standalone_model

    model = standalone_model()
    data = mujoco.MjData(model)
    qpos, _, _ = hover_qpos_ctrl(model, yaw=yaw, arm=(*arm, theta3))
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    wrist = data.body("uam_wrist").xmat.reshape(3, 3)
    np.testing.assert_allclose(wrist[:, 1], closing_axis(yaw, theta3, approach), atol=1e-9)
    pointing = -wrist[:, 2]
    expect = [0, 0, -1] if approach == "top" else [math.cos(yaw), math.sin(yaw), 0]
    np.testing.assert_allclose(pointing, expect, atol=1e-9)
    if approach == "side":  # the held bottle's axis (wrist x): up at theta_3 = 0, left at pi/2
        left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        axis = math.sin(theta3) * left + math.cos(theta3) * np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(wrist[:, 0], axis, atol=1e-9)
        if theta3 == POUR_THETA3:  # the pour tips the mouth below horizontal
            assert wrist[2, 0] < 0.0
