"""``uam-demo`` (``python -m pipeline.cli.demo``): overrides in, the summary printed as JSON.

The demo itself is tested in ``tests/test_demo.py``; here it is a stand-in, so only the
command line runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.cli import demo
from pipeline.config import ConfigError


def test_main_composes_the_overrides_runs_the_demo_and_prints_its_summary(
    monkeypatch, tmp_path, capsys
):
    calls = []

    def run_demo(cfg, out):
        calls.append((cfg, out))
        return {"task": cfg.demo.task, "seed": cfg.demo.seed}

    monkeypatch.setattr(demo, "run_demo", run_demo)
    assert demo.main(["--out", str(tmp_path), "demo.seed=7", "render.width=64"]) == 0
    [(cfg, out)] = calls
    assert out == tmp_path and cfg.demo.seed == 7 and cfg.render.width == 64
    assert json.loads(capsys.readouterr().out) == {"task": cfg.demo.task, "seed": 7}


def test_the_default_output_folder():
    assert demo.parser().parse_args([]).out == Path("outputs/demo")


def test_a_misspelt_demo_setting_is_refused_with_a_suggestion(tmp_path):
    with pytest.raises(ConfigError, match=r"demo.cruise_sped.*did you mean 'cruise_speed'"):
        demo.main(["--out", str(tmp_path), "demo.cruise_sped=1.0"])
