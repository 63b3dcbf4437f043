"""The fine-tuning loop (paper, Sec. IV): AdamW, warm-up + cosine, clipping, checkpoints.

One code path for one CPU, one GPU or several: ``accelerate.Accelerator`` places the
model, wraps it for data parallelism when launched with ``accelerate launch`` on several
devices (each process takes every ``world``-th row of the global batch, so the global
batch and the sampler state are the same everywhere) and adds bf16 autocast on a CUDA
device that supports it (``mixed_precision="auto"``); the CPU trains in fp32.

Determinism: the global RNGs are seeded with ``train.seed`` when the loop starts (after
the caller built the policy), the batches come from the seeded
:class:`~pipeline.train.data.BatchSampler`, and a checkpoint stores every RNG state and
the sampler position (and the states of any ``torch.Generator`` the policy holds, which
is where the compact policy draws its flow noise), so ``N`` updates straight equal
``N/2``, resume, ``N/2`` on the CPU.

Outputs under ``out_dir``: ``checkpoints/<step:06d>/`` (see :mod:`.checkpoint`),
``checkpoints/final.json`` once the fixed ``final_step`` is reached, ``history.json``
(loss, lr and gradient norm per update) and ``loss_curve.png``.  Metrics go to the
tracker: every ``log_every`` updates with ``step=`` (the child run's curves), and the
run's summary at the end.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from pipeline import constants as C
from pipeline.config.schema import TrainConfig
from pipeline.infra.atomic import write_json
from pipeline.policy.processor import ChunkProcessor
from pipeline.train import checkpoint as ckpt_io
from pipeline.train.data import FEATURES_KEY, IMAGE_KEYS, TrainData
from pipeline.train.plots import plot_loss
from pipeline.train.schedule import make_scheduler
from pipeline.train.settings import resume_mismatch, schedule, to_json

HISTORY_FILE = "history.json"
PLOT_FILE = "loss_curve.png"


@dataclass(frozen=True)
class TrainReport:
    """What one call of :func:`train` did."""

    policy: torch.nn.Module  # the trained policy (unwrapped), possibly a reloaded instance
    first_step: int  # first update this call ran (> 0 when resumed)
    last_step: int  # last update this call ran
    losses: tuple[float, ...]  # per update of this call
    lrs: tuple[float, ...]
    checkpoints: tuple[Path, ...]
    final_checkpoint: Path | None  # the fixed final step's, once reached
    seconds: float  # inside updates (batching included, checkpoint writing not)
    samples_per_s: float  # global samples per second of update time
    loss_plot: Path | None
    metrics: dict = field(default_factory=dict)  # the summary logged to the tracker
    per_step_logged: bool = False  # whether the tracker took per-update metrics


def make_accelerator(settings: TrainConfig):
    """An ``Accelerator`` for ``settings.device`` with bf16 where the device has it."""
    from accelerate import Accelerator  # lazy: accelerate, only on this path

    cuda = settings.device == "cuda"
    if cuda and not torch.cuda.is_available():
        raise RuntimeError("train.device is 'cuda' but no CUDA device is available")
    bf16 = cuda and torch.cuda.is_bf16_supported()
    if settings.mixed_precision == "bf16" and not bf16:
        raise RuntimeError("train.mixed_precision is 'bf16' but the device does not support it")
    mp = "bf16" if bf16 and settings.mixed_precision != "no" else "no"
    return Accelerator(cpu=not cuda, mixed_precision=mp)


def seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)  # noqa: NPY002 (a policy may draw from the legacy global RNG)
    random.seed(seed)


def prepare_batch(processor: ChunkProcessor, raw: dict, device) -> dict:
    """Normalise a raw batch with the processor and move its tensors to ``device``.

    A batch carrying cached features (:data:`FEATURES_KEY`) has no images, which
    ``ChunkProcessor.__call__`` requires; for it the state and chunk are normalised with
    the processor's own methods (the same arithmetic).
    """
    if all(k in raw for k in IMAGE_KEYS):
        out = processor(raw)
    else:
        if FEATURES_KEY not in raw:
            raise KeyError(f"batch has neither images nor {FEATURES_KEY!r}")
        out = dict(raw)
        out[C.OBS_STATE] = processor.normalize_state(raw[C.OBS_STATE])
        if C.TARGET_CHUNK in raw:
            out[C.TARGET_CHUNK] = processor.normalize_chunk(raw[C.TARGET_CHUNK])
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in out.items()}


def _step_logger(tracker):
    if tracker is None:
        return None
    return lambda metrics, step: tracker.log_metrics(metrics, step=step)


def train(
    policy,
    processor: ChunkProcessor,
    data: TrainData,
    settings: TrainConfig,
    *,
    out_dir: str | Path,
    tracker=None,
    resume_from: str | Path | None = None,
    stop_at: int | None = None,
) -> TrainReport:
    """Train ``policy`` on ``data`` for updates ``[start, min(steps, stop_at))`` (module doc).

    ``start`` is 0, or the step after ``resume_from``'s.  The policy must be built (and
    its random initialisation drawn) by the caller; when resuming, the checkpoint's
    policy is loaded with ``type(policy).from_pretrained`` and replaces it (the report
    holds the trained instance).  ``stop_at`` ends this call early (a checkpoint is always
    written at its last update), e.g. to split a run over preemptible jobs.
    """
    out_dir = Path(out_dir)
    data.check_processor(processor)
    acc = make_accelerator(settings)
    if settings.batch_size % acc.num_processes:
        raise ValueError(
            f"train.batch_size {settings.batch_size} is not a multiple of the "
            f"{acc.num_processes} processes"
        )
    start, state = 0, None
    if resume_from is not None:
        policy, state = _resume_policy(resume_from, policy, processor, settings)
        start = int(state["step"]) + 1
    end = settings.steps if stop_at is None else min(settings.steps, int(stop_at))
    if start >= end:
        raise ValueError(f"nothing to train: updates [{start}, {end})")

    policy.to(acc.device)
    data.cache.attach_features(policy)  # frozen features, if the policy has the hook
    optimizer = torch.optim.AdamW(
        policy.trainable_parameters(),
        lr=settings.lr_peak,
        betas=settings.betas,
        eps=settings.eps,
        weight_decay=settings.weight_decay,
    )
    scheduler = make_scheduler(optimizer, schedule(settings))
    sampler = data.sampler(settings.batch_size, settings.seed, settings.event_repeat)
    history = {"step": [], "loss": [], "lr": [], "grad_norm": []}
    if state is not None:
        ckpt_io.load_optimizer_state(resume_from, policy, optimizer)
        scheduler.load_state_dict(state["scheduler"])
        sampler.load_state_dict(state["sampler"])
        history = {k: list(state["history"].get(k, [])) for k in history}
    model, opt = acc.prepare(policy, optimizer)
    if state is not None:
        _restore_rng(state, acc, policy)
    else:
        seed_everything(settings.seed + acc.process_index)  # each process its own noise

    log_step = _step_logger(tracker) if acc.is_main_process else None
    run = _Run(acc, model, opt, optimizer, scheduler, sampler, processor, data, settings)
    saved: list[Path] = []
    busy = win_busy = 0.0  # seconds inside updates (batching included, checkpoints not)
    model.train()
    for step in range(start, end):
        t0 = time.perf_counter()
        loss, lr, gnorm = run.update()
        dt = time.perf_counter() - t0
        busy, win_busy = busy + dt, win_busy + dt
        if not math.isfinite(loss):
            raise FloatingPointError(f"training loss is {loss} at update {step}")
        for k, v in zip(history, (step, loss, lr, gnorm), strict=True):
            history[k].append(v)
        if (step + 1) % settings.log_every == 0 or step == end - 1:
            n = (step - start) % settings.log_every + 1
            if log_step:
                mean = float(np.mean(history["loss"][-n:]))
                rate = n * settings.batch_size / max(win_busy, 1e-9)
                metrics = {"train_loss": mean, "lr": lr, "grad_norm": gnorm, "samples_per_s": rate}
                log_step(metrics, step)
            win_busy = 0.0
        every = settings.ckpt_every and (step + 1) % settings.ckpt_every == 0
        if every or step in (settings.final_step_index, end - 1):
            saved.append(run.save(out_dir, step, history, acc.unwrap_model(model)))

    final = None
    if acc.is_main_process and end - 1 >= settings.final_step_index:
        ckpt_io.mark_final(out_dir, settings.final_step_index)
        final = ckpt_io.checkpoint_dir(out_dir, settings.final_step_index)
    n_run = end - start
    losses = history["loss"][-n_run:]
    metrics = {
        "train_loss_first": losses[0],
        "train_loss_last": float(np.mean(losses[-settings.log_every :])),
        "train_samples_per_s": n_run * settings.batch_size / max(busy, 1e-9),
        "train_seconds": busy,
        "train_updates": n_run,
        "train_last_step": end - 1,
        "frame_cache_mb": data.cache.nbytes / 1e6,
        "train_frames": len(data.train_rows),
        "held_out_frames": len(data.held_out_rows),
    }
    plot = _write_outputs(out_dir, history, metrics, tracker) if acc.is_main_process else None
    acc.wait_for_everyone()
    return TrainReport(
        policy=acc.unwrap_model(model),
        first_step=start,
        last_step=end - 1,
        losses=tuple(losses),
        lrs=tuple(history["lr"][-n_run:]),
        checkpoints=tuple(saved),
        final_checkpoint=final,
        seconds=busy,
        samples_per_s=metrics["train_samples_per_s"],
        loss_plot=plot,
        metrics=metrics,
        per_step_logged=log_step is not None,
    )


def _write_outputs(out_dir: Path, history: dict, metrics: dict, tracker) -> Path:
    """history.json and the loss plot; the summary and both files to the tracker."""
    write_json(out_dir / HISTORY_FILE, history)
    plot = plot_loss(history["step"], history["loss"], history["lr"], out_dir / PLOT_FILE)
    if tracker is not None:
        tracker.log_metrics(metrics)
        tracker.log_artifact(plot)
        tracker.log_artifact(out_dir / HISTORY_FILE)
    return plot


def _resume_policy(ckpt, policy, processor: ChunkProcessor, settings: TrainConfig):
    """Check a checkpoint against this run, then load its policy (module doc of .checkpoint)."""
    state = ckpt_io.read_trainer_state(ckpt)
    if state.get("policy_type") != policy.policy_type:
        raise ckpt_io.CheckpointError(
            f"{ckpt}: a {state.get('policy_type')!r} checkpoint, this run trains "
            f"{policy.policy_type!r}"
        )
    diff = resume_mismatch(settings, state.get("settings", {}))
    if diff:
        raise ckpt_io.CheckpointError(f"{ckpt}: train settings differ (checkpoint, now): {diff}")
    if ckpt_io.load_processor(ckpt).to_json() != processor.to_json():
        raise ckpt_io.CheckpointError(
            f"{ckpt}: its processor (normalisation stats, image size) is not this dataset's"
        )
    return ckpt_io.load_policy(ckpt, type(policy)), state


def _restore_rng(state: dict, acc, policy) -> None:
    """Each process gets back its own RNG states (a checkpoint stores one per process)."""
    per_process = state["rng"]
    if len(per_process) != acc.num_processes:
        raise ckpt_io.CheckpointError(
            f"checkpoint of {len(per_process)} processes, this run has {acc.num_processes}: "
            "an exact resume needs the same number"
        )
    ckpt_io.set_rng_state(per_process[acc.process_index], policy)


@dataclass
class _Run:
    """The per-update work and checkpointing of one :func:`train` call."""

    acc: object
    model: torch.nn.Module
    opt: object  # the accelerate-wrapped optimiser
    optimizer: torch.optim.Optimizer  # the raw one (its state_dict is checkpointed)
    scheduler: object
    sampler: object
    processor: ChunkProcessor
    data: TrainData
    settings: TrainConfig

    def update(self) -> tuple[float, float, float]:
        """One optimiser update: (loss averaged over processes, its lr, gradient norm)."""
        acc = self.acc
        rows = self.sampler.next_batch()[acc.process_index :: acc.num_processes]
        batch = prepare_batch(self.processor, self.data.cache.batch(rows), acc.device)
        lr = float(self.optimizer.param_groups[0]["lr"])
        loss, _ = self.model(batch)
        acc.backward(loss)
        gnorm = float("nan")
        params = [p for g in self.optimizer.param_groups for p in g["params"]]
        if self.settings.grad_clip_norm is not None:
            gnorm = float(acc.clip_grad_norm_(params, self.settings.grad_clip_norm))
        self.opt.step()
        self.scheduler.step()
        self.opt.zero_grad(set_to_none=True)
        return float(acc.reduce(loss.detach(), reduction="mean")), lr, gnorm

    def save(self, out_dir: Path, step: int, history: dict, policy) -> Path:
        from accelerate.utils import gather_object  # lazy: accelerate, only on this path

        path = ckpt_io.checkpoint_dir(out_dir, step)
        rng = gather_object([ckpt_io.rng_state(policy)])  # one per process, in rank order
        if self.acc.is_main_process:
            ckpt_io.save_checkpoint(
                out_dir,
                step,
                policy=policy,
                processor=self.processor,
                optimizer=self.optimizer,
                scheduler=self.scheduler,
                sampler_state=self.sampler.state_dict(),
                settings=to_json(self.settings),
                history=history,
                rng=rng,
            )
        self.acc.wait_for_everyone()
        return path
