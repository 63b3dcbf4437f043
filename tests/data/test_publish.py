"""Publishing: atomic local copy, a datasets table on disk, and a Hub push that cannot reach.

The command line (``uam-publish``) is ``tests/cli/test_publish.py``'s.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.data.lerobot_read import chunk_of, load_dataset
from pipeline.data.publish import (
    PublishError,
    dataset_manifest,
    export_hf_dataset,
    publish_local,
    push_to_hub,
)
from tests.data.publish_support import (  # noqa: F401 (fixtures)
    REPO,
    dataset_fixture,
    offline_fixture,
)


def test_publish_local_copies_atomically(dataset, tmp_path):
    root, _ = dataset
    dest = tmp_path / "pub" / "copy"
    assert publish_local(root, dest) == dest
    assert dataset_manifest(dest) == dataset_manifest(root)
    assert len(load_dataset(dest, REPO)) == 13
    with pytest.raises(FileExistsError, match="exists"):
        publish_local(root, dest)
    (dest / "stray.txt").write_text("old")
    publish_local(root, dest, overwrite=True)
    assert dataset_manifest(dest) == dataset_manifest(root)  # replaced whole
    assert sorted(p.name for p in dest.parent.iterdir()) == ["copy"]  # no temporaries
    with pytest.raises(ValueError, match="overlaps"):
        publish_local(root, root / "inside")
    with pytest.raises(FileNotFoundError, match="not a LeRobot dataset"):
        publish_local(tmp_path / "nothing", tmp_path / "x")


def test_hf_dataset_on_disk(dataset, tmp_path):
    import datasets

    root, shards = dataset
    dest = export_hf_dataset(root, tmp_path / "hf")
    table = datasets.load_from_disk(str(dest))
    assert table.num_rows == 13
    for col in ("task", "episode_index", "frame_index", "index", C.OBS_STATE, C.TARGET_CHUNK):
        assert col in table.column_names, col
    rows = table.with_format("numpy")[:]  # all rows: column -> np.ndarray
    for ep, shard in enumerate(shards):
        sel = rows["episode_index"] == ep
        assert set(rows["task"][sel].tolist()) == {shard.instruction}
        assert np.array_equal(rows[C.OBS_STATE][sel], shard.windows.state)
        assert np.array_equal(chunk_of(rows[C.TARGET_CHUNK][sel]), shard.windows.chunk)
        assert np.array_equal(rows[C.TARGET_CHUNK_PAD][sel], shard.windows.chunk_is_pad)
        assert np.array_equal(rows["frame_index"][sel], np.arange(len(shard)))
        for k, i in enumerate(np.flatnonzero(sel).tolist()):  # the frames, decoded (AV1: lossy)
            for key, want in zip(
                (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST), shard.images(k), strict=True
            ):
                got = np.asarray(table[i][key])  # a PIL image, (H, W, 3) uint8
                assert got.shape == want.shape and np.abs(got / 255.0 - want / 255.0).mean() < 0.08
    with pytest.raises(FileExistsError):
        export_hf_dataset(root, dest)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hf"]


def test_push_offline_in_process_raises_publish_error(dataset, monkeypatch):
    # huggingface_hub reads HF_HUB_OFFLINE once at import: set its switch for this test.
    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    root, _ = dataset
    before = dataset_manifest(root)
    with pytest.raises(PublishError) as info:
        push_to_hub(root, "someone/uam-test", token="hf_not_a_real_token")
    msg = str(info.value)
    assert "\n" not in msg and "'someone/uam-test'" in msg and "could not be reached" in msg
    assert "OfflineModeIsEnabled" in msg and f"the local dataset at {root} is intact" in msg
    assert dataset_manifest(root) == before
    assert os.environ.get("HF_TOKEN") != "hf_not_a_real_token"  # the token did not leak
