"""The evaluate stage on smoke: paired trials with the bundle's policy, metrics, report, MLflow."""

from __future__ import annotations

import json

from mlflow import MlflowClient

from pipeline.config import load_config
from pipeline.eval.local_skills import INDEX_FILE, TRIAL_FILE
from pipeline.eval.missions import MISSION_FILE, PLOT_FILE
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


def test_every_paired_trial_ran_and_none_crashed(smoke_run):
    root = smoke_run.root / SMOKE.paths.evaluation
    index = json.loads((root / INDEX_FILE).read_text())["trials"]
    trials = [t for t in index if not t["key"].startswith(("missions/", "whole_task/"))]
    ev = SMOKE.eval
    assert len(trials) == len(ev.tasks) * ev.trials_per_cell * len(ev.conditions) * len(ev.methods)
    assert {t["method"] for t in trials} == set(ev.methods)
    for t in trials:
        assert t["failure"] != "crash", t["reason"]
        record = json.loads((root / t["key"] / TRIAL_FILE).read_text())
        assert record["metrics"]["chunks"] >= 1 and record["chunks"]
        assert record["success"] == t["success"] and record["trajectory"]["pos"]
        assert len(record["trajectory"]["tcp"]) == len(record["trajectory"]["grip"])
        assert t["approach"] == record["approach"] and 0 <= t["approach"]["closest"] < 5
        # every observation the policy answered was answered by the expert too (the last
        # chunks may still have been in flight when the episode ended)
        assert sum(b["n"] for b in t["shadow"]) >= record["metrics"]["chunks"]
    missions = [t for t in index if t["key"].startswith("missions/")]
    assert [(t["mission"], t["variant"]) for t in missions] == [
        ("water_plant", "full"),
        ("water_plant", "full+recovery"),  # beside it on the same scene
    ]
    for t in missions:
        assert t["failure"] is None or t["failure"][0] != "crash", t["failure"]
        record = json.loads((root / t["key"] / MISSION_FILE).read_text())
        assert record["counts"]["grounding"] == [2, 2] and record["records"]
        assert record["success"] == t["success"] and (root / t["key"] / PLOT_FILE).is_file()
    whole = [t for t in index if t["key"].startswith("whole_task/")]
    scenes = [(m["mission"], m["seed"]) for m in missions if m["variant"] == "full"]
    assert [(t["mission"], t["seed"]) for t in whole] == scenes
    for t in whole:
        assert t["failure"] != "crash", t["reason"]
        record = json.loads((root / t["key"] / "whole_task.json").read_text())
        assert record["expected_milestones"] == 2 and record["metrics"]["chunks"] >= 1


def test_metrics_and_report(smoke_run):
    metrics = json.loads((smoke_run.root / "metrics" / "evaluate.json").read_text())
    assert metrics["n_trials"] == 3 and metrics["n_crashed"] == 0
    for m in SMOKE.eval.methods:
        assert 0.0 <= metrics[f"success_{m}"] <= 1.0
    report = smoke_run.root / SMOKE.paths.report
    text = (report / "report.md").read_text()
    assert "Table II" in text and "Table III" in text and "Grasp Rect" in text
    assert "Table I)" in text and "| Water plant | 0/1 | " in text  # the 3 s baseline: nothing
    assert metrics["n_missions"] == 2 and 0.0 <= metrics["mission_success_full"] <= 1.0
    assert 0.0 <= metrics["mission_success_recovery"] <= 1.0
    assert "Full system with recovery" in text and "| Local-skill tries per mission |" in text
    assert (report / "mission_water_plant.png").stat().st_size > 1000
    assert (report / "success.png").stat().st_size > 1000
    assert "Closest approach of the TCP" in text and (report / "approach.png").is_file()
    assert "Closed-loop diagnostic" in text and "| base error [cm] |" in text
    assert (report / "diagnostic.png").stat().st_size > 1000
    assert "Realization times per chunk are wall-clock figures" in text  # kept out of it
    assert "realize_ms" not in (report / "report.md").read_text()
    for m in SMOKE.eval.methods:  # the smoke DAG's trials were built in its one run
        assert metrics[f"realize_trials_{m}"] >= 1 and metrics[f"realize_first_p50_ms_{m}"] > 0
    trials = list((smoke_run.root / SMOKE.paths.evaluation).rglob("trial.json"))
    assert trials and not any("realize" in p.read_text() for p in trials)
    index = (smoke_run.root / SMOKE.paths.evaluation / "index.json").read_text()
    assert "realize" not in index


def test_the_stage_is_a_child_run_with_the_report(smoke_run):
    run = runs_of(smoke_run.uri, smoke_run.run_key)["evaluate"]
    assert run.info.status == "FINISHED" and run.data.params["eval.source"] == "policy"
    client = MlflowClient(tracking_uri=smoke_run.uri)
    names = {a.path for a in client.list_artifacts(run.info.run_id, "report")}
    assert "report/report.md" in names
