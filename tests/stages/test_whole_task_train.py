"""The whole_task_train stage's plumbing: its own dataset, repo_id and steps, no copied config.

No smoke DAG here (``test_whole_task.py`` reads the trained policy): ``train_stage`` is
replaced by a recorder.
"""

from __future__ import annotations

from dataclasses import replace

from pipeline.config import load_config
from stages import whole_task_train as stage


def _recorded(monkeypatch, overrides) -> tuple:
    cfg, seen = load_config(["preset=smoke", *overrides]), {}

    def train_stage(dataset, out, **kwargs):
        seen.update(dataset=dataset, out=out, **kwargs)
        return {}

    monkeypatch.setattr(stage, "train_stage", train_stage)
    stage.run(cfg, tracker=None)
    return cfg, seen


def test_the_baseline_trains_on_its_own_dataset_with_its_own_steps(monkeypatch):
    cfg, seen = _recorded(monkeypatch, ["whole_task.train_steps=6"])
    assert seen["dataset"] == stage.inputs(cfg)[0] == f"{cfg.paths.whole_task}/dataset"
    assert str(seen["out"]) == cfg.paths.whole_task_policy
    assert seen["repo_id"] == cfg.whole_task.repo_id != cfg.dataset.repo_id
    assert seen["train_cfg"] == replace(cfg.train, steps=6) and seen["policy_cfg"] is cfg.policy
    assert "features" not in seen  # its own store, built for the run


def test_without_its_own_steps_the_baseline_takes_the_train_groups(monkeypatch):
    cfg, seen = _recorded(monkeypatch, ["whole_task.train_steps=null"])
    assert seen["train_cfg"] is cfg.train
