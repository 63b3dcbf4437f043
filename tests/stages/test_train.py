"""The train stage on smoke: a compact policy trained, the fixed final checkpoint, tracking."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from mlflow import MlflowClient

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.policy.registry import load_policy
from pipeline.train.layout import FINAL_DIR
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


def test_the_stage_trains_and_keeps_the_configured_final_step(smoke_run):
    out = smoke_run.root / SMOKE.paths.policy
    final = out / FINAL_DIR
    for name in ("config.json", "model.safetensors", "processor.json", "trainer_state.json"):
        assert (final / name).is_file(), name
    state = json.loads((final / "trainer_state.json").read_text())
    assert state["step"] == SMOKE.train.steps - 1  # final_step null: the last update
    assert (out / "loss_curve.png").stat().st_size > 1000
    metrics = json.loads((smoke_run.root / "metrics" / "train.json").read_text())
    assert metrics["final_step"] == SMOKE.train.steps - 1
    assert np.isfinite([metrics["loss_start"], metrics["loss_end"]]).all()
    assert metrics["n_heldout_episodes"] == 2 and metrics["offline_pos_l2_m"] > 0
    policy, processor = load_policy(final)
    assert policy.policy_type == SMOKE.policy.name and processor.image_size == (64, 64)


def test_the_final_policy_infers_a_chunk_from_a_raw_observation(smoke_run):
    policy, processor = load_policy(smoke_run.root / SMOKE.paths.policy / FINAL_DIR)
    h, w = processor.image_size
    g = torch.Generator().manual_seed(0)
    raw = {
        C.OBS_IMAGE_BASE: torch.rand(1, 3, h, w, generator=g),
        C.OBS_IMAGE_WRIST: torch.rand(1, 3, h, w, generator=g),
        C.OBS_STATE: torch.zeros(1, C.STATE_DIM),
        "task": "take hold of the red bottle from the side",
    }
    batch = processor(raw)
    a = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(1))
    b = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(1))
    assert a.shape == (1, C.CHUNK_LEN, C.ACTION_DIM) and torch.equal(a, b)
    world = processor.decode(a[0], np.zeros(4), np.zeros(3))
    assert world.shape == (C.CHUNK_LEN, C.ACTION_DIM) and np.isfinite(world).all()


def test_losses_are_curves_on_the_child_run_and_the_plot_an_artifact(smoke_run):
    run = runs_of(smoke_run.uri, smoke_run.run_key)["train"]
    client = MlflowClient(tracking_uri=smoke_run.uri)
    history = client.get_metric_history(run.info.run_id, "train_loss")
    assert [m.step for m in history] == list(range(SMOKE.train.steps))  # log_every: 1
    assert run.data.params["policy.name"] == "compact"
    names = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"loss_curve.png", "history.json"} <= names
    assert run.data.metrics["final_step"] == pytest.approx(SMOKE.train.steps - 1)
