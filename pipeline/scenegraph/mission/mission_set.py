"""The missions stage's output: cross-site mission scenes as USD and their Scene Graphs.

For every family of the ``mission`` config group, the first
``seeds_per_family`` seeds from ``seed_base`` whose layout joins
(:func:`~.mission_scene.mission_seeds`) are written as

    <root>/<family>/<seed>/scene.usda     the mission scene (USD, with asset layers)
    <root>/graphs/<family>_<seed>.json    its preconstructed Scene Graph (codec v1)
    <root>/index.json                     one entry per scene (paths relative to root)

The whole folder is built beside ``root`` and moved into place at the end, so
an interrupted run leaves the previous set as it was.  Each entry records the
mission's truth (category -> the instance it means), the graph's size and the
build times.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from pipeline.infra.atomic import replace_dir, write_json
from pipeline.infra.progress import progress_bar
from pipeline.scene.stage import write_stage
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.graph.codec import load, save
from pipeline.scenegraph.mission.mission_scene import mission_layout, mission_seeds, receptacle_ids

INDEX_FILE = "index.json"
GRAPH_DIR = "graphs"
MISSION_CODE = (  # library code the stage depends on (dvc.yaml: the same deps)
    "pipeline/constants.py",
    "pipeline/mj.py",
    "pipeline/scene",
    "pipeline/tasks",
    "pipeline/planning",
    "pipeline/expert",
    "pipeline/robot",
    "pipeline/scenegraph",
)


_TIMING_KEYS = ("stage_seconds", "graph_seconds")  # in the returned entries only, not on disk


def build_mission_set(cfg, root: str | Path) -> list[dict]:
    """Write the mission scenes and graphs of ``cfg`` (a MissionConfig) to ``root``; the
    index entries, with each scene's ``stage_seconds`` and ``graph_seconds`` (not written)."""
    root = Path(root)
    tmp = root.with_name(f".{root.name}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / GRAPH_DIR).mkdir(parents=True)
    jobs = [
        (f, s) for f in cfg.families for s in mission_seeds(f, cfg.seeds_per_family, cfg.seed_base)
    ]
    index = []
    bar = progress_bar(len(jobs), "missions", unit="scene")
    for family, seed in jobs:
        t0 = time.perf_counter()
        layout = mission_layout(family, seed)
        stage = write_stage(layout, tmp / family / str(seed))
        t1 = time.perf_counter()
        graph = build_scene_graph(layout)
        t2 = time.perf_counter()
        gpath = save(graph, tmp / GRAPH_DIR / f"{family}_{seed}.json")
        target = layout.asset(layout.target_id)
        index.append(
            {
                "mission": family,
                "seed": seed,
                "stage": stage.relative_to(tmp).as_posix(),
                "graph": gpath.relative_to(tmp).as_posix(),
                "expected": {target.category: target.instance_id, **receptacle_ids(layout)},
                "n_assets": len(layout.assets),
                "n_cells": len(graph.cells),
                "n_portals": len(graph.portals),
                "n_relations": len(graph.relations),
                "stage_seconds": round(t1 - t0, 3),
                "graph_seconds": round(t2 - t1, 3),
            }
        )
        bar.update(1)
    bar.close()
    saved = [{k: v for k, v in e.items() if k not in _TIMING_KEYS} for e in index]
    write_json(tmp / INDEX_FILE, {"version": 1, "missions": saved})  # no wall clock on disk
    replace_dir(tmp, root)
    return index


def read_mission_set(root: str | Path) -> list[dict]:
    """The index of a mission set; ValueError naming the file when it is missing or bad."""
    path = Path(root) / INDEX_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        entries = data["missions"]
    except FileNotFoundError:
        raise ValueError(f"{path}: no mission index (run the missions stage)") from None
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a mission index ({exc})") from exc
    for i, e in enumerate(entries):
        missing = {"mission", "seed", "stage", "graph", "expected"} - set(e)
        if missing:
            raise ValueError(f"{path}: missions[{i}] lacks {sorted(missing)}")
    return entries


def graph_paths(root: str | Path) -> list[Path]:
    """The Scene Graph files of a mission set (what the bundle carries), each checked."""
    root = Path(root)
    paths = [root / e["graph"] for e in read_mission_set(root)]
    for p in paths:
        load(p)
    return paths
