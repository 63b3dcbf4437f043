"""Fixtures of the training tests: one tiny exported LeRobot dataset per session."""

from __future__ import annotations

import pytest

from tests.data.test_frames import make_shard

REPO = "local/uam-train-test"
TASKS = ("grasp_bottle", "water_plant", "store_block")
N_WINDOWS = 8
SIZE = 32


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="session")
def dataset_root(tmp_path_factory):
    """3 episodes x 8 windows at 32x32, written by the export stage's library."""
    import os

    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from pipeline.data.lerobot_export import export_dataset

    parent = tmp_path_factory.mktemp("train-shards")
    shards = [
        make_shard(parent, task=t, seed=s, n=N_WINDOWS, size=SIZE)[0] for s, t in enumerate(TASKS)
    ]
    root = tmp_path_factory.mktemp("train-data") / "dataset"
    export_dataset(shards, root, repo_id=REPO, progress=False)
    return root


@pytest.fixture(scope="session")
def train_data(dataset_root):
    """The cached dataset with episode 2 held out (holdout_every=3)."""
    from pipeline.train.data import TrainData

    return TrainData.load(dataset_root, REPO, holdout_every=3)


@pytest.fixture(scope="session")
def processor(dataset_root):
    from pipeline.policy.processor import ChunkProcessor

    return ChunkProcessor.from_dataset(dataset_root)
