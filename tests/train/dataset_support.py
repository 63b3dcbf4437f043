"""A tiny exported LeRobot dataset: the training fixtures' and the aggregation fixtures'."""

from __future__ import annotations

import os

import pytest

from tests.data.test_frames import make_shard


@pytest.fixture(autouse=True)
def hub_offline(monkeypatch):
    """No Hugging Face Hub in any test of a package whose conftest imports this fixture."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


def export_tiny_dataset(tmp_path_factory, name: str, repo: str, tasks, n: int, size: int):
    """One episode per task (seeds 0, 1, ...) x ``n`` windows at ``size`` x ``size``, written by
    the export stage's library into a fresh folder ``<name>``; the dataset's root."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from pipeline.data.lerobot_export import export_dataset  # lazy: after HF_HUB_OFFLINE is set

    parent = tmp_path_factory.mktemp(f"{name}-shards")
    shards = [make_shard(parent, task=t, seed=s, n=n, size=size)[0] for s, t in enumerate(tasks)]
    root = tmp_path_factory.mktemp(name) / "dataset"
    export_dataset(shards, root, repo_id=repo, progress=False)
    return root
