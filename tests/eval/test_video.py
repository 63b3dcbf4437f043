"""Rollout videos: a qpos trace rendered to an MP4 that decodes, and a keyframe strip."""

from __future__ import annotations

import av
import numpy as np
import pytest
from PIL import Image

from pipeline.eval.video import keyframe_strip, render_video
from pipeline.robot.mjio import UAMInterface
from pipeline.scene.compiler import compile_stage
from pipeline.scene.stage import write_stage
from pipeline.scenegraph.mission.mission_scene import mission_layout


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    stage = write_stage(mission_layout("water_plant", 0), tmp_path_factory.mktemp("video"))
    model = compile_stage(stage).model
    q0 = model.key_qpos[0].copy()
    t = np.arange(0.0, 2.0, 0.05)
    qpos = np.repeat(q0[None], len(t), axis=0)
    base = UAMInterface(model).base_qadr
    qpos[:, base] += np.linspace(0.0, 1.0, len(t))  # the base flies 1 m along x
    return stage, t, qpos


def test_a_trace_becomes_an_mp4_of_the_expected_frames(trace, tmp_path):
    stage, t, qpos = trace
    path = render_video(stage, t, qpos, tmp_path / "m.mp4", width=160, height=120, fps=10)
    with av.open(str(path)) as f:
        assert f.streams.video[0].codec_context.name == "h264"  # what browsers play
        frames = [fr.to_ndarray(format="rgb24") for fr in f.decode(video=0)]
    again = render_video(stage, t, qpos, tmp_path / "again" / "m.mp4", width=160, height=120)
    assert again.read_bytes() == path.read_bytes()
    assert len(frames) == 20 and frames[0].shape == (120, 160, 3)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0  # it moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["again", "m.mp4"]  # no temporary
    strip = keyframe_strip(stage, t, qpos, tmp_path / "s.png", n=4, size=(80, 60))
    assert Image.open(strip).size == (320, 60)


def test_bad_traces_and_sizes_are_refused(trace, tmp_path):
    stage, t, qpos = trace
    with pytest.raises(ValueError, match="must be even"):
        render_video(stage, t, qpos, tmp_path / "m.mp4", width=161)
    with pytest.raises(ValueError, match="matching t"):
        render_video(stage, t[:3], qpos, tmp_path / "m.mp4")
    with pytest.raises(ValueError, match="columns, the scene's model"):
        render_video(stage, t, qpos[:, :5], tmp_path / "m.mp4")
    assert not (tmp_path / "m.mp4").exists()
