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
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:4]]
    assert [r[-2:] for r in rows] == [["1", "6"], ["3", "18"]]


def test_compare_reports_an_unknown_experiment(tracked, capsys):
    assert main(["--metrics", "x", "--experiment", "no-such-experiment"]) == 2
    assert "no MLflow experiment 'no-such-experiment'" in capsys.readouterr().err
