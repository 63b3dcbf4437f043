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


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [f"{cfg.paths.whole_task}/dataset"])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.whole_task_policy]


def run(cfg, tracker) -> dict:
    """Train on the whole-task dataset and keep the fixed final checkpoint."""
    paths = replace(cfg.paths, dataset=inputs(cfg)[0])
    steps = cfg.whole_task.train_steps
    train = cfg.train if steps is None else replace(cfg.train, steps=steps)
    dataset = replace(cfg.dataset, repo_id=cfg.whole_task.repo_id)
    whole = replace(cfg, paths=paths, dataset=dataset, train=train)
    return train_stage(whole, Path(cfg.paths.whole_task_policy), tracker)


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
