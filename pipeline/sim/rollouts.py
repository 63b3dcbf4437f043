"""Expert rollouts of a scene set: the plan stage's library call (paper, Sec. IV).

For every scene of the scenes stage's index (``<scenes>/index.json``) one
shard ``<root>/<skill>/<seed>/`` is built by :func:`plan_episode`: the USD
stage is read back, the language instruction drawn (seeded by the scene),
the whole-body expert planned and executed in MuJoCo, and the rollout kept
or rejected (:mod:`.expert`).  A kept rollout's record is
``rollout.safetensors`` (:func:`~.synthesis.save_record`: states and plan
references every ``record_every`` physics steps from t = 0, the robot's own
columns, the plan's arrays); a rejected one leaves only its shard marker
with the reason.  Shards are cached by the hash of the scene, the planner
settings and the code (:mod:`pipeline.infra.shards`), so an interrupted stage
resumes and nothing finished is planned again.  ``<root>/index.json`` lists
every episode in the scenes' order with its outcome, and the rejections
counted by reason.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.infra.atomic import write_json
from pipeline.infra.executor import Executor
from pipeline.infra.shards import (
    TIMING,
    ShardJob,
    code_fingerprint,
    read_index,
    run_shards,
    shard_hash,
)
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.batch import INDEX_FILE, SCENE_CODE
from pipeline.scene.compiler import compile_stage
from pipeline.scene.stage import read_stage
from pipeline.sim.expert import ExecutionOptions, classify, execute_plan
from pipeline.sim.synthesis import EpisodeRecord, plan_for, save_record
from pipeline.tasks.skills import instruction

ROLLOUT_FILE = "rollout.safetensors"
# The code a rollout depends on (dvc.yaml lists the same paths as the plan stage's deps;
# tests/test_dvc.py checks that they cover every module the stage imports).  The sim
# files are named one by one so that a change to the rendering never re-plans.
ROLLOUT_CODE = (
    *SCENE_CODE,
    "pipeline/planning",
    "pipeline/expert",
    "pipeline/tasks",
    *(f"pipeline/sim/{m}.py" for m in ("clock", "runner", "episode", "expert", "synthesis")),
    "pipeline/sim/rollouts.py",
)
_INSTRUCTION_STREAM = 0x1A57  # seeds the instruction's rng apart from the scene's own draws
_PERTURB_STREAM = 0xDA27  # the execution's perturbation (planner.perturb)


@dataclass(frozen=True)
class ShardSetReport:
    """What one shard stage run did: the index and how many shards were built or reused."""

    index: list[dict]
    built: int
    cached: int
    pruned: int
    seconds: float
    timings: dict[str, dict] = field(default_factory=dict)  # key -> seconds of a built one
    repaired: int = 0


class RolloutSetReport(ShardSetReport):
    """What one plan stage run did (a :class:`ShardSetReport` of rollouts)."""

    @property
    def kept(self) -> list[dict]:
        return [e for e in self.index if e["kept"]]


def plan_episode(folder: Path, inputs: Mapping) -> dict:
    """Plan and execute one scene (``inputs``: task, seed, stage path, planner settings)."""
    layout = read_stage(inputs["stage"])
    rng = np.random.default_rng([int(inputs["seed"]), _INSTRUCTION_STREAM])
    text = instruction(layout, rng)
    plan, error, t_plan = plan_for(layout, DEFAULT_PARAMS, None)
    if error is not None:
        outcome = classify(planning_error=error)
        rec = EpisodeRecord(inputs["task"], inputs["seed"], outcome, t_plan, 0.0, 0.0)
        return _summary(rec, text)
    options = ExecutionOptions(
        settle=inputs["settle"], record_every=inputs["record_every"], perturb=inputs["perturb"]
    )
    scene = compile_stage(Path(inputs["stage"]), offscreen=(64, 64))
    t0 = time.perf_counter()
    perturb_rng = np.random.default_rng([int(inputs["seed"]), _PERTURB_STREAM])
    rollout = execute_plan(scene, plan, options, rng=perturb_rng)
    res = rollout.result
    rec = EpisodeRecord(
        inputs["task"],
        inputs["seed"],
        rollout.outcome,
        t_plan,
        time.perf_counter() - t0,
        res.duration,
        res.success_time if res.success else None,
        rollout.arrays if rollout.kept else {},
        instruction=text,
    )
    if rollout.kept:
        save_record(rec, folder / ROLLOUT_FILE)
    return _summary(rec, text)


def _summary(rec: EpisodeRecord, text: str) -> dict:
    meta = rec.meta()
    meta["reason_key"] = meta.pop("key")
    n = int(rec.arrays["t"].size) if rec.kept else 0
    file = ROLLOUT_FILE if rec.kept else None
    return {**meta, "instruction": text, "n_records": n, "file": file, TIMING: rec.timing()}


def rollout_jobs(scene_index: list[dict], scenes_root: Path, root: Path, planner) -> list[ShardJob]:
    """One shard job per scene of the index, in its order."""
    fingerprint = code_fingerprint(ROLLOUT_CODE)
    jobs = []
    for entry in scene_index:
        inputs = {
            "task": entry["skill"],
            "seed": int(entry["seed"]),
            "stage": str(Path(scenes_root) / entry["stage"]),
            "scene_hash": entry["content"],  # the scene files' digest, not their inputs'
            "record_every": planner.record_every,
            "settle": planner.settle,
            "perturb": planner.perturb,
        }
        key = f"{entry['skill']}/{entry['seed']}"
        digest = shard_hash(inputs, fingerprint, ignore=("stage",))  # content, not location
        jobs.append(ShardJob(str(root), key, digest, inputs, plan_episode))
    return jobs


def load_scene_index(scenes_root: Path) -> list[dict]:
    """The scenes stage's index, with a clear error when the stage has not run."""
    return read_index(scenes_root, "scenes", "scenes")


def build_rollout_set(
    scenes_root: Path, root: Path, planner, executor: Executor
) -> RolloutSetReport:
    """Plan (or reuse) the rollout of every scene under ``scenes_root`` into ``root``."""
    t0 = time.perf_counter()
    jobs = rollout_jobs(load_scene_index(scenes_root), scenes_root, root, planner)
    run = run_shards(jobs, root, executor, "plan", [INDEX_FILE])
    index = [
        {"key": j.key, **m["result"], "hash": j.hash}
        for j, m in zip(jobs, run.markers, strict=True)
    ]
    write_json(Path(root) / INDEX_FILE, {"episodes": index, "failures": failure_summary(index)})
    seconds = time.perf_counter() - t0
    return RolloutSetReport(
        index, run.built, run.cached, run.pruned, seconds, run.timings, run.repaired
    )


def rollout_metrics(report: RolloutSetReport, skills) -> dict:
    """The plan stage's metrics: yield overall and per skill, mean timings (of the episodes
    built in this run; None when every one was reused), shard counts."""
    index = report.index
    n = max(len(index), 1)
    timed = list(report.timings.values())

    def mean(name: str) -> float | None:
        return round(sum(t[name] for t in timed) / len(timed), 3) if timed else None

    metrics = {
        "n_attempted": len(index),
        "n_kept": len(report.kept),
        "yield": round(len(report.kept) / n, 4),
        "planning_s_mean": mean("planning_s"),
        "execution_s_mean": mean("execution_s"),
        "n_timed": len(timed),
        "sim_seconds_kept": round(sum(e["sim_duration"] for e in report.kept), 2),
        "n_built": report.built,
        "n_cached": report.cached,
        "n_repaired": report.repaired,
    }
    for skill in skills:
        entries = [e for e in index if e["task"] == skill]
        kept = sum(e["kept"] for e in entries)
        metrics[f"yield_{skill}"] = round(kept / max(len(entries), 1), 4)
    return metrics


def failure_summary(index: list[dict]) -> dict[str, int]:
    """Rejected episodes counted by coarse reason, most frequent first."""
    return dict(Counter(e["reason_key"] for e in index if not e["kept"]).most_common())
