"""DVC stage ``plan``: the whole-body expert planned and verified in MuJoCo for every scene.

Reads ``<paths.scenes>/index.json``; writes ``<paths.rollouts>/<skill>/<seed>/``
(``rollout.safetensors`` for a kept rollout, the shard marker with the
rejection reason otherwise) and ``<paths.rollouts>/index.json``.  Each episode
is a shard cached by the hash of its scene, the planner settings and the code,
so an interrupted run resumes (the output is ``persist: true`` in dvc.yaml).

    python -m stages.plan                        # reads params.yaml (what dvc repro runs)
    python -m stages.plan preset=smoke           # composes configs/ instead
"""

from __future__ import annotations

from pathlib import Path

from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.scene.batch import INDEX_FILE
from pipeline.sim.rollouts import ROLLOUT_CODE, build_rollout_set, rollout_metrics

STAGE = "plan"
PARAMS = ("planner", "task.skills")  # config keys read (dvc.yaml params: their leaf keys)
HEADLINE = ("yield", "n_kept")  # metrics/headline/plan.json (dvc metrics show)
CODE = ROLLOUT_CODE  # library code this stage depends on (dvc.yaml: the same deps)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [cfg.paths.scenes])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.rollouts]


def run(cfg, tracker) -> dict:
    """Plan every scene, keep or reject each rollout, and return the yield metrics."""
    root = Path(cfg.paths.rollouts)
    with make_executor(cfg.executor) as executor:
        report = build_rollout_set(Path(cfg.paths.scenes), root, cfg.planner, executor)
    tracker.log_artifact(root / INDEX_FILE)  # every episode's outcome and the failure counts
    return rollout_metrics(report, cfg.task.skills)


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
