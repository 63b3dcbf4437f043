"""A set of randomised task scenes on disk: ``<root>/<skill>/<seed>/scene.usda`` + ``index.json``.

The scenes stage's library call.  Every (skill, seed) is one shard of
:mod:`pipeline.infra.shards`, cached by the hash of its inputs and of the scene
code (:data:`SCENE_CODE`), so an interrupted run resumes and a finished scene
is never recomputed.  The index lists the scenes in a fixed order (skills as
configured, seeds ascending) with what later stages need to pick them.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from pipeline.infra.atomic import write_json
from pipeline.infra.executor import Executor
from pipeline.infra.shards import ShardJob, code_fingerprint, content_digest, run_shards, shard_hash
from pipeline.scene import schema as S
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.stage import write_stage

INDEX_FILE = "index.json"
# The code a scene depends on (dvc.yaml lists the same folders as the stage's deps).
SCENE_CODE = ("pipeline/constants.py", "pipeline/mj.py", "pipeline/robot", "pipeline/scene")


@dataclass(frozen=True)
class SceneSetReport:
    """What one build did: scene count, how many were built or reused, and the index."""

    index: list[dict]
    built: int
    cached: int
    pruned: int
    seconds: float
    repaired: int = 0  # reused scenes whose files no longer matched their marker: rebuilt


def build_scene(folder: Path, inputs: Mapping) -> dict:
    """Sample the layout of ``inputs`` (task, seed, max_retries); write its USD into ``folder``."""
    layout = layout_for_seed(inputs["task"], inputs["seed"], max_retries=inputs["max_retries"])
    write_stage(layout, folder)
    return {
        "target_id": layout.target_id,
        "receptacle_id": layout.receptacle_id,
        "held_id": layout.held_id,
        "n_assets": len(layout.assets),
    }


def scene_jobs(scene_cfg, skills: Sequence[str], root: Path) -> list[ShardJob]:
    """One shard job per (skill, seed) of the configuration, in index order."""
    fingerprint = code_fingerprint(SCENE_CODE)
    jobs = []
    for skill in skills:
        for seed in scene_cfg.seeds(skill):
            inputs = {"task": skill, "seed": seed, "max_retries": scene_cfg.max_retries}
            key = f"{skill}/{seed}"
            jobs.append(
                ShardJob(str(root), key, shard_hash(inputs, fingerprint), inputs, build_scene)
            )
    return jobs


def build_scene_set(
    scene_cfg, skills: Sequence[str], root: Path, executor: Executor
) -> SceneSetReport:
    """Build (or reuse) every scene of the configuration under ``root`` and write the index.

    Raises :class:`~pipeline.infra.executor.TaskFailures` naming the scenes that
    failed; the others are kept, so the next run rebuilds only those.
    """
    t0 = time.perf_counter()
    run = run_shards(scene_jobs(scene_cfg, skills, root), root, executor, "scenes", [INDEX_FILE])
    index = [_index_entry(m) for m in run.markers]
    write_json(root / INDEX_FILE, {"scenes": index})
    seconds = time.perf_counter() - t0
    return SceneSetReport(index, run.built, run.cached, run.pruned, seconds, run.repaired)


def _index_entry(marker: Mapping) -> dict:
    inputs = marker["inputs"]
    return {
        "skill": inputs["task"],
        "seed": inputs["seed"],
        "stage": f"{marker['key']}/{S.STAGE_FILE}",
        "hash": marker["hash"],
        "content": content_digest(marker),  # of the scene's files: what the plan stage keys on
        **marker["result"],
    }
