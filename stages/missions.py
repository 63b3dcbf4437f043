"""DVC stage ``missions``: cross-site mission scenes (USD) and their preconstructed Scene Graphs.

Writes ``<paths.missions>/`` (:mod:`pipeline.scenegraph.mission.mission_set`): per family of
the ``mission`` group, ``seeds_per_family`` scenes with the object at site A and its
receptacles at site B, each with its Scene Graph as JSON, and ``index.json``.  The
bundle stage carries the graphs; the evaluate stage runs the missions on them.

    python -m stages.missions                    # reads params.yaml (what dvc repro runs)
    python -m stages.missions preset=smoke
"""

from __future__ import annotations

from pathlib import Path

from pipeline.infra.workflow import gated, stage_main
from pipeline.scenegraph.mission.mission_set import INDEX_FILE, MISSION_CODE, build_mission_set

STAGE = "missions"
PARAMS = ("mission",)  # config keys read (dvc.yaml params: their leaf keys)
HEADLINE = ("n_missions",)  # metrics/headline/missions.json (dvc metrics show)
CODE = MISSION_CODE  # library code (dvc.yaml: the same deps)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.missions]


def run(cfg, tracker) -> dict:
    """Build the mission set and return its figures."""
    root = Path(cfg.paths.missions)
    index = build_mission_set(cfg.mission, root)
    tracker.log_artifact(root / INDEX_FILE)
    n = len(index)
    return {
        "n_missions": n,
        "n_families": len(cfg.mission.families),
        "mean_cells": round(sum(e["n_cells"] for e in index) / max(n, 1), 2),
        "mean_portals": round(sum(e["n_portals"] for e in index) / max(n, 1), 2),
        "graph_seconds_max": max((e["graph_seconds"] for e in index), default=0.0),
        "seconds": round(sum(e["graph_seconds"] + e["stage_seconds"] for e in index), 3),
    }


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
