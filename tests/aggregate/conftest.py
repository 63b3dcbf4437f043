"""Fixtures of the aggregation tests: a tiny expert dataset and synthetic rollout shards."""

from __future__ import annotations

import pytest

from tests.data.test_frames import make_shard

REPO = "local/uam-aggregate-test"
SIZE = 32


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="session")
def expert_root(tmp_path_factory):
    """3 expert episodes x 6 windows at 32x32, written by the export stage's library."""
    import os

    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from pipeline.data.lerobot_export import export_dataset

    parent = tmp_path_factory.mktemp("expert-shards")
    tasks = ("grasp_bottle", "water_plant", "store_block")
    shards = [make_shard(parent, task=t, seed=s, n=6, size=SIZE)[0] for s, t in enumerate(tasks)]
    root = tmp_path_factory.mktemp("expert") / "dataset"
    export_dataset(shards, root, repo_id=REPO, progress=False)
    return root


@pytest.fixture(scope="session")
def rollout_shards(tmp_path_factory):
    """Two rollouts' frames shards (5 and 3 windows), as the aggregation writes them."""
    from pipeline.data.frames import read_frames_shard

    parent = tmp_path_factory.mktemp("rollouts")
    folders = [
        make_shard(parent, task="grasp_bottle", seed=20000 + i, n=n, size=SIZE)[0]
        for i, n in enumerate((5, 3))
    ]
    return [read_frames_shard(f) for f in folders]
