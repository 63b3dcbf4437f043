"""Synthesize expert demonstrations: sample, plan, execute, keep or reject (paper, Sec. IV).

:func:`synthesize` runs, for every seed, the whole chain of the supervision
pipeline on one local skill: the seeded layout, its interaction goal, the
whole-body plan (:func:`~pipeline.expert.wholebody.plan_skill`), the USD
stage compiled to MuJoCo, and the rollout of :func:`~.expert.execute_plan`.
Each seed gives an :class:`EpisodeRecord`: kept or rejected with a reason
(collision with a named pair, predicate not met, planning failed, MuJoCo
warning), wall-clock planning and execution times and, for kept rollouts,
the recorded physical states (qpos/qvel and the robot's own columns every
``record_every`` steps from t = 0), the
plan's references at those times, the plan's coefficients and its gripper
events as plain numpy arrays, which :func:`save_record` writes as safetensors
(arrays plus JSON metadata) for the dataset stage to replay.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.numpy import save_file

from pipeline.expert.wholebody import PlanOptions, plan_skill
from pipeline.infra.tensorfile import write_safetensors
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scene.compiler import CompiledScene, compile_stage
from pipeline.scene.layout import SceneLayout
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.stage import write_stage
from pipeline.sim.expert import ExecutionOptions, Outcome, Rollout, classify, execute_plan
from pipeline.tasks.goals import interaction_goal

META_KEY = "meta_json"
STRINGS_KEY = "strings_json"


@dataclass(eq=False)
class EpisodeRecord:
    """One synthesized episode (see the module doc); ``arrays`` is empty when not kept."""

    task: str
    seed: int
    outcome: Outcome
    planning_s: float
    execution_s: float
    sim_duration: float
    success_time: float | None = None
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    instruction: str | None = None  # the language instruction, where one was drawn

    @property
    def kept(self) -> bool:
        return self.outcome.kept

    def meta(self) -> dict:
        """JSON-friendly summary (no arrays, no wall-clock times: :meth:`timing` has them)."""
        return {
            "task": self.task,
            "seed": self.seed,
            "kept": self.kept,
            "kind": self.outcome.kind,
            "reason": self.outcome.reason,
            "key": self.outcome.key,
            "sim_duration": round(self.sim_duration, 4),
            "success_time": self.success_time,
            "instruction": self.instruction,
        }

    def timing(self) -> dict[str, float]:
        """The wall-clock seconds of planning and execution (metrics only, never saved)."""
        return {"planning_s": round(self.planning_s, 4), "execution_s": round(self.execution_s, 4)}


def save_record(record: EpisodeRecord, path: Path) -> Path:
    """Write the record atomically as ``<path>.safetensors``: arrays + JSON metadata."""
    path = Path(path).with_suffix(".safetensors")
    arrays, strings = {}, {}
    for k, v in record.arrays.items():
        v = np.asarray(v)
        if v.dtype.kind in "US":  # text (phase names) goes into the JSON metadata
            strings[k] = v.tolist()
        else:
            arrays[k] = np.ascontiguousarray(v)
    meta = {META_KEY: json.dumps(record.meta()), STRINGS_KEY: json.dumps(strings)}
    return write_safetensors(path, save_file, arrays, meta)


def load_record(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(metadata, arrays) of a file written by :func:`save_record`."""
    with safe_open(str(path), framework="numpy") as f:
        meta = f.metadata() or {}
        if META_KEY not in meta:
            raise ValueError(f"{path}: not an episode record (no {META_KEY!r} metadata)")
        arrays = {k: f.get_tensor(k) for k in f.keys()}
    strings = json.loads(meta.get(STRINGS_KEY, "{}"))
    arrays.update({k: np.array(v) for k, v in strings.items()})
    return json.loads(meta[META_KEY]), arrays


def build_scene(layout: SceneLayout, directory: Path, offscreen=(64, 64)) -> CompiledScene:
    """Write ``layout`` as a USD stage under ``directory`` and compile it to MuJoCo."""
    return compile_stage(write_stage(layout, Path(directory) / "scene"), offscreen=offscreen)


def plan_for(layout: SceneLayout, params: UAMParams, options: PlanOptions | None):
    """(plan or None, planning error or None, wall seconds) for a layout's own task."""
    t0 = time.perf_counter()
    try:
        plan = plan_skill(layout, interaction_goal(layout), params, options)
    except ValueError as exc:
        return None, str(exc), time.perf_counter() - t0
    elapsed = time.perf_counter() - t0
    if not plan.feasible:
        return plan, "infeasible: " + "; ".join(plan.problems()), elapsed
    return plan, None, elapsed


def _record(task, seed, rollout: Rollout, t_plan, t_exec, keep_all) -> EpisodeRecord:
    res = rollout.result
    keep = rollout.kept or keep_all
    return EpisodeRecord(
        task,
        seed,
        rollout.outcome,
        t_plan,
        t_exec,
        res.duration,
        res.success_time if res.success else None,
        rollout.arrays if keep else {},
    )


def run_seed(
    task: str,
    seed: int,
    workdir: Path,
    params: UAMParams = DEFAULT_PARAMS,
    plan_options: PlanOptions | None = None,
    exec_options: ExecutionOptions | None = None,
    keep_rejected_arrays: bool = False,
    offscreen: tuple[int, int] = (64, 64),
) -> tuple[EpisodeRecord, Rollout | None]:
    """Sample, plan and execute one seed; (record, rollout or None if planning failed)."""
    layout = layout_for_seed(task, seed)
    plan, error, t_plan = plan_for(layout, params, plan_options)
    if error is not None:
        return EpisodeRecord(task, seed, classify(planning_error=error), t_plan, 0.0, 0.0), None
    scene = build_scene(layout, Path(workdir) / f"{task}_{seed}", offscreen)
    t0 = time.perf_counter()
    rollout = execute_plan(scene, plan, exec_options, params)
    t_exec = time.perf_counter() - t0
    return _record(task, seed, rollout, t_plan, t_exec, keep_rejected_arrays), rollout


def synthesize(
    task: str,
    seeds: Iterable[int],
    *,
    params: UAMParams = DEFAULT_PARAMS,
    plan_options: PlanOptions | None = None,
    exec_options: ExecutionOptions | None = None,
    workdir: Path | None = None,
    keep_rejected_arrays: bool = False,
) -> list[EpisodeRecord]:
    """One :class:`EpisodeRecord` per seed of ``task`` (see the module doc).

    Scenes are written under ``workdir`` (default: a temporary folder that
    is removed afterwards).  Use :func:`failure_counts` for the rejections.
    """
    with tempfile.TemporaryDirectory(prefix="expert_") as tmp:
        root = Path(workdir) if workdir is not None else Path(tmp)
        return [
            run_seed(task, int(s), root, params, plan_options, exec_options, keep_rejected_arrays)[
                0
            ]
            for s in seeds
        ]


def failure_counts(records: Iterable[EpisodeRecord]) -> dict[str, int]:
    """Rejected episodes counted by coarse reason (``Outcome.key``), most frequent first."""
    counts = Counter(r.outcome.key for r in records if not r.kept)
    return dict(counts.most_common())


def yield_summary(records: Iterable[EpisodeRecord]) -> dict[str, float]:
    """Kept, attempted, yield and mean planning / execution seconds."""
    recs = list(records)
    kept = sum(r.kept for r in recs)
    n = max(len(recs), 1)
    return {
        "kept": kept,
        "attempted": len(recs),
        "yield": kept / n,
        "planning_s": sum(r.planning_s for r in recs) / n,
        "execution_s": sum(r.execution_s for r in recs) / n,
    }
