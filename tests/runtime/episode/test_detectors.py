"""The failure monitor on real MuJoCo physics: a welded gripper closing on air or losing its
block, and the oracle's grasp episode clean and with its target moved away before the close."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config.compose import load_config
from pipeline.expert.wholebody import plan_skill
from pipeline.runtime.episode import detect as D
from pipeline.runtime.episode.detectors import failure_monitor
from pipeline.runtime.episode.local import local_episode, oracle_episode, oracle_source
from pipeline.runtime.episode.loop import EpisodeSettings
from pipeline.runtime.settings import runtime_settings
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.faults import removal, remove_object
from pipeline.sim.onboard import OnboardExtractor
from pipeline.sim.synthesis import build_scene
from pipeline.tasks.goals import interaction_goal
from tests.sim.welded import GRASP_WIDTH, close, open_data, steps, welded_scene

TH = D.DetectionThresholds()
T_CLOSE = 0.2  # s, when the welded gripper is commanded closed


def welded_run(block_y=0.0, remove_at=None, seconds=2.0):
    """The monitor's detections over a welded close at ``T_CLOSE`` (grip command 1 after it),
    the block removed at ``remove_at`` (None: never)."""
    model = welded_scene(block_y=block_y)
    data = open_data(model)
    ext = OnboardExtractor(model)
    monitor = failure_monitor(D.SkillExpectation(0.0, 30.0, GRASP_WIDTH))
    state = {"g": 0.0}

    def each(t):
        if t >= T_CLOSE - 1e-9 and state["g"] == 0.0:
            close(model, data)
            state["g"] = 1.0
        if remove_at is not None and abs(t - remove_at) < 1e-6:
            remove_object(model, data, "block")
        monitor.update(ext(data, t, state["g"]))

    steps(model, data, seconds, each)
    return monitor.detections


def test_a_gripper_closing_on_air_is_a_missed_grasp_once_it_settled():
    (det,) = welded_run(block_y=0.3)
    assert det.kind == D.MISSED_GRASP
    assert det.t == pytest.approx(T_CLOSE + TH.close_settle + TH.confirm, abs=0.005)
    assert det.signal["pad_left"] == det.signal["pad_right"] == 0.0


def test_a_block_taken_from_the_squeezing_pads_is_a_dropped_payload():
    (det,) = welded_run(remove_at=1.2)
    assert det.kind == D.DROPPED_PAYLOAD
    # the fingers close past the width (confirm) before the quiet pads' window ends
    assert 1.2 < det.t <= 1.2 + min(TH.confirm, TH.drop_window) + 0.05
    assert det.signal["opening"] < GRASP_WIDTH - TH.width_margin


def test_a_squeeze_that_holds_raises_nothing():
    assert welded_run() == []


@pytest.fixture(scope="module")
def grasp(tmp_path_factory):
    layout = layout_for_seed("grasp_rect_block", 0)
    scene = build_scene(layout, tmp_path_factory.mktemp("detect"))
    plan = plan_skill(layout, interaction_goal(layout))
    settings = runtime_settings(load_config(["preset=smoke"]).runtime)
    t_close = next(e.time for e in plan.events if e.close)
    return layout, scene, plan, settings, t_close


def moved(grasp, detection=D.DEFAULT_THRESHOLDS):
    """The oracle's grasp with its target removed 0.3 s before the plan closes, 2 s after."""
    layout, scene, plan, settings, t_close = grasp
    ep = local_episode(
        scene,
        oracle_source(plan, settings, 0),
        "mpar",
        "C0",
        settings,
        0,
        episode=EpisodeSettings(timeout=t_close + 2.0),
        detection=detection,
    )
    r = ep.runner
    r.clock.schedule(t_close - 0.3, removal(r.model, r.data, layout.target_id))
    return ep.run()


def test_the_oracle_grasp_raises_no_detection(grasp):
    _, scene, plan, settings, _ = grasp
    out = oracle_episode(scene, plan, "mpar", "C0", settings, seed=0)
    assert out.success, out.result.reason
    assert out.detections == []


def test_the_oracle_closing_where_its_target_was_is_a_missed_grasp(grasp):
    t_close = grasp[4]
    out = moved(grasp)
    assert not out.success and "pad normal forces" in out.result.reason
    kinds = [d.kind for d in out.detections]
    assert kinds == [D.MISSED_GRASP, D.LOCAL_TIMEOUT]
    det = out.detections[0]
    assert t_close + TH.close_settle <= det.t <= t_close + 1.5
    assert det.signal["opening"] < 0.01 and "past the expected width" in det.message
    silent = moved(grasp, detection=None)  # the monitor watches, it changes nothing
    assert silent.detections == []
    np.testing.assert_array_equal(silent.trajectory["pos"], out.trajectory["pos"])
    assert silent.result.reason == out.result.reason
