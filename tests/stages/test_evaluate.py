"""The evaluate stage on smoke: paired trials with the bundle's policy, metrics, report, MLflow."""

from __future__ import annotations

import json

from mlflow import MlflowClient

from pipeline.config import load_config
from pipeline.eval.local_skills import INDEX_FILE, TRIAL_FILE
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


def test_every_paired_trial_ran_and_none_crashed(smoke_run):
    root = smoke_run.root / SMOKE.paths.evaluation
    trials = json.loads((root / INDEX_FILE).read_text())["trials"]
    ev = SMOKE.eval
    assert len(trials) == len(ev.tasks) * ev.trials_per_cell * len(ev.conditions) * len(ev.methods)
    assert {t["method"] for t in trials} == set(ev.methods)
    for t in trials:
        assert t["failure"] != "crash", t["reason"]
        record = json.loads((root / t["key"] / TRIAL_FILE).read_text())
        assert record["metrics"]["chunks"] >= 1 and record["chunks"]
        assert record["success"] == t["success"] and record["trajectory"]["pos"]


def test_metrics_and_report(smoke_run):
    metrics = json.loads((smoke_run.root / "metrics" / "evaluate.json").read_text())
    assert metrics["n_trials"] == 3 and metrics["n_crashed"] == 0
    for m in SMOKE.eval.methods:
        assert 0.0 <= metrics[f"success_{m}"] <= 1.0
    report = smoke_run.root / SMOKE.paths.report
    text = (report / "report.md").read_text()
    assert "Table II" in text and "Table III" in text and "Grasp Rect" in text
    assert (report / "success.png").stat().st_size > 1000


def test_the_stage_is_a_child_run_with_the_report(smoke_run):
    run = runs_of(smoke_run.uri, f"run:{smoke_run.run_id}")["evaluate"]
    assert run.info.status == "FINISHED" and run.data.params["eval.source"] == "policy"
    client = MlflowClient(tracking_uri=smoke_run.uri)
    names = {a.path for a in client.list_artifacts(run.info.run_id, "report")}
    assert "report/report.md" in names
