"""``uam-compare``: a metrics table across MLflow runs and a PNG plot."""

from __future__ import annotations

import uuid

from PIL import Image

from pipeline.cli.compare import main
from pipeline.config import load_config
from pipeline.infra import tracking


def _pipeline_run(monkeypatch, experiment: str, n_per_skill: int, seconds: float) -> None:
    monkeypatch.setenv("PIPELINE_RUN_ID", uuid.uuid4().hex)
    overrides = [f"scene.n_per_skill={n_per_skill}", f"tracking.experiment={experiment}"]
    cfg = load_config(["preset=smoke", *overrides])
    with tracking.stage_run("scenes", cfg, ("scene",)) as run:
        run.log_metrics({"n_scenes": 6 * n_per_skill, "seconds": seconds})


def test_compare_tabulates_and_plots_pipeline_runs_and_stage_runs(
    tracked, monkeypatch, tmp_path, capsys
):
    experiment = f"compare-{uuid.uuid4().hex[:8]}"
    _pipeline_run(monkeypatch, experiment, 1, 2.5)
    _pipeline_run(monkeypatch, experiment, 3, 7.0)
    png = tmp_path / "cmp.png"
    args = ["--experiment", experiment, "--plot", str(png)]
    assert main(["--metrics", "scenes.n_scenes,scenes.seconds", *args]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == [
        "run",
        "started",
        "status",
        "preset",
        "scenes.n_scenes",
        "scenes.seconds",
    ]
    rows = [line.split() for line in lines[2:4]]
    assert [r[-2:] for r in rows] == [["6", "2.5"], ["18", "7"]]  # oldest first
    assert Image.open(png).size[0] > 300
    assert (
        main(["--stage", "scenes", "--metrics", "n_scenes", "--params", "scene.n_per_skill", *args])
        == 0
    )
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines()[2:4]]
    assert [r[-2:] for r in rows] == [["1", "6"], ["3", "18"]]
    assert all(r[0].startswith("workspace@") for r in rows)  # one label scheme for all rows
    assert "params that differ (1):" in out and "scene.n_per_skill" in out.split("differ")[1]


def test_compare_warns_on_a_metric_no_run_has(tracked, monkeypatch, tmp_path, capsys):
    experiment = f"compare-{uuid.uuid4().hex[:8]}"
    _pipeline_run(monkeypatch, experiment, 1, 2.5)
    args = ["--experiment", experiment, "--plot", str(tmp_path / "c.png")]
    assert main(["--metrics", "scenes.n_scene,scenes.seconds", *args]) == 0
    captured = capsys.readouterr()
    assert (
        "warning: no run shown has a metric 'scenes.n_scene' (did you mean 'scenes.n_scenes'?)"
        in captured.err
    )
    assert "params: the same in every run shown" in captured.out


def test_compare_reports_an_unknown_experiment(tracked, capsys):
    assert main(["--metrics", "x", "--experiment", "no-such-experiment"]) == 2
    assert "no MLflow experiment 'no-such-experiment'" in capsys.readouterr().err
