"""StepInfo extraction from MuJoCo and the grasp predicate on a physical grasp."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.mj import mujoco
from pipeline.robot.model import standalone_model
from pipeline.tasks.contacts import StepInfoExtractor, extract_step_info
from pipeline.tasks.predicates import GRIPPER_GEOMS, CollisionMonitor, GraspPredicate
from tests.tasks.physical import (
    BLOCK_HALF,
    add_object,
    grasp_scene,
    open_gripper_data,
    run_grasp,
    uam_on_lift,
)

DISTRACTORS = [f"cup_{i}" for i in range(9)]


@pytest.fixture(scope="module")
def held():
    """A physically closed-and-lifted grasp of the block (plus 9 distractors on the table)."""
    model, top = grasp_scene(n_distractors=9)
    data = open_gripper_data(model)
    ext = StepInfoExtractor(model, ["block", *DISTRACTORS])
    pred, cm = GraspPredicate("block", "table_a", top), CollisionMonitor({"block"})
    info = run_grasp(model, data, [pred, cm], ext)
    return model, data, ext, info, pred, cm, top


def test_closed_gripper_really_holds_the_block(held):
    _, _, _, info, pred, cm, top = held
    left, right = info.pads("block")
    assert left >= 0.2 and right >= 0.2
    assert {"pad_left", "pad_right"} <= info.touching("block")
    assert "table_a" not in info.touching("block")
    assert info.object("block").lowest_z > top + 0.01
    assert pred.success, pred.reason()
    assert ("pad_left", "block/col0") in info.uam_contacts
    assert not cm.collided, cm.reason()
    for cup in DISTRACTORS:  # distractors rest on the table, untouched by the pads
        assert "table_a" in info.touching(cup) and info.pads(cup) == (0.0, 0.0)


def test_only_one_pad_touching_fails_the_grasp():
    """The block is offset towards the left pad and too heavy to be pushed across."""
    model, top = grasp_scene(block_y=0.03, mass=2.0)
    data = open_gripper_data(model)
    pred = GraspPredicate("block", "table_a", top)
    info = run_grasp(model, data, [pred], StepInfoExtractor(model, ["block"]), lift=0.0)
    left, right = info.pads("block")
    assert left >= 0.2 and right == 0.0
    assert "pad_left" in info.touching("block") and "pad_right" not in info.touching("block")
    assert not pred.success and "right 0.000 N" in pred.reason()


def test_gripper_geoms_match_the_model():
    model, _ = grasp_scene()
    assert StepInfoExtractor(model, ["block"]).gripper_geoms == set(GRIPPER_GEOMS)


def test_pads_pressed_into_the_table_are_a_collision():
    model, _ = grasp_scene(block_y=0.3)  # block out of the way
    data = open_gripper_data(model)
    cm = CollisionMonitor({"block"})
    run_grasp(model, data, [cm], StepInfoExtractor(model, ["block"]), close=(), lift=-0.03)
    assert cm.collided and cm.first_pair[1] == "table_a"
    assert cm.first_pair[0] in {
        "pad_left",
        "pad_right",
        "uam_finger_left_col",
        "uam_finger_right_col",
    }


def test_lowest_point_of_a_tilted_box_and_half_height_fallback():
    spec = uam_on_lift()
    tilt = add_object(spec, "tilted", (1.0, 0.0, 1.0), BLOCK_HALF)
    tilt.quat = [math.cos(math.pi / 8), math.sin(math.pi / 8), 0.0, 0.0]  # 45 deg about x
    ghost = spec.worldbody.add_body(name="ghost", pos=[2.0, 0.0, 0.5])
    ghost.add_freejoint(name="ghost_free")
    ghost.add_geom(name="ghost/visual", size=[0.05, 0, 0], contype=0, conaffinity=0, mass=0.1)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    info = extract_step_info(
        model, data, 0.0, 0.0, ["tilted", "ghost"], half_heights={"ghost": 0.05}
    )
    hy, hz = BLOCK_HALF[1], BLOCK_HALF[2]
    expect = 1.0 - (hy + hz) * math.sqrt(0.5)
    assert info.object("tilted").lowest_z == pytest.approx(expect, abs=1e-9)
    assert info.object("ghost").lowest_z == pytest.approx(0.45)
    np.testing.assert_allclose(info.object("tilted").pos, [1.0, 0.0, 1.0])
    assert info.pads("tilted") == (0.0, 0.0) and info.touching("ghost") == frozenset()


def test_clear_errors():
    model, _ = grasp_scene()
    with pytest.raises(ValueError, match="no body for object id 'vase'"):
        StepInfoExtractor(model, ["vase"])
    with pytest.raises(ValueError, match="does not contain the UAM"):
        StepInfoExtractor(model, ["block"], prefix="r2/")
    with pytest.raises(ValueError, match="has no free joint"):
        StepInfoExtractor(model, ["uam_link1"])
    with pytest.raises(ValueError, match="no collision geom and no half height"):
        spec = uam_on_lift()
        body = spec.worldbody.add_body(name="ghost")
        body.add_freejoint(name="ghost_free")
        body.add_geom(size=[0.05, 0, 0], contype=0, conaffinity=0, mass=0.1)
        StepInfoExtractor(spec.compile(), ["ghost"])
    ext = StepInfoExtractor(model, ["block"])
    with pytest.raises(ValueError, match="different model"):
        ext(standalone_model(), mujoco.MjData(model), 0.0, 0.0)
    with pytest.raises(KeyError, match="no object 'cup'"):
        ext.extract(mujoco.MjData(model), 0.0, 0.0).object("cup")
