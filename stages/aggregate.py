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
from typing import NamedTuple

from pipeline.aggregate.stage import RoundRecipe, aggregate_stage
from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.runtime import RUNTIME_CODE
from pipeline.train.layout import FINAL_DIR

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


class Inputs(NamedTuple):  # the data this stage reads by name; in order, dvc.yaml's deps
    policy: str  # the train stage's final checkpoint
    dataset: str
    features: str

    @classmethod
    def of(cls, cfg) -> Inputs:
        return cls(f"{cfg.paths.policy}/{FINAL_DIR}", cfg.paths.dataset, cfg.paths.features)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code), the gate's file last."""
    return gated(cfg, Inputs.of(cfg))


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.aggregate, cfg.paths.deployed_policy]


def run(cfg, tracker) -> dict:
    """Run the rounds and deploy the last policy; return the rounds' figures."""
    with make_executor(cfg.executor) as executor:
        metrics = aggregate(cfg, executor)
    for name in ("rounds.json", "rounds.png"):
        path = f"{cfg.paths.aggregate}/{name}"
        if Path(path).is_file():
            tracker.log_artifact(path, "aggregate")
    return metrics


def aggregate(cfg, executor) -> dict:
    """The rounds on this stage's inputs (by name), with the recipe of its ``PARAMS``."""
    ds, paths = cfg.dataset, cfg.paths
    groups = (cfg.aggregate, cfg.task.skills, cfg.runtime, cfg.render, cfg.train, cfg.policy)
    recipe = RoundRecipe(*groups, ds.repo_id, ds.vcodec)
    out = {"out": paths.aggregate, "deployed": paths.deployed_policy}
    return aggregate_stage(recipe, **Inputs.of(cfg)._asdict(), **out, executor=executor)


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
