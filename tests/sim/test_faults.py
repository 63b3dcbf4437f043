"""Injected faults: an object taken out of the scene on the simulated clock."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.mj import mujoco
from pipeline.sim.clock import SimClock
from pipeline.sim.faults import FAR_AWAY, removal, remove_object
from tests.sim.welded import open_data, welded_scene


def test_a_removal_event_takes_the_object_out_at_its_time_and_at_rest():
    model = welded_scene()
    data = open_data(model)
    qa = model.jnt_qposadr[model.joint("block_free").id]
    data.qvel[:] = 0.3
    clock, fired = SimClock(model.opt.timestep), []
    clock.schedule(0.1, removal(model, data, "block", log=fired))
    for _ in range(49):  # up to t = 0.098
        clock.tick()
        assert np.linalg.norm(data.qpos[qa : qa + 3] - FAR_AWAY) > 30  # still on the table
    assert fired == []
    clock.tick()
    assert fired == [pytest.approx(0.1)]
    np.testing.assert_array_equal(data.qpos[qa : qa + 7], [*FAR_AWAY, 1, 0, 0, 0])
    dof = model.jnt_dofadr[model.joint("block_free").id]
    assert not data.qvel[dof : dof + 6].any()
    mujoco.mj_step(model, data)  # and physics goes on without a warning
    assert not data.warning.number.any()


def test_removing_what_has_no_free_joint_is_refused():
    model = welded_scene(static=True)
    with pytest.raises(ValueError, match="no free joint 'post_free'"):
        remove_object(model, open_data(model), "post")


def test_a_slide_keeps_the_orientation():
    model = welded_scene()
    data = open_data(model)
    qa = model.jnt_qposadr[model.joint("block_free").id]
    yaw45 = [0.9238795, 0.0, 0.0, 0.3826834]
    data.qpos[qa + 3 : qa + 7] = yaw45
    remove_object(model, data, "block", (0.5, 0.5, 0.8), turn=False)
    np.testing.assert_allclose(data.qpos[qa : qa + 7], [0.5, 0.5, 0.8, *yaw45])
    remove_object(model, data, "block", (0.5, 0.5, 0.8))
    np.testing.assert_array_equal(data.qpos[qa + 3 : qa + 7], [1, 0, 0, 0])
