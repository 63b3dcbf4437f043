"""Shared builders of the train tests: a recipe with the test's few numbers, the rest fixed."""

from __future__ import annotations

from pipeline.config.schema import TrainConfig

# What the tests leave unsaid (the YAML states these for a real run)
_REST = dict(
    seed=0,
    device="cpu",
    weight_decay=0.01,
    grad_clip_norm=1.0,
    final_step=None,
    holdout_every=7,
    mixed_precision="auto",
    log_every=10,
    ckpt_every=None,
    event_repeat=1,
)


def recipe(**values) -> TrainConfig:
    """A :class:`TrainConfig` of ``values`` (steps, batch_size, rates, ...) over :data:`_REST`."""
    return TrainConfig(**{**_REST, **values})
