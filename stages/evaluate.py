"""DVC stage ``evaluate``: the paper's closed-loop experiments in MuJoCo, with a report.

Reads the verified runtime bundle ``<paths.bundle>`` (policy, runtime parameters, the mission
scenes' Scene Graphs) and the mission scenes of ``<paths.missions>``; writes
``<paths.evaluation>/<task>/<seed>/<condition>/<method>/`` (one shard per paired local-skill trial:
``trial.json`` with outcome, metrics, every chunk and handoff, the base trajectory),
``<paths.evaluation>/missions/<family>/<seed>/<variant>/`` (one per mission trial: ``mission.json``
with the stage records, ``mission.png``) and ``index.json``, and ``<paths.report>/`` (``report.md``
with Tables I-IV laid out as in the paper beside the paper's figures, ``success.png``,
``phase_error.png``, ``mission_stages.png``, a mission plot per family).  Trials are shards
cached by their inputs, the bundle's manifest hash and the code, run on the executor with its
per-task timeout; a crashed trial is a failure with its reason.

    python -m stages.evaluate                      # reads params.yaml (what dvc repro runs)
    python -m stages.evaluate preset=smoke eval.source=oracle
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from pipeline.eval.evaluate import run_evaluation
from pipeline.eval.local_skills import EVAL_CODE
from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.runtime.bundle.core import load_bundle
from pipeline.train.layout import FINAL_DIR

STAGE = "evaluate"
PARAMS = ("eval",)  # config keys read (dvc.yaml params: their leaf keys); runtime: the bundle's
HEADLINE = (  # metrics/headline/evaluate.json (dvc metrics show)
    "n_trials",
    "success_mpar",
    "success_nominal_time",
    "success_rtc_direct",
    "rejection_pct_mpar",
    "collisions_mpar",
    "mission_success_full",
)
# the bundle loader reads pipeline/train's checkpoint layout: a dependency of the stage
CODE = (
    "pipeline/constants.py",
    "pipeline/mj.py",
    *EVAL_CODE,
    "pipeline/scenegraph",
    "pipeline/perception",
    "pipeline/train",
)


class Inputs(NamedTuple):  # the data this stage reads by name; in order, dvc.yaml's deps
    bundle: str
    missions: str
    baseline: str  # the monolithic whole-task policy's final checkpoint
    rounds: str  # the aggregate stage's rounds.json

    @classmethod
    def of(cls, cfg) -> Inputs:
        p = cfg.paths
        return cls(
            p.bundle, p.missions, f"{p.whole_task_policy}/{FINAL_DIR}", f"{p.aggregate}/rounds.json"
        )


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code), the gate's file last."""
    return gated(cfg, Inputs.of(cfg))


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.evaluation, cfg.paths.report]


def run(cfg, tracker) -> dict:
    """Run (or reuse) every paired trial, write the report, return the headline figures."""
    data = {name: Path(path) for name, path in Inputs.of(cfg)._asdict().items()}
    load_bundle(data["bundle"]).close()  # verified before any trial trusts it
    with make_executor(cfg.executor) as executor:
        metrics, report = run_evaluation(
            cfg.eval,
            executor,
            root=Path(cfg.paths.evaluation),
            report_dir=Path(cfg.paths.report),
            runtime=cfg.runtime,
            preset=cfg.preset,
            **data,  # bundle, missions, baseline, rounds
        )
    for path in sorted(report.parent.glob("*")):
        tracker.log_artifact(path, "report")
    return metrics


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
