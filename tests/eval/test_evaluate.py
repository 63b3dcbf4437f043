"""The evaluation's registry of trial kinds: keys, jobs, crashes and summaries by kind."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.config import load_config
from pipeline.eval import evaluate as E
from pipeline.eval.local_skills import LOCAL_SKILLS
from pipeline.eval.missions import MISSIONS
from pipeline.eval.monolithic import WHOLE_TASK
from pipeline.eval.trial_kind import EvalRun, Summary
from tests.eval.eval_support import ORACLE_SMOKE

OVERRIDES = [*ORACLE_SMOKE, "eval.missions.baseline=true"]
SCENES = tuple(
    {"mission": m, "seed": s, "stage": f"{m}/{s}/scene.usda", "graph": f"g/{m}_{s}.json"}
    | {"expected": {}}
    for m, s in (("water_plant", 1), ("store_fan_block", 1))
)


@pytest.fixture(scope="module")
def ev():
    return load_config(OVERRIDES).eval


def _run(ev, tmp_path: Path, **kw) -> EvalRun:
    ckpt = tmp_path / "final"
    ckpt.mkdir(exist_ok=True)
    (ckpt / "model.safetensors").write_bytes(b"weights")
    base = {"missions_root": Path("m"), "missions": SCENES, "baseline": str(ckpt)}
    return EvalRun(ev, tmp_path / "eval", tmp_path / "report", {}, **(base | kw))


def test_the_registry_names_each_kind_once_and_a_key_has_one_kind():
    assert E.KINDS == (LOCAL_SKILLS, MISSIONS, WHOLE_TASK)
    assert len({k.name for k in E.KINDS}) == len({k.prefix for k in E.KINDS}) == 3
    assert E.kind_of("store_block/5000/C0/mpar") is LOCAL_SKILLS
    assert E.kind_of("missions/water_plant/1/full") is MISSIONS
    assert E.kind_of("whole_task/water_plant/1") is WHOLE_TASK


def test_each_kind_builds_its_own_jobs_under_its_own_keys(ev, tmp_path):
    run = _run(ev, tmp_path)
    counts = {}
    for kind in E.KINDS:
        jobs = kind.jobs(run)
        counts[kind.name] = len(jobs)
        assert all(E.kind_of(j.key) is kind and j.build is kind.run for j in jobs), kind.name
    assert counts == {"local_skills": 1, "missions": 3, "whole_task": 2}  # -R: water_plant


def test_without_mission_scenes_or_a_baseline_policy_only_the_local_trials_run(ev, tmp_path):
    no_missions = _run(ev, tmp_path, missions_root=None, missions=())
    assert [len(k.jobs(no_missions)) for k in E.KINDS] == [1, 0, 0]
    no_baseline = _run(ev, tmp_path, baseline=None)
    assert [len(k.jobs(no_baseline)) for k in E.KINDS] == [1, 3, 0]


def test_a_crashed_job_gets_its_own_kinds_failure_entry(ev, tmp_path):
    run = _run(ev, tmp_path)
    for kind in E.KINDS:
        job = kind.jobs(run)[0]
        entry = E._crashed(job, "timed out after 600 s")
        assert entry == kind.crashed(job, "timed out after 600 s") and not entry["success"]
        assert "timed out after 600 s" in str(entry["failure"]) + str(entry.get("reason"))


def test_the_baseline_summary_is_table_ones_first_column(ev, tmp_path):
    from pipeline.eval.mission_tables import cross_site_table

    run = _run(ev, tmp_path)
    whole = [{"mission": "water_plant", "success": s} for s in (True, False, False)]
    trials = {"local_skills": [], "missions": [], "whole_task": whole}
    assert WHOLE_TASK.summarise(run, {**trials, "whole_task": []}, {}) == Summary()
    assert MISSIONS.summarise(run, trials, {}) == Summary()  # no mission trial ran
    base = cross_site_table([], ["water_plant"], whole)["overall"]["baseline"]
    assert WHOLE_TASK.summarise(run, trials, {}).metrics == {
        "n_whole_task": 3,
        "mission_success_whole_task": round(base.rate, 4),
        "mission_successes_whole_task": 1,
    }
