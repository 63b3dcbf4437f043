"""The ground truth the perception tests and benchmark judge the estimates by."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.mj import mujoco
from pipeline.perception.truth import true_box
from pipeline.robot.state import quat_to_rot
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.synthesis import build_scene
from pipeline.tasks.geometry import extent


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    layout = layout_for_seed("grasp_rect_block", 310)
    compiled = build_scene(layout, tmp_path_factory.mktemp("truth"), offscreen=(64, 64))
    data = mujoco.MjData(compiled.model)
    compiled.reset(data)
    return compiled, data


def test_a_blocks_true_box_is_its_layout_box_and_moves_with_it(scene):
    compiled, data = scene
    block = compiled.layout.asset(compiled.layout.target_id)
    assert block.category == "rect_block"
    body = compiled.body_ids[block.instance_id]
    centre, half = true_box(compiled.model, data, body)
    ext, R = extent(block), quat_to_rot(block.pose.quat)  # the layout's box, turned
    np.testing.assert_allclose(
        centre, np.asarray(block.pose.pos) + R @ [0.0, 0.0, 0.5 * (ext.bottom + ext.top)], atol=1e-6
    )
    np.testing.assert_allclose(half, np.abs(R) @ np.asarray(ext.half), atol=1e-6)
    adr = compiled.free_qpos_adr[block.instance_id]
    work = mujoco.MjData(compiled.model)
    work.qpos[:] = data.qpos
    work.qpos[adr : adr + 3] += [0.1, -0.2, 0.05]
    mujoco.mj_kinematics(compiled.model, work)
    moved, same = true_box(compiled.model, work, body)
    np.testing.assert_allclose(moved - centre, [0.1, -0.2, 0.05], atol=1e-9)
    np.testing.assert_allclose(same, half, atol=1e-9)


def test_a_body_without_visual_meshes_has_no_true_box(scene):
    compiled, data = scene
    with pytest.raises(ValueError, match="body 'world' has no visual mesh"):
        true_box(compiled.model, data, 0)
    with pytest.raises(ValueError, match=r"body 'uam_base': visual geom \d+ is not a mesh"):
        true_box(compiled.model, data, compiled.model.body("uam_base").id)
