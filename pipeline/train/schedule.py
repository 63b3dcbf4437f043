"""Learning-rate schedule: linear warm-up, then cosine decay (paper, Sec. IV).

The paper fine-tunes with AdamW for 30,000 updates, warming up for 1,000 steps and
decaying from 2.5e-5 to 2.5e-6 with a cosine.  Here step ``s`` is the 0-based index of
an optimiser update, and the rate of update ``s`` is

* ``s < warmup``:          ``lr_peak * (s + 1) / (warmup + 1)`` (never 0, so update 0 moves),
* ``warmup <= s <= steps``: ``lr_final + (lr_peak - lr_final) * (1 + cos(pi * u)) / 2``
  with ``u = (s - warmup) / (steps - warmup)``,
* ``s > steps``:            ``lr_final``.

So the rate is ``lr_peak`` exactly at ``s = warmup`` and ``lr_final`` exactly at
``s = steps``; the last update (``steps - 1``) runs just above ``lr_final``.  OpenPI's
``CosineDecaySchedule`` (and LeRobot's copy) instead counts the cosine from step 0, so
its peak is slightly below ``lr_peak``; the difference is below 0.3 % at the paper's
numbers and this form is the one the endpoints pin down.

:func:`lr_factor` is the multiplicative form ``torch.optim.lr_scheduler.LambdaLR``
expects (relative to ``lr_peak``, the optimiser's base rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class WarmupCosine:
    """The schedule of the module doc; ``WarmupCosine(...)(s)`` is the rate of update ``s``."""

    lr_peak: float
    lr_final: float
    warmup_steps: int
    steps: int

    def __post_init__(self) -> None:
        if not self.lr_peak > 0:
            raise ValueError(f"lr_peak must be > 0, got {self.lr_peak!r}")
        if not 0 <= self.lr_final <= self.lr_peak:
            raise ValueError(f"lr_final must be in [0, lr_peak], got {self.lr_final!r}")
        if not 0 <= self.warmup_steps < self.steps:
            raise ValueError(
                f"warmup_steps must be in [0, steps), got {self.warmup_steps} (steps={self.steps})"
            )

    def __call__(self, step: int) -> float:
        s = int(step)
        if s < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        if s < self.warmup_steps:
            return self.lr_peak * (s + 1) / (self.warmup_steps + 1)
        u = min(1.0, (s - self.warmup_steps) / (self.steps - self.warmup_steps))
        return self.lr_final + (self.lr_peak - self.lr_final) * 0.5 * (1.0 + math.cos(math.pi * u))

    def lr_factor(self, step: int) -> float:
        """The rate of update ``step`` relative to ``lr_peak`` (a ``LambdaLR`` lambda)."""
        return self(step) / self.lr_peak


def make_scheduler(optimizer, schedule: WarmupCosine):
    """A ``LambdaLR`` over ``optimizer`` (whose base lr must be ``schedule.lr_peak``).

    Call ``scheduler.step()`` once after every optimiser update: update ``s`` then runs at
    ``schedule(s)``.  Its ``state_dict`` is plain JSON (the lambda is a bound method and
    is not stored), which :mod:`pipeline.train.checkpoint` relies on.
    """
    from torch.optim.lr_scheduler import LambdaLR  # lazy: torch, only on this path

    for group in optimizer.param_groups:
        base = group.get("initial_lr", group["lr"])
        if not math.isclose(base, schedule.lr_peak, rel_tol=1e-12):
            raise ValueError(f"optimizer lr {base} != schedule lr_peak {schedule.lr_peak}")
    return LambdaLR(optimizer, schedule.lr_factor)
