"""Executing expert plans in MuJoCo: kept rollouts, rejection reasons, records."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.expert.wholebody import plan_skill
from pipeline.planning.poly import PolyTrajectory
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.expert import ExecutionOptions, classify, execute_plan
from pipeline.sim.runner import EpisodeResult, Trace
from pipeline.sim.synthesis import (
    EpisodeRecord,
    build_scene,
    failure_counts,
    load_record,
    run_seed,
    save_record,
    synthesize,
    yield_summary,
)
from pipeline.tasks.goals import interaction_goal

SEED = 0


def _planned(task: str, tmp_path):
    layout = layout_for_seed(task, SEED)
    return build_scene(layout, tmp_path), plan_skill(layout, interaction_goal(layout))


@pytest.mark.parametrize("task", C.SKILLS)  # each about 5-10 s: all in the default suite
def test_the_expert_rollout_of_every_skill_is_kept(task, tmp_path):
    record, rollout = run_seed(task, SEED, tmp_path)
    assert rollout is not None and rollout.kept, rollout.outcome.reason
    assert record.kept and record.outcome.reason == "kept" and record.success_time is not None
    a = record.arrays
    n = a["t"].size
    assert n > 100 and a["qpos"].shape[0] == n and a["qvel"].shape[0] == n
    assert a["ref_pos"].shape == (n, 3) and a["ref_grip"].shape == (n,)
    err = np.linalg.norm(a["qpos"][:, :3] - a["ref_pos"], axis=1)
    assert err.max() < 0.06  # the controller tracks the plan
    assert "plan_event_time" in a and "plan_phase0_base_coeffs" in a
    meta, loaded = load_record(save_record(record, tmp_path / "episode.npz"))
    assert meta["kept"] and meta["task"] == task and loaded.keys() == a.keys()
    np.testing.assert_array_equal(loaded["qpos"], a["qpos"])
    assert loaded["plan_phase_name"][0] == "approach"


def _shift_base(plan, dz: float):
    """The plan with its base lowered by ``dz`` (constant term of every piece)."""
    phases = []
    for p in plan.phases:
        c = p.base.coeffs.copy()
        c[:, 0, 2] -= dz
        phases.append(dataclasses.replace(p, base=PolyTrajectory(c, p.base.durations)))
    return dataclasses.replace(plan, phases=tuple(phases))


def test_a_plan_moved_into_the_table_is_rejected_as_a_collision(tmp_path):
    scene, plan = _planned("grasp_bottle", tmp_path)
    rollout = execute_plan(scene, _shift_base(plan, 0.25))
    assert not rollout.kept and rollout.outcome.kind == "collision"
    assert rollout.outcome.reason.startswith("collision with ")
    assert rollout.outcome.reason.split(" at t=")[0].endswith(" - table_a")
    assert rollout.result.duration < plan.duration  # stopped at the contact
    assert rollout.outcome.key.startswith("collision with") and "t=" not in rollout.outcome.key


def test_a_mujoco_warning_is_its_own_rejection_reason(tmp_path):
    scene, plan = _planned("grasp_bottle", tmp_path)
    adr = scene.free_qpos_adr[scene.layout.target_id]

    def corrupt(data):
        data.qpos[adr] = math.nan

    rollout = execute_plan(scene, plan, capture=corrupt, capture_times=[0.2])
    assert rollout.outcome.kind == "mujoco_warning"
    assert rollout.outcome.reason.startswith("MuJoCo warning mjWARN_BADQ")
    assert rollout.outcome.key == "MuJoCo warning mjWARN_BADQPOS"


def _result(**kw) -> EpisodeResult:
    base = dict(
        success=False,
        success_time=None,
        collision=False,
        collision_time=None,
        collision_pair=None,
        duration=3.0,
        reason="gripper not commanded closed (g=0.00)",
        trace=Trace(),
    )
    return EpisodeResult(**{**base, **kw})


def test_classify_names_every_reason():
    assert classify(_result(success=True, reason="success")).kept
    out = classify(_result())
    assert out.kind == "predicate"
    assert out.reason == "predicate not met: gripper not commanded closed (g=0.00)"
    assert out.key == "predicate not met: gripper not commanded closed (g=#)"
    hit = classify(
        _result(collision=True, collision_time=1.5, collision_pair=("uam_rotor_0", "bottle_1/col0"))
    )
    assert hit.reason == "collision with uam_rotor_0 - bottle_1/col0 at t=1.50s"
    assert hit.key == "collision with uam_rotor - bottle/col#"
    assert classify(planning_error="pre of bottle_0: joint 2 ...").kind == "planning"
    assert classify(warning="MuJoCo warning BADQACC at t=1s").kind == "mujoco_warning"
    with pytest.raises(ValueError, match="needs an episode result"):
        classify()
    with pytest.raises(ValueError, match="record_every"):
        ExecutionOptions(record_every=0)


def test_planning_failures_are_counted_without_running_physics(monkeypatch, tmp_path):
    import pipeline.sim.synthesis as S

    def boom(*args, **kw):
        raise ValueError("pre of bottle_0: joint 2 would be 2.6 rad, outside its usable range")

    monkeypatch.setattr(S, "plan_skill", boom)
    records = synthesize("grasp_bottle", [0, 1], workdir=tmp_path)
    assert [r.outcome.kind for r in records] == ["planning", "planning"]
    assert all(r.outcome.reason.startswith("planning failed: pre of bottle_0") for r in records)
    assert all(not r.arrays and r.execution_s == 0.0 for r in records)
    assert failure_counts(records) == {
        "planning failed: pre of bottle: joint # would be # rad, outside its usable range": 2
    }
    assert yield_summary(records)["yield"] == 0.0


def test_records_round_trip_through_safetensors(tmp_path):
    arrays = {"t": np.arange(3.0), "qpos": np.ones((3, 4)), "plan_event_close": np.array([True])}
    rec = EpisodeRecord(
        "grasp_bottle", 3, classify(_result(success=True)), 1.5, 2.5, 9.0, 4.2, arrays
    )
    path = save_record(rec, tmp_path / "ep")
    assert path.suffix == ".safetensors"
    meta, loaded = load_record(path)
    assert meta["kept"] and meta["seed"] == 3 and meta["success_time"] == 4.2
    assert loaded.keys() == arrays.keys()
    for k, v in arrays.items():
        np.testing.assert_array_equal(loaded[k], v)


def test_a_perturbed_execution_leaves_the_plan_in_the_approach_and_records_the_clean_plan(
    tmp_path,
):
    scene, plan = _planned("grasp_rect_block", tmp_path)
    clean = execute_plan(scene, plan)
    opt = ExecutionOptions(perturb=0.05)
    runs = [execute_plan(scene, plan, opt, rng=np.random.default_rng(7)) for _ in range(2)]
    a, c = runs[0].arrays, clean.arrays
    assert runs[0].kept, runs[0].outcome.reason
    n = min(a["t"].size, c["t"].size)
    np.testing.assert_array_equal(a["ref_pos"][:n], c["ref_pos"][:n])  # targets: the clean plan
    dev = np.linalg.norm(a["base_pos"][:n] - c["base_pos"][:n], axis=1)
    t_app = plan.phases[0].t0 + plan.phases[0].duration
    during = (a["t"][:n] > 1.0) & (a["t"][:n] < t_app - 1.0)
    assert 0.01 < dev[during].max() < 0.08  # off the plan by centimetres during the approach
    assert dev[a["t"][:n] > t_app + 1.0].max() < 0.01  # back on it for the contact
    np.testing.assert_array_equal(a["qpos"], runs[1].arrays["qpos"])  # same seed, same bytes
    other = execute_plan(scene, plan, opt, rng=np.random.default_rng(8)).arrays
    assert not np.array_equal(other["qpos"][:n], a["qpos"][:n])


def test_the_perturbation_is_smooth_gated_and_validated():
    from pipeline.sim.expert import Perturbation

    p = Perturbation(0.05, 4.0, np.random.default_rng(0))
    t = np.linspace(-1.0, 6.0, 7001)
    off = p.offset(t)
    assert np.abs(off).max() <= 0.05 + 1e-12 and np.abs(off).max() > 0.01
    assert np.all(off[(t <= 0.0) | (t >= 4.0)] == 0.0)  # only inside the approach
    assert np.abs(np.diff(off, axis=0)).max() < 1e-3  # continuous: at most 1 mm per ms
    with pytest.raises(ValueError, match="perturb"):
        ExecutionOptions(perturb=-0.01)
    with pytest.raises(ValueError, match="rng"):
        execute_plan(None, None, ExecutionOptions(perturb=0.05))
