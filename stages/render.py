"""DVC stage ``render``: base and wrist images at every 0.25 s window of every kept rollout.

Reads ``<paths.rollouts>/index.json`` and the kept rollouts; writes
``<paths.frames>/<skill>/<seed>/`` (``windows.safetensors``: z_t, anchor,
per-frame targets, chunks, padding; ``base/*.png``, ``wrist/*.png``) and
``<paths.frames>/index.json`` and ``preview.png`` (a contact sheet).  One
shard per episode, cached by the hash of its rollout, the render settings and
the code (``persist: true`` in dvc.yaml).

    python -m stages.render                      # reads params.yaml (what dvc repro runs)
    python -m stages.render preset=smoke render.width=96 render.height=96
"""

from __future__ import annotations

from pathlib import Path

from pipeline.infra.executor import make_executor
from pipeline.infra.workflow import gated, stage_main
from pipeline.scene.batch import INDEX_FILE
from pipeline.sim.replay import FRAMES_CODE, PREVIEW_FILE, build_frame_set

STAGE = "render"
PARAMS = ("render",)  # config keys read (dvc.yaml params: their leaf keys)
HEADLINE = ("n_windows",)  # metrics/headline/render.json (dvc metrics show)
CODE = FRAMES_CODE  # library code this stage depends on (dvc.yaml: the same deps)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [cfg.paths.rollouts])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.frames]


def run(cfg, tracker) -> dict:
    """Render every kept rollout and return the stage's metrics."""
    root = Path(cfg.paths.frames)
    with make_executor(cfg.executor) as executor:
        report = build_frame_set(Path(cfg.paths.rollouts), root, cfg.render, executor)
    tracker.log_artifact(root / INDEX_FILE)
    tracker.log_artifact(root / PREVIEW_FILE)  # first, middle, last windows: base | wrist
    n = report.n_windows
    windows = {e["key"]: e["n_windows"] for e in report.index}
    timed = sum(windows[k] for k in report.timings)  # the episodes rendered in this run
    render_s = sum(t["render_s"] for t in report.timings.values())
    return {
        "n_episodes": len(report.index),
        "n_windows": n,
        "n_built": report.built,
        "n_cached": report.cached,
        "n_repaired": report.repaired,
        "render_ms_per_window": round(1000 * render_s / timed, 3) if timed else None,
        "bytes_per_window": round(sum(e["bytes"] for e in report.index) / max(n, 1), 1),
        "build_seconds": round(report.seconds, 3),
    }


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
