"""Shared inputs of the bundle tests: a tiny compact checkpoint, stats, runtime params, a bundle.

The checkpoint is the shared tiny untrained ``compact`` policy of
:mod:`tests.policy.compact_support` saved with a processor, plus the
training-state files a real ``final/`` holds (which the bundle leaves out).
Tests that modify a bundle copy :func:`copy_bundle` first.  The fixtures are
``inputs`` and ``built`` (import ``inputs_fixture`` and ``built_fixture``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.train.checkpoint import OPTIM_JSON, OPTIM_TENSORS, TRAINER_STATE, TRAINING_ONLY_FILES

RUNTIME = {
    "realization": "mpar",
    "chunk_len": 10,
    "chunk_dt": 0.25,
    "mpar": {"weights": [1.0, 0.5], "horizon": 2.5, "nested": {"flag": True, "name": None}},
}


def processor():
    from pipeline.policy.processor import ChunkProcessor

    lo = np.linspace(-1.0, 0.0, 8)
    return ChunkProcessor(lo, lo + 2.0, lo - 0.5, lo + 0.5, (64, 64))


def write_inputs(root: Path) -> SimpleNamespace:
    """A checkpoint folder and a stats file under ``root``."""
    from tests.policy.compact_support import shared_policy

    ckpt = root / "final"
    ckpt.mkdir(parents=True)
    shared_policy().save_pretrained(ckpt)
    processor().save(ckpt)
    for name in (OPTIM_JSON, TRAINER_STATE):
        (ckpt / name).write_text("{}\n")
    (ckpt / OPTIM_TENSORS).write_bytes(b"not needed at runtime")
    stats = root / "stats.json"
    stats.write_text(json.dumps(processor().to_json()["stats"], indent=2))
    return SimpleNamespace(policy_dir=ckpt, stats_path=stats, runtime=RUNTIME)


def build(out: Path, inputs: SimpleNamespace, **kwargs):
    from pipeline.runtime.bundle.core import build_bundle

    kwargs.setdefault("extra_info", {"config_hash": "abc123"})
    kwargs.setdefault("leave_out", TRAINING_ONLY_FILES)
    return build_bundle(
        out,
        policy_dir=inputs.policy_dir,
        stats_path=inputs.stats_path,
        runtime=inputs.runtime,
        **kwargs,
    )


def smoke_bundle(root: Path) -> Path:
    """A bundle of the tiny policy with the smoke preset's runtime at ``root``/bundle."""
    from pipeline.config.compose import load_config
    from pipeline.config.validate import to_dict

    inputs = write_inputs(root / "inputs")
    inputs.runtime = to_dict(load_config(["preset=smoke"]).runtime)
    build(root / "bundle", inputs)
    return root / "bundle"


@pytest.fixture(scope="module", name="inputs")
def inputs_fixture(tmp_path_factory) -> SimpleNamespace:
    return write_inputs(tmp_path_factory.mktemp("bundle_inputs"))


@pytest.fixture(scope="module", name="built")
def built_fixture(tmp_path_factory, inputs) -> SimpleNamespace:
    """One bundle folder and its tar (do not modify: copy them)."""
    from pipeline.runtime.bundle.core import write_tar

    root = tmp_path_factory.mktemp("bundle_built")
    manifest = build(root / "bundle", inputs)
    tar = write_tar(root / "bundle", root / "bundle.tar")
    return SimpleNamespace(dir=root / "bundle", tar=tar, manifest=manifest)


def copy_bundle(built: SimpleNamespace, dst: Path) -> Path:
    shutil.copytree(built.dir, dst)
    return dst
