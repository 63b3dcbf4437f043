"""The training recipe: the ``train`` config group's record, and what a checkpoint keeps of it.

The recipe is :class:`~pipeline.config.schema.TrainConfig` itself (the one class; the schema
composes it).  ``configs/train/lora.yaml`` states the paper's numbers (AdamW, 30,000 updates,
batch 32, 2.5e-5 -> 2.5e-6 cosine after 1,000 warm-up steps) and the presets scale steps and
batch down.  The optimiser details the paper leaves open take OpenPI's pi0.5 values (the ones
LeRobot's ``PI05Config`` copies): betas (0.9, 0.95) and eps 1e-8 (class defaults, not in the
YAML), weight decay 0.01, gradient clipping at norm 1.0.

A checkpoint stores the recipe as :func:`to_json`; :func:`from_json` reads it back through the
config's own validation, and :func:`resume_mismatch` names what a resumed run changed.

The final checkpoint is the one of a step fixed before training (``final_step``, the
paper's "final step-29999 checkpoint, fixed a priori"), never one picked by evaluation.
"""

from __future__ import annotations

from collections.abc import Mapping

from pipeline.config.schema import TrainConfig
from pipeline.config.validate import build, to_dict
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
# Resume keys older checkpoints lack, with the value those runs had (every window once)
_ADDED_LATER = {"event_repeat": 1}


def schedule(recipe: TrainConfig) -> WarmupCosine:
    """The learning-rate schedule of ``recipe``."""
    return WarmupCosine(recipe.lr_peak, recipe.lr_final, recipe.warmup_steps, recipe.steps)


def to_json(recipe: TrainConfig) -> dict:
    """The plain mapping a checkpoint stores (tuples as lists)."""
    return to_dict(recipe)


def from_json(data: Mapping) -> TrainConfig:
    """A stored recipe, validated as the ``train`` group is (ConfigError naming the key)."""
    return build(TrainConfig, data, "train")


def resume_mismatch(recipe: TrainConfig, other: Mapping) -> dict[str, tuple]:
    """{key: (checkpoint's, this run's)} for the :data:`RESUME_KEYS` that differ between a
    checkpoint's stored recipe ``other`` and ``recipe``; a key the checkpoint predates
    (``event_repeat``) counts as the value those runs had."""
    mine = to_json(recipe)
    theirs = {k: other.get(k, _ADDED_LATER.get(k)) for k in RESUME_KEYS}
    return {k: (theirs[k], mine[k]) for k in RESUME_KEYS if theirs[k] != mine[k]}
