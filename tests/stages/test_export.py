"""The export stage on smoke: a stock-loadable LeRobot dataset of every rendered window."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.data.encoding import chunk_from_stock
from pipeline.data.frames import load_frame_index, read_frames_shard
from pipeline.data.lerobot_read import chunk_of
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


@pytest.fixture(scope="module")
def stock(smoke_run):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = smoke_run.root / SMOKE.paths.dataset
    steps = [k * C.CHUNK_DT for k in range(C.CHUNK_LEN)]
    return LeRobotDataset(
        SMOKE.dataset.repo_id, root=root, video_backend="pyav", delta_timestamps={C.ACTION: steps}
    )


def test_the_dataset_holds_every_rendered_window_and_loads_in_stock_lerobot(smoke_run, stock):
    frames = smoke_run.root / SMOKE.paths.frames
    shards = [read_frames_shard(frames / e["key"]) for e in load_frame_index(frames)]
    assert len(stock) == sum(len(s) for s in shards) and stock.num_episodes == len(shards)
    by_task = {s.instruction: s for s in shards}
    for idx in (0, len(stock) // 2, len(stock) - 1):
        sample = stock[idx]
        shard = by_task[sample["task"]]
        i = int(sample["frame_index"])
        base, wrist = shard.images(i)
        for key, img in ((C.OBS_IMAGE_BASE, base), (C.OBS_IMAGE_WRIST, wrist)):
            got = sample[key].numpy().transpose(1, 2, 0)
            assert got.shape == (64, 64, 3)
            assert np.abs(got - img / 255.0).mean() < 0.08  # AV1 is lossy
        assert np.array_equal(sample[C.OBS_STATE].numpy(), shard.windows.state[i])
        assert np.array_equal(chunk_of(sample[C.TARGET_CHUNK].numpy()), shard.windows.chunk[i])
        again = chunk_from_stock(
            sample[C.ACTION].numpy(), sample[C.ANCHOR_POSE].numpy(), sample[C.OBS_STATE].numpy()
        )
        assert np.array_equal(again, shard.windows.chunk[i])
        assert np.array_equal(sample["action_is_pad"].numpy(), shard.windows.chunk_is_pad[i])


def test_stats_are_exact_over_the_trained_representation(smoke_run):
    frames = smoke_run.root / SMOKE.paths.frames
    shards = [read_frames_shard(frames / e["key"]) for e in load_frame_index(frames)]
    chunk = np.concatenate([s.windows.chunk for s in shards])
    pad = np.concatenate([s.windows.chunk_is_pad for s in shards])
    valid = chunk[~pad].astype(np.float64)
    stats = json.loads((smoke_run.root / SMOKE.paths.dataset / "meta/stats.json").read_text())
    got = stats[C.TARGET_CHUNK_STATS]
    for key, q in (("q01", 0.01), ("q10", 0.1), ("q50", 0.5), ("q90", 0.9), ("q99", 0.99)):
        assert np.array_equal(np.array(got[key]), np.quantile(valid, q, axis=0)), key
    assert got["count"] == [len(valid)] and np.array_equal(got["max"], valid.max(axis=0))
    flat = chunk.reshape(len(chunk), -1).astype(np.float64)  # the stored feature's, per entry
    assert np.array_equal(stats[C.TARGET_CHUNK]["q50"], np.quantile(flat, 0.5, axis=0))
    metrics = json.loads((smoke_run.root / "metrics" / "export.json").read_text())
    assert metrics["n_windows"] == sum(len(s) for s in shards)
    run = runs_of(smoke_run.uri, smoke_run.run_key)["export"]
    assert run.data.params["dataset.repo_id"] == SMOKE.dataset.repo_id
    assert run.data.metrics["mb_per_1000_windows"] == pytest.approx(metrics["mb_per_1000_windows"])
