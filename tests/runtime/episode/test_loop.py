"""One oracle-driven episode per method under C2, in MuJoCo, with its metrics (issue 7)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from pipeline.config.compose import load_config
from pipeline.expert.wholebody import plan_skill
from pipeline.runtime.episode.local import oracle_episode
from pipeline.runtime.episode.loop import CommandStream
from pipeline.runtime.settings import METHODS, runtime_settings
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.synthesis import build_scene
from pipeline.tasks.goals import interaction_goal
from tests.runtime.support import hold_at, make_path


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    layout = layout_for_seed("grasp_rect_block", 0)
    scene = build_scene(layout, tmp_path_factory.mktemp("episode"))
    plan = plan_skill(layout, interaction_goal(layout))
    return scene, plan, runtime_settings(load_config(["preset=smoke"]).runtime)


@pytest.fixture(scope="module")
def runs(setup):
    scene, plan, settings = setup
    return {m: oracle_episode(scene, plan, m, "C2", settings, seed=0) for m in METHODS}


def test_every_method_runs_the_grasp_under_c2_with_its_metrics(runs):
    assert runs["mpar"].success, runs["mpar"].result.reason
    for method, out in runs.items():  # the baselines may fail the task: that is measured
        m = out.metrics
        assert out.method == method and out.condition == "C2" and out.result.reason
        assert m.chunks >= 5 and m.handoffs >= 5 and np.isfinite(m.phase_p50)
        assert np.isfinite(m.phase_p95) and m.phase_p95 >= m.phase_p50
        assert m.skipped_arc >= 0 and m.repeated_arc >= 0 and m.collisions == 0
        assert 0 <= m.rejection_rate <= 1 and np.isfinite(m.realize_p50_ms)
        for h in out.handoffs:  # C2: every chunk is at least 500 ms old at its handoff
            assert h.t_arrive - h.t_obs >= 0.5 and h.t_handoff >= h.t_arrive
        assert out.trajectory["pos"].shape[1] == 3


def test_the_trajectory_records_the_tcp_and_the_grip_command(runs):
    """The oracle grasp's recorded TCP reaches the goal and the grip closes there."""
    tr = runs["mpar"].trajectory
    n = len(tr["t"])
    assert tr["tcp"].shape == (n, 3) and tr["grip"].shape == (n,)
    goal = interaction_goal(layout_for_seed("grasp_rect_block", 0)).tcp_pos
    dist = np.linalg.norm(tr["tcp"] - goal, axis=1)
    assert dist.min() < 0.03 and dist[0] > 0.2  # starts away, reaches the block
    closed = np.flatnonzero(tr["grip"] > 0.5)
    assert closed.size and tr["grip"][0] < 0.5
    assert dist[closed[0]] < 0.03  # the close is commanded at the block
    chunks = runs["mpar"].chunks  # each chunk's gripper commands and reach are recorded
    assert all(len(c.grip) == 10 and np.isfinite(c.reach) for c in chunks)
    assert chunks[0].reach > 0.1 and not any(g > 0.5 for g in chunks[0].grip[:2])
    assert any(g > 0.5 for c in chunks for g in c.grip)


@pytest.fixture(scope="module")
def pooled(tmp_path_factory):
    """MPAR and nominal-time on two grasp scenes x two latency seeds under C2: per method,
    every handoff's phase error and the summed skipped + repeated arc."""
    settings = runtime_settings(load_config(["preset=smoke"]).runtime)
    errors, arcs = {"mpar": [], "nominal_time": []}, {"mpar": 0.0, "nominal_time": 0.0}
    for scene_seed in (0, 1):
        layout = layout_for_seed("grasp_rect_block", scene_seed)
        scene = build_scene(layout, tmp_path_factory.mktemp(f"pooled{scene_seed}"))
        plan = plan_skill(layout, interaction_goal(layout))
        for seed, method in itertools.product((0, 1), errors):
            out = oracle_episode(scene, plan, method, "C2", settings, seed=seed)
            errors[method] += [h.error for h in out.handoffs]
            arcs[method] += out.metrics.skipped_arc + out.metrics.repeated_arc
    return {m: np.array(e) for m, e in errors.items()}, arcs


def test_mpar_aligns_progress_better_than_nominal_time(runs, pooled):
    # over 4 episodes per method (about 50 handoffs), not one: a single episode's median
    # phase error moves with the plan's last bits, and nominal-time's can be near zero on
    # one seed.  The pooled mean is carried by a handoff or two (one MPAR error of 0.69 s
    # here), so the margins are on the median and the 90th percentile.  Measured on scene
    # seeds 0-1 (these), 2-3 and 4-5, MPAR against nominal-time: median 0.53, 0.58, 0.48
    # of it; 90th percentile 0.42, 0.27, 0.21; mean 0.60, 0.43, 0.30; arcs 0.20, 0.17, 0.15
    errors, arcs = pooled
    mpar, nominal = errors["mpar"], errors["nominal_time"]
    assert mpar.size >= 40 and nominal.size >= 40
    assert np.median(mpar) < 0.75 * np.median(nominal)
    assert np.percentile(mpar, 90) < 0.6 * np.percentile(nominal, 90)
    assert mpar.mean() < 0.8 * nominal.mean()
    assert arcs["mpar"] < 0.5 * arcs["nominal_time"]
    assert runs["mpar"].metrics.unsafe_publications == 0
    assert runs["nominal_time"].metrics.unsafe_publications == 0
    assert runs["mpar"].metrics.projected > 0 and runs["nominal_time"].metrics.projected == 0


def test_paired_episodes_are_deterministic(setup, runs):
    scene, plan, settings = setup
    again = oracle_episode(scene, plan, "mpar", "C2", settings, seed=0)
    a, b = again.trajectory["pos"], runs["mpar"].trajectory["pos"]
    np.testing.assert_array_equal(a, b)
    assert [h.s_tilde for h in again.handoffs] == [h.s_tilde for h in runs["mpar"].handoffs]


def test_c3_holds_the_commands_once(setup):
    scene, plan, settings = setup
    out = oracle_episode(scene, plan, "mpar", "C3", settings, seed=1, slack=0.0)
    assert out.hold is not None and out.hold[1] - out.hold[0] == pytest.approx(0.25)


def test_rejected_chunks_leave_the_robot_on_its_committed_hover(setup):
    scene, plan, settings = setup
    lim = dataclasses.replace(settings.config.limits, a_max=0.02)  # no bridge is admissible
    strict = dataclasses.replace(settings, config=dataclasses.replace(settings.config, limits=lim))
    out = oracle_episode(scene, plan, "mpar", "C1", strict, seed=0, slack=-(plan.duration - 3.0))
    m = out.metrics
    assert m.chunks >= 3 and m.rejected == m.chunks and m.handoffs == 0
    drift = np.linalg.norm(out.trajectory["pos"] - out.trajectory["pos"][0], axis=1).max()
    assert drift < 0.05 and not out.success
    assert set(m.rejection_reasons) == {"no admissible bridge"}


def test_command_stream_switches_at_the_handoff_time():
    path = make_path()
    a, b = hold_at(path, 0.25), dataclasses.replace(hold_at(path, 1.0), t_start=2.0)
    stream = CommandStream(a)
    stream.add(b)
    assert stream.active(1.999) is a and stream.active(2.0) is b
    c = dataclasses.replace(hold_at(path, 2.0), t_start=1.5)  # a later decision, earlier handoff
    stream.add(c)
    assert stream.items == [a, c]


def test_the_wall_clock_fields_come_out_of_an_episode_record_at_every_depth():
    from pipeline.runtime.episode.metrics import WALL_CLOCK, without_wall_clock

    record = {
        "metrics": {"realize_p50_ms": 3.0, "realize_p95_ms": 4.0, "phase_p50": 0.1},
        "chunks": [{"realize_ms": 1.0, "accepted": True}, {"realize_ms": 2.0, "reason": ""}],
        "success": True,
    }
    got = without_wall_clock(record)
    assert got == {
        "metrics": {"phase_p50": 0.1},
        "chunks": [{"accepted": True}, {"reason": ""}],
        "success": True,
    }
    assert record["chunks"][0]["realize_ms"] == 1.0  # a copy: the input is unchanged
    assert set(WALL_CLOCK) == {"realize_ms", "realize_p50_ms", "realize_p95_ms"}
