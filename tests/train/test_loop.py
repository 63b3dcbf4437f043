"""The training loop: determinism, exact resume, outputs, metrics to the tracker."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch
from PIL import Image

from pipeline.train import checkpoint as ck
from pipeline.train.loop import HISTORY_FILE, PLOT_FILE, train
from pipeline.train.settings import schedule
from tests.train.support import recipe
from tests.train.toy import ToyFeaturePolicy, ToyGeneratorPolicy, ToyPolicy

SETTINGS = recipe(
    steps=8, batch_size=4, lr_peak=3e-3, lr_final=3e-4, warmup_steps=2, seed=7, holdout_every=3,
    log_every=2,
)  # fmt: skip


def _policy(cls=ToyPolicy, seed=0):
    torch.manual_seed(seed)
    return cls()


def _params(policy):
    return {k: v.detach().clone() for k, v in policy.state_dict().items()}


class StepTracker:
    """A tracker with StageRun's surface: ``log_metrics(metrics, step=None)``."""

    def __init__(self):
        self.steps, self.summary, self.artifacts = [], [], []

    def log_metrics(self, metrics, step=None):
        (self.summary if step is None else self.steps).append((step, dict(metrics)))

    def log_artifact(self, path, artifact_path=None):
        self.artifacts.append(path)


def test_the_same_seed_gives_the_same_losses(train_data, processor, tmp_path):
    a = train(_policy(), processor, train_data, SETTINGS, out_dir=tmp_path / "a")
    b = train(_policy(), processor, train_data, SETTINGS, out_dir=tmp_path / "b")
    assert a.losses == b.losses and len(a.losses) == 8
    for k, v in _params(a.policy).items():
        assert torch.equal(v, _params(b.policy)[k]), k
    c = train(
        _policy(),
        processor,
        train_data,
        dataclasses.replace(SETTINGS, seed=8),
        out_dir=tmp_path / "c",
    )
    assert c.losses != a.losses
    assert a.lrs == pytest.approx([schedule(SETTINGS)(s) for s in range(8)], rel=1e-12)


def test_n_straight_equals_half_resume_half(train_data, processor, tmp_path):
    straight = train(_policy(), processor, train_data, SETTINGS, out_dir=tmp_path / "straight")
    first = train(_policy(), processor, train_data, SETTINGS, out_dir=tmp_path / "split", stop_at=4)
    assert (first.first_step, first.last_step, first.final_checkpoint) == (0, 3, None)
    ckpt = ck.checkpoint_dir(tmp_path / "split", 3)
    assert first.checkpoints == (ckpt,)
    assert not (tmp_path / "split" / "checkpoints" / ck.FINAL_FILE).exists()
    fresh = _policy(seed=123)  # another init: the checkpoint's weights must win
    second = train(
        fresh, processor, train_data, SETTINGS, out_dir=tmp_path / "split", resume_from=ckpt
    )
    assert (second.first_step, second.last_step) == (4, 7)
    torch.testing.assert_close(
        torch.tensor(first.losses + second.losses), torch.tensor(straight.losses), rtol=0, atol=1e-6
    )
    for k, v in _params(straight.policy).items():
        torch.testing.assert_close(_params(second.policy)[k], v, rtol=0, atol=1e-6)
    hist = json.loads((tmp_path / "split" / HISTORY_FILE).read_text())
    assert hist["step"] == list(range(8))  # the history carries over the resume
    assert ck.final_checkpoint(tmp_path / "split") == ck.checkpoint_dir(tmp_path / "split", 7)


def test_a_policys_own_generator_resumes_too(train_data, processor, tmp_path):
    cls = ToyGeneratorPolicy
    straight = train(_policy(cls), processor, train_data, SETTINGS, out_dir=tmp_path / "s")
    first = train(_policy(cls), processor, train_data, SETTINGS, out_dir=tmp_path / "r", stop_at=3)
    ckpt = ck.checkpoint_dir(tmp_path / "r", 2)
    assert list(ck.read_trainer_state(ckpt)["rng"][0]["generators"]) == ["train_generator"]
    second = train(
        _policy(cls), processor, train_data, SETTINGS, out_dir=tmp_path / "r", resume_from=ckpt
    )
    assert first.losses + second.losses == straight.losses


def test_outputs_plot_final_checkpoint_and_per_step_metrics(train_data, processor, tmp_path):
    settings = dataclasses.replace(SETTINGS, final_step=5, ckpt_every=3)
    tracker = StepTracker()
    rep = train(_policy(), processor, train_data, settings, out_dir=tmp_path, tracker=tracker)
    names = sorted(p.name for p in (tmp_path / "checkpoints").iterdir())
    assert names == ["000002", "000005", "000007", ck.FINAL_FILE]  # every 3rd, final, last
    assert rep.final_checkpoint == ck.final_checkpoint(tmp_path) == tmp_path / "checkpoints/000005"
    with Image.open(tmp_path / PLOT_FILE) as im:
        assert im.format == "PNG" and im.size[0] > 300
    assert rep.loss_plot == tmp_path / PLOT_FILE
    assert rep.per_step_logged and [s for s, _ in tracker.steps] == [1, 3, 5, 7]
    assert set(tracker.steps[0][1]) == {"train_loss", "lr", "grad_norm", "samples_per_s"}
    assert tracker.steps[0][1]["train_loss"] == pytest.approx(sum(rep.losses[:2]) / 2)
    ((_, summary),) = tracker.summary
    assert summary["train_updates"] == 8 and summary["train_samples_per_s"] > 0
    assert summary["train_frames"] == 16 and summary["held_out_frames"] == 8
    assert (
        tmp_path / PLOT_FILE in tracker.artifacts and tmp_path / HISTORY_FILE in tracker.artifacts
    )


def test_frozen_features_train_like_the_images(train_data, processor, tmp_path):
    """With a frozen encoder, cached features give the losses that the images give."""
    feat = train(_policy(ToyFeaturePolicy), processor, train_data, SETTINGS, out_dir=tmp_path / "f")
    assert train_data.cache.features is not None
    img_policy = _policy(ToyFeaturePolicy)
    img_policy.precompute_features = None  # hide the hook: the images path
    img = train(img_policy, processor, train_data, SETTINGS, out_dir=tmp_path / "i")
    assert train_data.cache.features is None
    torch.testing.assert_close(
        torch.tensor(feat.losses), torch.tensor(img.losses), rtol=0, atol=1e-5
    )
    frozen = [n for n, p in feat.policy.named_parameters() if not p.requires_grad]
    assert frozen and all(n.startswith("vision.") for n in frozen)


def test_a_finished_range_and_a_missing_cuda_are_refused(train_data, processor, tmp_path):
    with pytest.raises(ValueError, match="nothing to train"):
        train(_policy(), processor, train_data, SETTINGS, out_dir=tmp_path, stop_at=0)
    if not torch.cuda.is_available():
        cuda = dataclasses.replace(SETTINGS, device="cuda")
        with pytest.raises(RuntimeError, match="no CUDA device"):
            train(_policy(), processor, train_data, cuda, out_dir=tmp_path)


def test_the_stage_run_gets_the_summary_and_the_plot(
    train_data, processor, tmp_path, tracked, mlflow_db
):
    from mlflow import MlflowClient

    from pipeline.config import load_config
    from pipeline.infra import tracking
    from tests.mlflow_query import runs_of

    cfg = load_config(["preset=smoke"])
    settings = dataclasses.replace(SETTINGS, steps=3, warmup_steps=1)
    with tracking.stage_run("train", cfg, ("train",)) as run:
        train(_policy(), processor, train_data, settings, out_dir=tmp_path, tracker=run)
    child = runs_of(mlflow_db, f"run:{tracked}")["train"]
    assert child.data.metrics["train_updates"] == 3.0 and child.data.metrics["train_seconds"] > 0
    names = {a.path for a in MlflowClient(mlflow_db).list_artifacts(child.info.run_id)}
    assert names == {PLOT_FILE, HISTORY_FILE}
