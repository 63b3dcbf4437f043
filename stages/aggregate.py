"""DVC stage ``aggregate``: closed-loop data aggregation rounds (DAgger-style), then deploy.

Reads the train stage's policy ``<paths.policy>/final/``, the expert dataset
``<paths.dataset>`` and its feature store ``<paths.features>``; for each of
``aggregate.rounds`` rounds rolls the last policy out on fresh training scenes through
the runtime as evaluated, relabels every 0.25 s window with the expert, appends the
windows to the dataset (LeRobot's API, a per-frame ``source``) and retrains the policy
from scratch on the union (:mod:`pipeline.aggregate.stage`).  Writes
``<paths.aggregate>/round<r>/`` (rollouts, dataset, features, policy), ``rounds.json``
and ``rounds.png``, and ``<paths.deployed_policy>/`` (the last round's final checkpoint
and dataset stats: what the bundle ships).  Metrics: per round, the rollouts' success
(the previous policy on fresh scenes), windows kept and dropped, the relabel's error
against a full replan, the retrained policy's offline error.

    python -m stages.aggregate                   # reads params.yaml (what dvc repro runs)
    python -m stages.aggregate preset=smoke aggregate.rounds=2
"""

from __future__ import annotations

from pathlib import Path

from pipeline.aggregate.stage import aggregate_stage
from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.runtime import RUNTIME_CODE
from pipeline.train.stage import FINAL_DIR

STAGE = "aggregate"
# config keys read (dvc.yaml params: their leaf keys); the rollouts use the runtime group
PARAMS = (
    "aggregate",
    "task.skills",
    "render",
    "runtime",
    "policy",
    "train",
    "dataset.repo_id",
    "dataset.vcodec",
)
HEADLINE = ("round*_success_rate",)  # metrics/headline/aggregate.json (dvc metrics show)
CODE = (
    "pipeline/constants.py",
    "pipeline/mj.py",
    "pipeline/aggregate",
    *RUNTIME_CODE,
    "pipeline/train",
)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [f"{cfg.paths.policy}/{FINAL_DIR}", cfg.paths.dataset, cfg.paths.features])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.aggregate, cfg.paths.deployed_policy]


def run(cfg, tracker) -> dict:
    """Run the rounds and deploy the last policy; return the rounds' figures."""
    with make_executor(cfg.executor) as executor:
        metrics = aggregate_stage(cfg, executor)
    for name in ("rounds.json", "rounds.png"):
        path = f"{cfg.paths.aggregate}/{name}"
        if Path(path).is_file():
            tracker.log_artifact(path, "aggregate")
    return metrics


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
