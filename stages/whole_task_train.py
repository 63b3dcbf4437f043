"""DVC stage ``whole_task_train``: the monolithic whole-task VLA, with the same recipe.

Trains ``cfg.policy`` with the ``train`` group (initialisation, LoRA, optimisation
budget, fixed final checkpoint; ``whole_task.train_steps`` updates where set) on the
complete-mission dataset ``<paths.whole_task>/dataset`` (normalisation from its own stats) into
``<paths.whole_task_policy>/`` (:func:`pipeline.train.stage.train_stage`, as the
train stage does for the local skills).  The evaluate stage runs it as Table I's
baseline.

    python -m stages.whole_task_train            # reads params.yaml (what dvc repro runs)
    python -m stages.whole_task_train preset=smoke
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

from pipeline.infra.workflow import gated, stage_main
from pipeline.train.stage import train_stage

STAGE = "whole_task_train"
PARAMS = (
    "policy",
    "train",
    "whole_task.repo_id",
    "whole_task.train_steps",
)  # config keys read (dvc.yaml: leaf keys)
HEADLINE = (
    "loss_end",
    "offline_pos_l2_m",
)  # metrics/headline/whole_task_train.json (dvc metrics show)
CODE = ("pipeline/constants.py", "pipeline/data", "pipeline/policy", "pipeline/train")


class Inputs(NamedTuple):  # the data this stage reads by name; in order, dvc.yaml's deps
    dataset: str  # the whole_task stage's complete-mission dataset

    @classmethod
    def of(cls, cfg) -> Inputs:
        return cls(f"{cfg.paths.whole_task}/dataset")


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code), the gate's file last."""
    return gated(cfg, Inputs.of(cfg))


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.whole_task_policy]


def run(cfg, tracker) -> dict:
    """Train on the whole-task dataset and keep the fixed final checkpoint."""
    steps = cfg.whole_task.train_steps
    return train_stage(
        Inputs.of(cfg).dataset,
        Path(cfg.paths.whole_task_policy),
        repo_id=cfg.whole_task.repo_id,
        train_cfg=cfg.train if steps is None else replace(cfg.train, steps=steps),
        policy_cfg=cfg.policy,
        tracker=tracker,
    )


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
