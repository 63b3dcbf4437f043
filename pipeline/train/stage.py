"""The train stage's library call: dataset -> trained policy at the fixed final step -> metrics.

Builds the policy of the ``policy`` group with the dataset's processor (quantile
stats of ``meta/stats.json``), trains it (:func:`.loop.train`) into
``<out>/checkpoints/``, reloads the checkpoint of the configured ``final_step``
(never one picked by evaluation) and measures its offline action-prediction error
on the held-out episodes (:func:`.offline_eval.offline_eval`).  The final
checkpoint is also copied to ``<out>/final/``: what the bundle stage ships.
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import torch

from pipeline.infra.atomic import replace_dir
from pipeline.policy.processor import ChunkProcessor
from pipeline.policy.registry import load_policy, make_policy
from pipeline.policy.settings import policy_kwargs
from pipeline.train.checkpoint import final_checkpoint
from pipeline.train.data import TrainData, feature_hook
from pipeline.train.features import build_feature_store
from pipeline.train.layout import FINAL_DIR
from pipeline.train.loop import train
from pipeline.train.offline_eval import offline_eval


def train_stage(
    dataset: str | Path,
    out: Path,
    *,
    repo_id: str,
    train_cfg,
    policy_cfg,
    tracker=None,
    features: Path | list[Path] | None = None,
) -> dict:
    """Train the ``policy`` group ``policy_cfg`` with the ``train`` group ``train_cfg`` on
    the LeRobot dataset ``dataset`` (``repo_id``) into ``out``; the stage's metrics.

    ``features`` is the dataset's feature store (the ``features`` stage), or a chain of
    stores (an aggregated dataset: :func:`~pipeline.train.features.open_store`).  Without
    one, a frozen-vision policy gets a store built for this run beside ``out`` and
    removed after it, so no frame is ever held in memory either way.
    """
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)  # a fresh run (DVC removes it too); resume is train(resume_from=)
    settings = train_cfg  # the train group's TrainConfig is the recipe as it is
    torch.manual_seed(settings.seed)
    processor = ChunkProcessor.from_dataset(dataset)
    name, kwargs = policy_kwargs(policy_cfg)
    policy = make_policy(name, kwargs, processor)
    with _store(dataset, repo_id, policy, features, out) as store:
        t0 = time.perf_counter()
        data = TrainData.load(
            dataset,
            repo_id,
            holdout_every=settings.holdout_every,
            features=store,
        )
        load_seconds = time.perf_counter() - t0
        return _train_and_evaluate(policy, processor, data, settings, out, tracker) | {
            "load_seconds": round(load_seconds, 3)
        }


@contextlib.contextmanager
def _store(dataset, repo_id: str, policy, features, out: Path) -> Iterator[Path | list | None]:
    """The feature store to train from: ``features``, a temporary one, or None (images)."""
    if features is not None or feature_hook(policy) is None:
        yield features
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.features-") as tmp:
        store = Path(tmp) / "features"
        build_feature_store(dataset, repo_id, policy, store)
        yield store


def _train_and_evaluate(policy, processor, data, settings, out: Path, tracker) -> dict:
    report = train(policy, processor, data, settings, out_dir=out, tracker=tracker)
    final = final_checkpoint(out)
    tmp = out / f".{FINAL_DIR}.tmp"
    shutil.copytree(final, tmp)
    replace_dir(tmp, out / FINAL_DIR)
    policy, processor = load_policy(out / FINAL_DIR, device="cpu")
    metrics = {k: v for k, v in report.metrics.items() if not k.startswith("train_loss_")}
    metrics.pop("train_samples_per_s", None)  # reported below, rounded
    n = max(1, min(settings.log_every, len(report.losses)))  # means over log_every updates
    metrics.update(
        loss_start=float(sum(report.losses[:n]) / n),
        loss_end=float(sum(report.losses[-n:]) / n),
        samples_per_s=round(report.samples_per_s, 3),
        final_step=int(final.name),
        n_train_episodes=len(data.split.train),
        n_heldout_episodes=len(data.split.held_out),
    )
    if data.split.held_out:
        ev = offline_eval(policy, processor, data, seed=settings.seed)
        metrics.update({f"offline_{k}": v for k, v in ev.items() if isinstance(v, int | float)})
    return metrics
