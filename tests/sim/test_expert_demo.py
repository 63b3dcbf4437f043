"""The expert demo: one planned and executed episode per skill with an image strip."""

from __future__ import annotations

import json

import numpy as np
from PIL import Image

from pipeline.expert_demo import N_FRAMES, frame_times, run_expert_demo


def test_the_demo_writes_a_strip_and_a_summary(tmp_path):
    seen = []
    returned = run_expert_demo(
        tmp_path, 0, ["grasp_bottle"], 64, on_skill=lambda *a: seen.append(a)
    )
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary == returned and seen == [("grasp_bottle", summary["skills"]["grasp_bottle"])]
    entry = summary["skills"]["grasp_bottle"]
    assert entry["kept"] and entry["reason"] == "kept"
    assert entry["planning_s"] > 0 and entry["execution_s"] > 0
    assert len(entry["frames"]) == N_FRAMES and entry["frames"][0].startswith("approach")
    img = np.asarray(Image.open(tmp_path / entry["strip"]))
    assert img.shape == (2 * 64, N_FRAMES * 64, 3)
    assert img[64:].std() > 5  # the wrist row is not blank


class _Phase:
    def __init__(self, name, t0, duration):
        self.name, self.t0, self.duration = name, t0, duration


class _Plan:
    phases = (_Phase("approach", 0.0, 3.0), _Phase("pour", 3.0, 4.0), _Phase("settle", 7.0, 1.0))


def test_frame_times_cover_start_phase_ends_and_long_phases():
    times = frame_times(_Plan(), 4)
    assert times == sorted(times) and len(times) == 4
    assert times[0] == 0.05 and 2.9 < times[2] < 3.0 + 4.0
    assert 6.9 < max(times) < 7.0
