"""``uam-publish`` (``python -m pipeline.cli.publish``): a local copy, a table, one-line errors.

The publishing functions themselves are ``tests/data/test_publish.py``'s.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pipeline.cli.publish import main
from pipeline.data.lerobot_read import load_dataset
from pipeline.data.publish import dataset_manifest
from pipeline.infra.shards import REPO_ROOT
from tests.data.publish_support import (  # noqa: F401 (fixtures)
    REPO,
    dataset_fixture,
    offline_fixture,
)


def test_push_to_unreachable_hub_in_a_process(dataset):
    """HF_ENDPOINT points at a closed port; set before the process starts (read at import)."""
    root, _ = dataset
    before = dataset_manifest(root)
    env = {k: v for k, v in os.environ.items() if k != "HF_HUB_OFFLINE"}
    env.update(HF_ENDPOINT="http://127.0.0.1:9", HF_TOKEN="hf_not_a_real_token")
    cmd = [sys.executable, "-m", "pipeline.cli.publish", str(root), "--hub", "someone/uam-test"]
    proc = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    errors = [line for line in proc.stderr.splitlines() if line.startswith("publish: error:")]
    assert len(errors) == 1, proc.stderr[-2000:]
    msg = errors[0]
    assert "'someone/uam-test'" in msg and "http://127.0.0.1:9 could not be reached" in msg
    assert "ConnectError" in msg and f"the local dataset at {root} is intact" in msg
    assert dataset_manifest(root) == before  # byte-identical
    assert len(load_dataset(root, REPO)) == 13


def test_local_copy_table_and_one_line_errors(dataset, tmp_path, capsys):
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
