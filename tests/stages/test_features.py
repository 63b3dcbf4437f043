"""The features stage on smoke: every frame's frozen features on disk, and train reads them."""

from __future__ import annotations

import json

import numpy as np

from pipeline.config import load_config
from pipeline.policy.registry import load_policy
from pipeline.train import features as F
from pipeline.train.layout import FINAL_DIR
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


def test_the_store_has_a_row_per_frame_of_the_trained_policys_backbone(smoke_run):
    folder = smoke_run.root / SMOKE.paths.features
    meta = F.read_meta(folder)
    info = json.loads((smoke_run.root / SMOKE.paths.dataset / "meta/info.json").read_text())
    assert meta["frozen"] and meta["n_frames"] == info["total_frames"]
    assert meta["dataset"] == F.dataset_identity(smoke_run.root / SMOKE.paths.dataset)
    policy, _ = load_policy(smoke_run.root / SMOKE.paths.policy / FINAL_DIR)
    assert meta["fingerprint"] == policy.vision_fingerprint  # what the train stage checked
    rows = np.load(folder / F.ARRAY_FILE, mmap_mode="r")
    assert rows.shape == (meta["n_frames"], *meta["row"]) and np.isfinite(rows).all()
    metrics = json.loads((smoke_run.root / "metrics" / "features.json").read_text())
    assert metrics["n_frames"] == meta["n_frames"] and metrics["frozen"] == 1
    run = runs_of(smoke_run.uri, smoke_run.run_key)["features"]
    assert run.data.metrics["n_frames"] == float(meta["n_frames"])
    assert run.data.params["policy.vision_grid"] == str(SMOKE.policy.vision_grid)
