"""The expert's relabel: the plan's chunk from the matched progress, gated by grip events."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.aggregate.relabel import (
    DROP_M,
    KNOCK_M,
    Relabeler,
    replan_error,
    unrecoverable,
    window_arrays,
)
from pipeline.data.encoding import decode_chunk
from pipeline.runtime.realization.path import DEFAULT_SCALES
from pipeline.tasks.stepinfo import ObjectState, StepInfo
from tests.expert.plans import planned, state_at


@pytest.fixture(scope="module")
def grasp():
    return planned("grasp_rect_block", 20000)


def _info(layout, obj_pos, tcp, closed: bool) -> StepInfo:
    zero = np.zeros(3)
    objects = {
        a.instance_id: ObjectState(
            np.asarray(a.pose.pos, float), np.array([1.0, 0, 0, 0]), zero, 0.0
        )
        for a in layout.assets
    }
    obj = layout.held_id or layout.target_id
    objects[obj] = ObjectState(np.asarray(obj_pos, float), np.array([1.0, 0, 0, 0]), zero, 0.0)
    return StepInfo(
        0.0, 1.0 if closed else 0.0, np.zeros(3), np.asarray(tcp, float), objects, {}, {}
    )


def test_on_the_plans_own_states_the_relabel_is_the_plan_ahead(grasp):
    _, _, plan = grasp
    rel = Relabeler(plan, DEFAULT_SCALES)
    close = plan.events[0].time
    for t in (0.0, 0.5, 1.0, 0.5 * close):
        label = rel(t, state_at(plan, t))
        assert label.tau == pytest.approx(t, abs=0.011)
        tab = plan.sample_times(label.tau + (np.arange(C.CHUNK_LEN) + 1) * C.CHUNK_DT)
        np.testing.assert_allclose(label.world[:, 4:7], tab["pos"], atol=1e-12)
        assert not label.is_pad.any()
    row = window_arrays(state_at(plan, 1.0), label)
    assert row["chunk"].dtype == np.float32 and row["chunk"].shape == (C.CHUNK_LEN, 8)
    back = decode_chunk(row["chunk"], row["base_pose"], row["state"][0:3])
    np.testing.assert_allclose(back, label.world, atol=1e-5)  # the float32 round trip
    np.testing.assert_array_equal(row["action"], label.world[0].astype(np.float32))


def test_progress_waits_at_a_close_the_world_has_not_seen(grasp):
    layout, _, plan = grasp
    close = plan.events[0]
    assert close.close
    rel = Relabeler(plan, DEFAULT_SCALES)
    t = close.time + 0.6  # the plan's dwell after the close: the same pose, not yet grasped
    label = rel(t, state_at(plan, t))
    assert label.tau == pytest.approx(close.time - 1e-3)
    assert (label.world[:, 3] > C.GRIPPER_CLOSE_THRESHOLD).any()  # the relabel closes
    obj = np.asarray(layout.asset(layout.target_id).pose.pos, float)
    rel.observe(_info(layout, obj, obj + np.array([0.2, 0, 0]), closed=True), layout.target_id)
    assert rel.done == 0  # commanded closed far from the object: no grasp
    rel.observe(_info(layout, obj, obj + np.array([0.01, 0, 0]), closed=True), layout.target_id)
    assert rel.done == 1
    assert rel(t + 0.25, state_at(plan, t + 0.25)).tau > close.time


def test_knocked_and_dropped_objects_end_the_relabelling(grasp):
    layout, _, plan = grasp
    rel = Relabeler(plan, DEFAULT_SCALES)
    rest = np.asarray(layout.asset(layout.target_id).pose.pos, float)
    tcp = rest + np.array([0.3, 0, 0])
    early, late = 0.5, plan.events[0].time + 1.0
    assert unrecoverable(_info(layout, rest, tcp, False), layout, rel, early, rest) is None
    moved = rest + np.array([KNOCK_M + 0.01, 0, 0])
    assert "knocked" in unrecoverable(_info(layout, moved, tcp, False), layout, rel, early, rest)
    near = unrecoverable(
        _info(layout, tcp + np.array([0, 0, -0.02]), tcp, True), layout, rel, late, rest
    )
    assert near is None
    far = tcp + np.array([0, 0, -(DROP_M + 0.05)])
    assert "dropped" in unrecoverable(_info(layout, far, tcp, True), layout, rel, late, rest)
    assert unrecoverable(None, layout, rel, late, rest) is None


def test_the_relabel_from_the_start_agrees_with_a_replan_from_there(grasp):
    layout, goal, plan = grasp
    label = Relabeler(plan, DEFAULT_SCALES)(0.0, state_at(plan, 0.0))
    err = replan_error(layout, goal, state_at(plan, 0.0), label)
    assert err["pos_m"] < 1e-3 and err["joint_rad"] < 1e-3 and err["grip_agree"] == 1.0


def test_an_early_release_moves_the_progress_past_the_plans_open():
    layout, _, plan = planned("store_block", 20001)
    (release,) = [e for e in plan.events if not e.close]
    rel = Relabeler(plan, DEFAULT_SCALES)
    t = 0.5 * release.time  # the policy opens halfway, where the plan still holds
    obj = np.asarray(layout.asset(layout.held_id).pose.pos, float)
    rel.observe(_info(layout, obj, obj, closed=True), layout.held_id)
    assert rel.done == 0 and rel(t, state_at(plan, t)).tau < release.time
    rel.observe(_info(layout, obj, obj, closed=False), layout.held_id)
    label = rel(t + 0.25, state_at(plan, t + 0.25))
    assert rel.done == 1 and label.tau > release.time
    assert not (label.world[:, 3] > C.GRIPPER_CLOSE_THRESHOLD).any()  # the relabel stays open
    far = obj + np.array([0.0, 0.0, -0.5])  # the block fell: not a drop once released
    assert unrecoverable(_info(layout, far, obj, False), layout, rel, label.tau, obj) is None
