"""The foundation demo end to end (what `make repro` runs today), at a small image size."""

import json

import numpy as np
import pytest
from PIL import Image

from pipeline.config import load_config
from pipeline.demo import run_demo


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    summary = run_demo(load_config(["render.width=64", "render.height=64"]), out)
    written = json.loads((out / "summary.json").read_text())
    assert written == json.loads(json.dumps(summary))  # the returned summary is the written one
    return out, written


def test_the_demo_grasps_the_bottle_and_flies_to_the_other_site_without_collision(demo):
    _, summary = demo
    assert summary["task"] == "grasp_bottle"
    assert summary["predicate_success"], summary["predicate_reason"]
    assert not summary["collision"], summary["collision_pair"]
    assert summary["tracking_rms_m"] < 0.15
    assert summary["path_length_m"] > 5.0  # it really crossed the room
    assert "bottle" in summary["instruction"]


def test_the_demo_writes_the_scene_and_both_camera_images_at_every_milestone(demo):
    out, summary = demo
    assert (out / "scene" / "scene.usda").is_file()
    for milestone in ("start", "reach", "lifted", "doorway", "arrival"):
        base = np.asarray(Image.open(out / f"{milestone}_base.png"))
        wrist = np.asarray(Image.open(out / f"{milestone}_wrist.png"))
        assert base.shape == wrist.shape == (64, 64, 3)
        assert base.std() > 5 and wrist.std() > 5
        assert not np.array_equal(base, wrist)
    assert len(summary["images"]) == 10
    assert (out / "flight.png").stat().st_size > 10_000
    assert not list(out.glob(".*"))  # no temporary files left behind
