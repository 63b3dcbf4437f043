"""DVC stage ``train``: the whole-body VLA fine-tuned on the exported dataset.

Reads ``<paths.dataset>`` (LeRobot v3.0, through LeRobot's loader) and the
frozen vision features of ``<paths.features>`` (the ``features`` stage); writes
``<paths.policy>/`` (``checkpoints/<step>/``: weights as safetensors, config,
processor with the quantile stats, optimizer and trainer state; ``final/``: the
checkpoint of the fixed ``train.final_step``; ``history.json``,
``loss_curve.png``).  Metrics: loss at start and end, samples/s, and the offline
action-prediction error of the final checkpoint on held-out episodes.

    python -m stages.train                       # reads params.yaml (what dvc repro runs)
    python -m stages.train preset=smoke train.steps=8
    accelerate launch --multi_gpu --num_processes 4 -m stages.train preset=paper
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from pipeline.infra.workflow import gated, stage_main
from pipeline.train.stage import train_stage

STAGE = "train"
PARAMS = ("policy", "train", "dataset.repo_id")  # config keys read (dvc.yaml: leaf keys)
HEADLINE = (
    "loss_end",
    "offline_pos_l2_m",
    "offline_near_grip_event_recall",
)  # metrics/headline/train.json (dvc metrics show)
CODE = ("pipeline/constants.py", "pipeline/data", "pipeline/policy", "pipeline/train")


class Inputs(NamedTuple):  # the data this stage reads by name; in order, dvc.yaml's deps
    dataset: str
    features: str

    @classmethod
    def of(cls, cfg) -> Inputs:
        return cls(cfg.paths.dataset, cfg.paths.features)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code), the gate's file last."""
    return gated(cfg, Inputs.of(cfg))


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.policy]


def run(cfg, tracker) -> dict:
    """Train, keep the fixed final checkpoint, and return the training metrics."""
    data = Inputs.of(cfg)
    return train_stage(
        data.dataset,
        Path(cfg.paths.policy),
        repo_id=cfg.dataset.repo_id,
        train_cfg=cfg.train,
        policy_cfg=cfg.policy,
        tracker=tracker,
        features=Path(data.features),
    )


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
