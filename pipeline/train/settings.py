"""The training recipe as one frozen record, built from the ``train`` config group.

``configs/train/lora.yaml`` states the paper's numbers (AdamW, 30,000 updates, batch 32,
2.5e-5 -> 2.5e-6 cosine after 1,000 warm-up steps) and the presets scale steps and batch
down.  The optimiser details the paper leaves open take OpenPI's pi0.5 values (the ones
LeRobot's ``PI05Config`` copies): betas (0.9, 0.95), eps 1e-8, weight decay 0.01, gradient
clipping at norm 1.0.  Keys the config schema does not have yet fall back to the
defaults here (:meth:`TrainSettings.from_config`), so the config can grow them later.

The final checkpoint is the one of a step fixed before training (``final_step``, the
paper's "final step-29999 checkpoint, fixed a priori"), never one picked by evaluation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from pipeline.train.schedule import WarmupCosine

# Keys that must agree between a checkpoint and the run resuming it: they change the
# schedule, the batches or the updates, so a resumed run would no longer be the same run.
RESUME_KEYS = (
    "steps",
    "batch_size",
    "lr_peak",
    "lr_final",
    "warmup_steps",
    "seed",
    "weight_decay",
    "betas",
    "eps",
    "grad_clip_norm",
    "holdout_every",
    "mixed_precision",
    "event_repeat",
)
_ADDED_LATER = ("event_repeat",)  # resume keys older checkpoints lack: they had the default


@dataclass(frozen=True)
class TrainSettings:
    """Everything :func:`pipeline.train.loop.train` needs besides the policy and data."""

    steps: int
    batch_size: int  # global: split over the processes of a multi-GPU run
    lr_peak: float
    lr_final: float
    warmup_steps: int
    seed: int = 0
    device: str = "cpu"  # "cpu" or "cuda" (accelerate places the model)
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.95)
    eps: float = 1e-8
    grad_clip_norm: float | None = 1.0  # None: no clipping
    final_step: int | None = None  # None: steps - 1 (the paper's step 29,999 of 30,000)
    holdout_every: int = 7  # every k-th episode held out (0: none); see data.split_episodes
    mixed_precision: str = "auto"  # "auto": bf16 on a CUDA device that has it, else fp32
    log_every: int = 10
    ckpt_every: int | None = None  # None: only the final step and the run's last step
    event_repeat: int = 1  # windows before a grip event per epoch (data.TrainData.sampler)

    def __post_init__(self) -> None:
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError(
                f"steps and batch_size must be >= 1, got {self.steps}, {self.batch_size}"
            )
        self.schedule()  # checks the rates and the warm-up
        if not 0 <= self.final_step_index < self.steps:
            raise ValueError(f"final_step must be in [0, {self.steps}), got {self.final_step}")
        if self.holdout_every < 0 or self.holdout_every == 1:
            raise ValueError(f"holdout_every must be 0 (none) or >= 2, got {self.holdout_every}")
        if self.device not in ("cpu", "cuda"):
            raise ValueError(f"device must be 'cpu' or 'cuda', got {self.device!r}")
        if self.mixed_precision not in ("auto", "no", "bf16"):
            raise ValueError(
                f"mixed_precision must be auto, no or bf16, not {self.mixed_precision!r}"
            )
        if self.grad_clip_norm is not None and not self.grad_clip_norm > 0:
            raise ValueError(f"grad_clip_norm must be > 0 or None, got {self.grad_clip_norm}")
        if self.log_every < 1 or (self.ckpt_every is not None and self.ckpt_every < 1):
            raise ValueError("log_every and ckpt_every must be >= 1")
        if not isinstance(self.event_repeat, int) or self.event_repeat < 1:
            raise ValueError(f"event_repeat must be an int >= 1, got {self.event_repeat!r}")

    @property
    def final_step_index(self) -> int:
        """The 0-based update whose checkpoint is the final one."""
        return self.steps - 1 if self.final_step is None else int(self.final_step)

    def schedule(self) -> WarmupCosine:
        return WarmupCosine(self.lr_peak, self.lr_final, self.warmup_steps, self.steps)

    def to_json(self) -> dict:
        d = asdict(self)
        d["betas"] = list(self.betas)
        return d

    @classmethod
    def from_json(cls, data: dict) -> TrainSettings:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown train settings {unknown}")
        return cls(**data)

    @classmethod
    def from_config(cls, train_cfg, **overrides) -> TrainSettings:
        """From the ``train`` config group (a dataclass or mapping); missing keys: defaults."""
        get = train_cfg.get if isinstance(train_cfg, dict) else None
        values = {}
        for f in fields(cls):
            v = get(f.name, None) if get else getattr(train_cfg, f.name, None)
            if v is not None:
                values[f.name] = v
        values.update(overrides)
        return cls(**values)

    def resume_mismatch(self, other: dict) -> dict[str, tuple]:
        """{key: (checkpoint's, this run's)} for the :data:`RESUME_KEYS` that differ; a key the
        checkpoint predates (``event_repeat``) counts as its default."""
        mine = self.to_json()
        old = {f.name: f.default for f in fields(self) if f.name in _ADDED_LATER}
        theirs = {k: other.get(k, old.get(k)) for k in RESUME_KEYS}
        return {k: (theirs[k], mine[k]) for k in RESUME_KEYS if theirs[k] != mine[k]}
