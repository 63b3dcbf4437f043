"""Fixtures of the training tests: one tiny exported LeRobot dataset per session."""

from __future__ import annotations

import pytest

from tests.train.dataset_support import (  # noqa: F401 (hub_offline: an autouse fixture)
    export_tiny_dataset,
    hub_offline,
)

REPO = "local/uam-train-test"
TASKS = ("grasp_bottle", "water_plant", "store_block")
N_WINDOWS = 8
SIZE = 32


@pytest.fixture(scope="session")
def dataset_root(tmp_path_factory):
    """3 episodes x 8 windows at 32x32, written by the export stage's library."""
    return export_tiny_dataset(tmp_path_factory, "train-data", REPO, TASKS, N_WINDOWS, SIZE)


@pytest.fixture(scope="session")
def train_data(dataset_root):
    """The cached dataset with episode 2 held out (holdout_every=3)."""
    from pipeline.train.data import TrainData

    return TrainData.load(dataset_root, REPO, holdout_every=3)


@pytest.fixture(scope="session")
def processor(dataset_root):
    from pipeline.policy.processor import ChunkProcessor

    return ChunkProcessor.from_dataset(dataset_root)
