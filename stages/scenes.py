"""DVC stage ``scenes``: randomised task scenes, ``n_per_skill`` seeds per skill, as USD.

Writes ``<paths.scenes>/<skill>/<seed>/scene.usda`` (+ asset layers) and
``<paths.scenes>/index.json``; each scene is a shard cached by the hash of its
inputs and of the scene code, so an interrupted run resumes and finished
scenes are never recomputed (the output is ``persist: true`` in dvc.yaml).

    python -m stages.scenes                      # reads params.yaml (what dvc repro runs)
    python -m stages.scenes preset=smoke         # composes configs/ instead
"""

from __future__ import annotations

from pathlib import Path

from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.scene.batch import INDEX_FILE, SCENE_CODE, build_scene_set

STAGE = "scenes"
PARAMS = ("scene", "task.skills")  # config keys read (dvc.yaml params: their leaf keys)
HEADLINE = ("n_scenes",)  # metrics/headline/scenes.json (dvc metrics show)
CODE = SCENE_CODE  # library folders this stage depends on (dvc.yaml: the same deps)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.scenes]


def run(cfg, tracker) -> dict:
    """Build the scene set and return the stage's metrics."""
    root = Path(cfg.paths.scenes)
    with make_executor(cfg.executor) as executor:
        report = build_scene_set(cfg.scene, cfg.task.skills, root, executor)
    tracker.log_artifact(root / INDEX_FILE)
    n = len(report.index)
    return {
        "n_scenes": n,
        "n_built": report.built,
        "n_cached": report.cached,
        "n_repaired": report.repaired,
        "n_pruned": report.pruned,
        "n_skills": len(cfg.task.skills),
        "mean_assets": round(sum(e["n_assets"] for e in report.index) / max(n, 1), 3),
        "build_seconds": round(report.seconds, 3),
    }


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
