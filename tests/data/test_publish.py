"""Publishing: atomic local copy, a datasets table on disk, and a Hub push that cannot reach."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.data.frames import read_frames_shard
from pipeline.data.lerobot_export import export_dataset, load_dataset
from pipeline.data.publish import (
    PublishError,
    dataset_manifest,
    export_hf_dataset,
    main,
    publish_local,
    push_to_hub,
)
from pipeline.infra.shards import REPO_ROOT
from tests.data.test_frames import make_shard

REPO = "local/uam-publish"


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """(root, shards) of a tiny exported dataset: two episodes of 6 and 7 windows."""
    parent = tmp_path_factory.mktemp("pub")
    folders = [make_shard(parent / "shards", seed=s, n=n)[0] for s, n in ((0, 6), (1, 7))]
    root = parent / "dataset"
    export_dataset(folders, root, repo_id=REPO, progress=False)
    return root, [read_frames_shard(f) for f in folders]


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
    assert not any(col.startswith("observation.images") for col in table.column_names)
    rows = table.with_format("numpy")[:]  # all rows: column -> np.ndarray
    for ep, shard in enumerate(shards):
        sel = rows["episode_index"] == ep
        assert set(rows["task"][sel].tolist()) == {shard.instruction}
        assert np.array_equal(rows[C.OBS_STATE][sel], shard.windows.state)
        assert np.array_equal(rows[C.TARGET_CHUNK][sel], shard.windows.chunk)
        assert np.array_equal(rows[C.TARGET_CHUNK_PAD][sel], shard.windows.chunk_is_pad)
        assert np.array_equal(rows["frame_index"][sel], np.arange(len(shard)))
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


def test_push_to_unreachable_hub_via_cli(dataset):
    """HF_ENDPOINT points at a closed port; set before the process starts (read at import)."""
    root, _ = dataset
    before = dataset_manifest(root)
    env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
    env.update(HF_ENDPOINT="http://127.0.0.1:9", HF_TOKEN="hf_not_a_real_token")
    cmd = [sys.executable, "-m", "pipeline.data.publish", str(root), "--hub", "someone/uam-test"]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    errors = [line for line in proc.stderr.splitlines() if line.startswith("publish: error:")]
    assert len(errors) == 1, proc.stderr[-2000:]
    msg = errors[0]
    assert "'someone/uam-test'" in msg and "http://127.0.0.1:9 could not be reached" in msg
    assert "ConnectError" in msg and f"the local dataset at {root} is intact" in msg
    assert dataset_manifest(root) == before  # byte-identical
    assert len(load_dataset(root, REPO)) == 13


def test_cli_local_copy_and_one_line_errors(dataset, tmp_path, capsys):
    root, _ = dataset
    dest = tmp_path / "copy"
    assert main([str(root), "--to", str(dest)]) == 0
    assert capsys.readouterr().out.strip() == str(dest)
    assert main([str(root), "--to", str(dest)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("publish: error:") and "exists" in err
    assert main([str(root), "--to", str(dest), "--overwrite"]) == 0
    assert main([str(root), "--hf-dataset", str(tmp_path / "hf")]) == 0
    assert (tmp_path / "hf").is_dir()
    with pytest.raises(SystemExit) as exit_info:  # argparse: exactly one target
        main([str(root)])
    assert exit_info.value.code == 2
