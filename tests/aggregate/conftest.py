"""Fixtures of the aggregation tests: a tiny expert dataset and synthetic rollout shards."""

from __future__ import annotations

import pytest

from tests.data.test_frames import make_shard
from tests.train.dataset_support import (  # noqa: F401 (hub_offline: an autouse fixture)
    export_tiny_dataset,
    hub_offline,
)

REPO = "local/uam-aggregate-test"
SIZE = 32


@pytest.fixture(scope="session")
def expert_root(tmp_path_factory):
    """3 expert episodes x 6 windows at 32x32, written by the export stage's library."""
    tasks = ("grasp_bottle", "water_plant", "store_block")
    return export_tiny_dataset(tmp_path_factory, "expert", REPO, tasks, 6, SIZE)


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
