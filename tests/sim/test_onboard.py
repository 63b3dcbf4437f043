"""The onboard signals read from MuJoCo: pad touch readings, finger opening, robot state."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.robot.mjio import UAMInterface
from pipeline.robot.model import standalone_model
from pipeline.sim.onboard import OnboardExtractor, pad_opening
from pipeline.tasks.contacts import StepInfoExtractor
from tests.sim.welded import GRASP_WIDTH, close, open_data, steps, welded_scene


def squeezed(**scene):
    """(model, data, signals) after closing on what stands between the pads for 0.6 s."""
    model = welded_scene(**scene)
    data = open_data(model)
    ext = OnboardExtractor(model)
    close(model, data)
    steps(model, data, 0.6)
    return model, data, ext(data, data.time, 1.0)


def test_the_pads_read_nothing_in_free_air_and_the_fingers_close_fully():
    *_, sig = squeezed(block_y=0.3)  # the block is out of the pads' way
    assert sig.pad_force.tolist() == [0.0, 0.0]
    assert sig.opening() == pytest.approx(2 * 0.004, abs=1e-4) and sig.closed


def test_the_pads_read_the_squeeze_on_an_object_as_its_predicate_does():
    model, data, sig = squeezed()
    left, right = sig.pad_force
    assert left >= C.GRASP_MIN_PAD_FORCE and right >= C.GRASP_MIN_PAD_FORCE
    truth = StepInfoExtractor(model, ["block"]).extract(data, data.time, 1.0).pads("block")
    np.testing.assert_allclose(sig.pad_force, truth, rtol=1e-12)  # only the block touches
    assert sig.opening() == pytest.approx(GRASP_WIDTH, abs=1e-3)


def test_a_pad_reads_any_contact_not_only_an_object():
    """A static post (a world geom, no object) between the pads: the object table of the
    step info has nothing, the touch readings have the squeeze."""
    model, data, sig = squeezed(static=True)
    assert min(sig.pad_force) >= C.GRASP_MIN_PAD_FORCE
    info = StepInfoExtractor(model, []).extract(data, data.time, 1.0)
    assert dict(info.pad_forces) == {}


def test_the_opening_is_the_distance_between_the_pads_inner_faces():
    model = standalone_model()
    data = mujoco.MjData(model)
    for q in ((0.0, 0.0), (0.01, 0.03), (0.045, 0.02)):
        for name, v in zip(C.FINGER_JOINTS, q, strict=True):
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = v
        mujoco.mj_forward(model, data)
        left, right = (model.geom(n).id for n in C.PAD_GEOMS)
        y = data.xmat[model.body("uam_wrist").id].reshape(3, 3)[:, 1]  # the closing axis
        centres = float(np.dot(data.geom_xpos[left] - data.geom_xpos[right], y))
        faces = centres - model.geom_size[left][1] - model.geom_size[right][1]
        assert pad_opening(q) == pytest.approx(faces, abs=1e-9)


def test_the_state_is_the_measured_one_and_kept_as_a_copy():
    model, data, sig = squeezed()
    state = UAMInterface(model).read_state(data)
    np.testing.assert_array_equal(sig.base_pos, state.pos)
    np.testing.assert_array_equal(sig.base_vel, state.vel)
    np.testing.assert_array_equal(sig.theta, state.theta)
    np.testing.assert_array_equal(sig.tcp_pos, data.site_xpos[model.site(C.TCP_SITE).id])
    assert sig.grip_command == 1.0 and sig.t == pytest.approx(0.6)
    before = [sig.base_pos.copy(), sig.tcp_pos.copy(), sig.finger_q.copy()]
    data.qpos[:3] += 0.5  # the record does not follow the simulation
    mujoco.mj_forward(model, data)
    after = [sig.base_pos, sig.tcp_pos, sig.finger_q]
    assert all(np.array_equal(a, b) for a, b in zip(before, after, strict=True))


def test_a_model_without_the_robot_is_refused():
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    with pytest.raises(ValueError, match="does not contain the UAM"):
        OnboardExtractor(spec.compile())
