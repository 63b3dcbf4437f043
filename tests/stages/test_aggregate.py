"""The aggregate stage on smoke: a round rolled out, relabelled, appended, retrained, deployed."""

from __future__ import annotations

import json
import shutil

import numpy as np

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.data.frames import read_frames_shard
from pipeline.data.lerobot_read import load_dataset
from pipeline.infra.executor import SerialExecutor
from pipeline.policy.registry import load_policy
from pipeline.train.features import open_store
from pipeline.train.layout import DEPLOYED_STATS, FINAL_DIR
from stages.aggregate import aggregate

SMOKE = load_config(["preset=smoke"])


def test_one_round_rolls_out_every_skill_on_fresh_seeds_and_indexes_how_each_ended(smoke_run):
    rollouts = smoke_run.root / SMOKE.paths.aggregate / "round1" / "rollouts"
    index = json.loads((rollouts / "index.json").read_text())["rollouts"]
    assert [e["key"] for e in index] == [
        f"{s}/{SMOKE.aggregate.seed_base}" for s in SMOKE.task.skills
    ]
    for e in index:
        assert e["condition"] in SMOKE.aggregate.conditions and e["reason"]
        assert 0 <= e["n_windows"] <= e["n_recorded"]
        if e["n_windows"]:
            shard = read_frames_shard(rollouts / e["key"])
            assert len(shard) == e["n_windows"] and shard.meta["source"] == 1
            assert shard.size == (SMOKE.render.height, SMOKE.render.width)
            np.testing.assert_allclose(shard.windows.times, np.arange(len(shard)) * C.CHUNK_DT)


def test_the_round_appends_its_windows_to_the_expert_dataset_and_retrains_on_the_union(smoke_run):
    root = smoke_run.root
    rdir = root / SMOKE.paths.aggregate / "round1"
    index = json.loads((rdir / "rollouts" / "index.json").read_text())["rollouts"]
    expert = load_dataset(root / SMOKE.paths.dataset, SMOKE.dataset.repo_id)
    union = load_dataset(rdir / "dataset", SMOKE.dataset.repo_id)
    added = sum(e["n_windows"] for e in index)
    assert union.meta.total_frames == expert.meta.total_frames + added
    source = np.asarray(union.hf_dataset.with_format("numpy")[:][C.SOURCE]).reshape(-1)
    assert (source == 0).sum() == expert.meta.total_frames and (source == 1).sum() == added
    store = open_store([root / SMOKE.paths.features, rdir / "features"], rdir / "dataset")
    assert len(store) == union.meta.total_frames
    assert (rdir / "policy" / FINAL_DIR / "model.safetensors").is_file()


def test_the_last_rounds_policy_is_deployed_with_its_datasets_stats_and_the_rounds_reported(
    smoke_run,
):
    root = smoke_run.root
    deployed = root / SMOKE.paths.deployed_policy
    rdir = root / SMOKE.paths.aggregate / "round1"
    final = (deployed / FINAL_DIR / "model.safetensors").read_bytes()
    assert final == (rdir / "policy" / FINAL_DIR / "model.safetensors").read_bytes()
    assert (deployed / DEPLOYED_STATS).read_bytes() == (
        rdir / "dataset/meta/stats.json"
    ).read_bytes()
    load_policy(deployed / FINAL_DIR)
    rounds = json.loads((root / SMOKE.paths.aggregate / "rounds.json").read_text())["rounds"]
    assert [r["round"] for r in rounds] == [1] and rounds[0]["rollouts"] == len(SMOKE.task.skills)
    metrics = json.loads((root / "metrics" / "aggregate.json").read_text())
    assert metrics["rounds"] == 1 and metrics["round1_rollouts"] == len(SMOKE.task.skills)
    assert 0.0 <= metrics["round1_success_rate"] <= 1.0 and metrics["peak_memory_mb"] > 0
    report = (root / SMOKE.paths.report / "report.md").read_text()
    assert "## Closed-loop data aggregation" in report


def test_a_second_run_reuses_the_round_and_writes_the_same_bytes(smoke_run, tmp_path, monkeypatch):
    for rel in (SMOKE.paths.aggregate, SMOKE.paths.dataset, SMOKE.paths.features):
        shutil.copytree(smoke_run.root / rel, tmp_path / rel)
    shutil.copytree(smoke_run.root / SMOKE.paths.policy, tmp_path / SMOKE.paths.policy)
    monkeypatch.chdir(tmp_path)
    metrics = aggregate(SMOKE, SerialExecutor())
    assert (metrics["round1_reused"], metrics["round1_built"]) == (1, 0)
    for name in ("rounds.json", "rounds.png"):  # what the cache held is not in them
        again = (tmp_path / SMOKE.paths.aggregate / name).read_bytes()
        assert again == (smoke_run.root / SMOKE.paths.aggregate / name).read_bytes(), name
