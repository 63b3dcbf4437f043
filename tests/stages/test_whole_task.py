"""The baseline's stages on smoke: complete-mission demonstrations and the whole-task policy."""

from __future__ import annotations

import json

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.policy.registry import load_policy
from pipeline.train.layout import FINAL_DIR
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


def test_complete_missions_are_recorded_rendered_and_exported(smoke_run):
    root = smoke_run.root / SMOKE.paths.whole_task
    index = json.loads((root / "rollouts" / "index.json").read_text())["episodes"]
    assert [(e["task"], e["kept"]) for e in index] == [("water_plant", True)]
    assert index[0]["instruction"].startswith(("water", "pour", "use"))
    info = json.loads((root / "dataset" / "meta" / "info.json").read_text())
    metrics = json.loads((smoke_run.root / "metrics" / "whole_task.json").read_text())
    assert info["total_episodes"] == metrics["n_episodes"] == 1
    assert info["total_frames"] == metrics["n_windows"] > 60  # a whole mission, not one skill
    stats = json.loads((root / "dataset" / "meta" / "stats.json").read_text())
    local = json.loads((smoke_run.root / SMOKE.paths.dataset / "meta" / "stats.json").read_text())
    chunk = C.TARGET_CHUNK_STATS
    assert stats[chunk]["q99"] != local[chunk]["q99"]  # its own normalisation


def test_the_whole_task_policy_trains_with_the_same_recipe(smoke_run):
    final = smoke_run.root / SMOKE.paths.whole_task_policy / FINAL_DIR
    _, processor = load_policy(final)
    stats = json.loads(
        (smoke_run.root / SMOKE.paths.whole_task / "dataset" / "meta" / "stats.json").read_text()
    )
    assert processor.chunk_q99.tolist() == stats[C.TARGET_CHUNK_STATS]["q99"]
    train = json.loads((smoke_run.root / "metrics" / "whole_task_train.json").read_text())
    local = json.loads((smoke_run.root / "metrics" / "train.json").read_text())
    # the same training figures (one smoke episode leaves none held out for the offline ones)
    assert "final_step" in train and set(train) <= set(local)
    # whole_task.train_steps (3) replaces train.steps (4): the last update is the final one
    assert SMOKE.whole_task.train_steps != SMOKE.train.steps
    assert train["final_step"] == SMOKE.whole_task.train_steps - 1
    assert local["final_step"] == SMOKE.train.steps - 1
    run = runs_of(smoke_run.uri, smoke_run.run_key)["whole_task_train"]
    assert run.data.params["train.steps"] == str(SMOKE.train.steps)
    assert run.data.params["whole_task.train_steps"] == str(SMOKE.whole_task.train_steps)
    assert run.data.params["whole_task.repo_id"] == SMOKE.whole_task.repo_id
