"""A tiny exported dataset for the publishing tests (``tests/data``, ``tests/cli``).

Import ``dataset_fixture`` (the fixture ``dataset``: (root, shards) of two episodes of 6
and 7 windows, exported once per module; do not modify it) and ``offline_fixture`` (an
autouse fixture that sets ``HF_HUB_OFFLINE=1``).
"""

from __future__ import annotations

import pytest

from pipeline.data.frames import read_frames_shard
from pipeline.data.lerobot_export import export_dataset
from tests.data.test_frames import make_shard

REPO = "local/uam-publish"


@pytest.fixture(autouse=True, name="_offline")
def offline_fixture(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="module", name="dataset")
def dataset_fixture(tmp_path_factory):
    """(root, shards) of a tiny exported dataset: two episodes of 6 and 7 windows."""
    parent = tmp_path_factory.mktemp("pub")
    folders = [make_shard(parent / "shards", seed=s, n=n)[0] for s, n in ((0, 6), (1, 7))]
    root = parent / "dataset"
    export_dataset(folders, root, repo_id=REPO, progress=False)
    return root, [read_frames_shard(f) for f in folders]
