"""DVC stage ``whole_task``: complete-mission demonstrations for the monolithic baseline.

Per family of the ``whole_task`` group, ``seeds_per_family`` mission scenes (seeds
from ``seed_base``, training scenes) are executed end to end by the expert through the
Scene Graph executor and recorded like the plan stage's rollouts
(:mod:`pipeline.baseline.whole_task`); the kept ones are rendered by the render stage's
code and exported by the export stage's as a LeRobot dataset.  Writes
``<paths.whole_task>/rollouts/``, ``frames/`` and ``dataset/`` (``persist``: the
rollouts and frames are shards, resumed and reused).

    python -m stages.whole_task                  # reads params.yaml (what dvc repro runs)
    python -m stages.whole_task preset=smoke
"""

from __future__ import annotations

from pathlib import Path

from pipeline.baseline.whole_task import WHOLE_TASK_CODE, build_whole_task_rollouts
from pipeline.data.lerobot_export import export_frame_set
from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.sim.replay import FRAMES_CODE, build_frame_set

STAGE = "whole_task"
# config keys read (dvc.yaml: their leaves); not whole_task.train_steps (its training's)
PARAMS = (
    "whole_task.families",
    "whole_task.seeds_per_family",
    "whole_task.seed_base",
    "whole_task.repo_id",
    "runtime",
    "render",
    "dataset.fps",
    "dataset.vcodec",
)
HEADLINE = ("n_episodes", "yield")  # metrics/headline/whole_task.json (dvc metrics show)
_ALL = tuple(dict.fromkeys((*WHOLE_TASK_CODE, *FRAMES_CODE, "pipeline/data")))
CODE = tuple(c for c in _ALL if not any(c.startswith(f"{d}/") for d in _ALL))  # no overlaps


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.whole_task]


def run(cfg, tracker) -> dict:
    """Record, render and export the complete missions; return their figures."""
    wt, root = cfg.whole_task, Path(cfg.paths.whole_task)
    rollouts, frames, dataset = root / "rollouts", root / "frames", root / "dataset"
    with make_executor(cfg.executor) as executor:
        rep = build_whole_task_rollouts(
            wt.families, wt.seeds_per_family, wt.seed_base, rollouts, executor, runtime=cfg.runtime
        )
        frep = build_frame_set(rollouts, frames, cfg.render, executor)
    ds = cfg.dataset
    out = export_frame_set(frames, dataset, repo_id=wt.repo_id, fps=ds.fps, vcodec=ds.vcodec)
    tracker.log_artifact(dataset / "meta" / "stats.json")
    kept = sum(bool(e["kept"]) for e in rep.index)
    return {
        "n_missions": len(rep.index),
        "n_kept": kept,
        "yield": round(kept / max(len(rep.index), 1), 4),
        "n_episodes": out.n_episodes,
        "n_windows": out.n_windows,
        "windows_per_episode": round(out.n_windows / max(out.n_episodes, 1), 1),
        "n_built": rep.built + frep.built,
        "n_cached": rep.cached + frep.cached,
        "mb_on_disk": round(out.n_bytes / 1e6, 3),
    }


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
