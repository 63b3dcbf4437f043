"""Whole-task demonstrations: the dataset of the monolithic VLA baseline (paper, Sec. VII).

"The baseline receives the complete mission instruction and generates rolling
whole-body action chunks without relational grounding, topology-guided
transfer, or feasible handoff ... trained on complete-task trajectories":
its demonstrations are whole cross-site missions flown by the expert system (the full
:class:`~pipeline.scenegraph.mission.mission_executor.MissionExecutor` with
:class:`~pipeline.scenegraph.mission.oracle_skills.OracleSkills`, MPAR under C0), recorded as
*one* episode per mission, from the first physics step to the last, with the mission instruction
(:func:`~pipeline.scenegraph.mission.run.mission_instruction`) as its text.

The records are written in exactly the plan stage's format
(:mod:`pipeline.sim.rollouts`), so the render stage (:func:`pipeline.sim.replay.build_frame_set`)
and the export (:mod:`pipeline.data.lerobot_export`) read them unchanged from
other folders and the baseline gets the same windows, chunks and recipe, with
statistics computed from its own dataset:

    <root>/<mission>/<seed>/rollout.safetensors   a kept mission's record (``save_record``)
    <root>/<mission>/<seed>/scene/scene.usda      the mission scene (the shard's ``stage`` input)
    <root>/<mission>/<seed>/mission.json          the MissionResult (stages, milestones, routes)
    <root>/<mission>/<seed>/shard.json            the marker (:mod:`pipeline.infra.shards`)
    <root>/index.json                             {"episodes": [...], "failures": {...}}

A record holds, every ``record_every`` physics steps from t = 0 (:class:`RecordingRunner`),
``t``, ``qpos``/``qvel``/``act``/``ctrl`` of the whole scene, the robot's own
columns (``base_pos``, ``base_quat``, ``base_vel``, ``base_omega``, ``theta``,
``theta_dot``) and the *commanded* reference (``ref_pos``, ``ref_vel``, ``ref_acc``,
``ref_jerk``, ``ref_yaw``, ``ref_yaw_rate``, ``ref_theta``, ``ref_theta_dot``, ``ref_grip``):
the transfer, handoff and recovery references and the realized local-skill
trajectories, i.e. what the whole system commanded.  There is no single
plan, so the expert's ``plan_*`` arrays are absent; ``mission_step`` names
the plan step each row belongs to (-1 before the first).  The record's
``task`` is the mission family (``constants.MISSIONS``).  Only missions that
succeed are kept; a failed one is rejected with the first failed stage as
its reason.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.config.runtime_schema import RuntimeConfig
from pipeline.config.validate import to_dict
from pipeline.infra.atomic import write_json
from pipeline.infra.shards import TIMING, ShardJob, code_fingerprint, run_shards, shard_hash
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.settings import runtime_settings
from pipeline.scene.batch import INDEX_FILE
from pipeline.scene.schema import STAGE_FILE
from pipeline.scenegraph.language.composer import CompositionError
from pipeline.scenegraph.mission.mission_executor import ExecutorSettings, MissionExecutor
from pipeline.scenegraph.mission.mission_scene import mission_seeds
from pipeline.scenegraph.mission.oracle_skills import OracleSkills
from pipeline.scenegraph.mission.outcome import MissionResult
from pipeline.scenegraph.mission.run import (
    MISSION_TEXT_STREAM,
    compose,
    mission_instruction,
    prepare,
)
from pipeline.sim.expert import REF_KEYS, Outcome, coarse_reason
from pipeline.sim.rollouts import ROLLOUT_FILE, RolloutSetReport, failure_summary
from pipeline.sim.runner import EpisodeRunner
from pipeline.sim.synthesis import EpisodeRecord, save_record

MISSION_FILE = "mission.json"
SCENE_DIR = "scene"  # prepare() writes the stage here, inside the shard
# The code a whole-task rollout depends on (for dvc.yaml deps, like ROLLOUT_CODE): every
# pipeline module this one imports, transitively (the rule of tests/test_dvc.py). The policy
# package, sim/render.py and train/checkpoint.py came in through the standalone mission's
# policy path, which mission.py no longer carries (standalone_mission.py has it); they stay
# listed (more deps than imports is safe).
WHOLE_TASK_CODE = (
    "pipeline/constants.py",
    "pipeline/mj.py",
    "pipeline/robot",
    "pipeline/scene",
    "pipeline/tasks",
    "pipeline/planning",
    "pipeline/expert",
    "pipeline/runtime",
    "pipeline/scenegraph",
    "pipeline/perception",  # the mission executor's re-observation (recovery)
    "pipeline/baseline",
    "pipeline/policy",
    "pipeline/data/encoding.py",
    "pipeline/train/checkpoint.py",
    *(f"pipeline/sim/{m}.py" for m in ("clock", "runner", "episode", "expert", "synthesis")),
    "pipeline/sim/onboard.py",
    "pipeline/sim/render.py",
    "pipeline/sim/rollouts.py",
)
_PLANNING = ("planning", "infeasible", "the expert", "cannot compose")  # reasons before motion
# where the stock arrays of a reference go: record key -> WholeBodyReference attribute
_REF_ATTR = {k: "grip_close" if k == "grip" else k for k in REF_KEYS}


class RecordingRunner(EpisodeRunner):
    """An episode runner that also records the commanded reference on its trace grid.

    The grid is the runner's own (every ``record_every`` physics steps), with a
    first row at t = 0 before the first step, as the expert's records have.
    """

    def reset(self) -> None:
        super().reset()
        self.refs: dict[str, list] = {k: [] for k in REF_KEYS}

    def step(self, ref) -> None:
        if self.clock.steps == 0 and not self.trace.t:
            self.record(ref)  # the record grid starts at t = 0 (the first window)
        super().step(ref)

    def record(self, ref) -> None:
        super().record(ref)
        for k, attr in _REF_ATTR.items():
            v = getattr(ref, attr)
            self.refs[k].append(np.array(v, dtype=float) if np.ndim(v) else float(v))

    def arrays(self) -> dict[str, np.ndarray]:
        """The record's arrays in the expert's layout (module doc), without ``plan_*``."""
        tr = self.trace.arrays()
        out = {k: tr[k] for k in ("t", "qpos", "qvel", "act", "ctrl")}
        qa, va, u = self.uam.base_qadr, self.uam.base_vadr, self.uam
        out["base_pos"], out["base_quat"] = (
            tr["qpos"][:, qa : qa + 3],
            tr["qpos"][:, qa + 3 : qa + 7],
        )
        out["base_vel"], out["base_omega"] = (
            tr["qvel"][:, va : va + 3],
            tr["qvel"][:, va + 3 : va + 6],
        )
        out["theta"], out["theta_dot"] = tr["qpos"][:, u.arm_qadr], tr["qvel"][:, u.arm_vadr]
        out.update({f"ref_{k}": np.asarray(v, dtype=float) for k, v in self.refs.items()})
        return out


class RecordingExecutor(MissionExecutor):
    """The mission executor on a :class:`RecordingRunner` (kept in ``self.runner``)."""

    runner: RecordingRunner | None = None
    runner_type = RecordingRunner

    def _runner(self) -> EpisodeRunner:  # as MissionExecutor._runner, kept
        self.runner = super()._runner()
        return self.runner


def mission_outcome(res: MissionResult) -> Outcome:
    """Kept when the mission succeeded, else rejected by its first failure (stage: reason)."""
    if res.success:
        return Outcome("kept", "kept", "kept")
    stage, why = res.failure
    reason = f"{stage}: {why}"
    if res.collision:
        kind = "collision"
    elif res.warning:
        kind = "mujoco_warning"
    elif stage == "grounding" or why.startswith(_PLANNING):
        kind = "planning"
    else:
        kind = "predicate"
    return Outcome(kind, reason, coarse_reason(reason))


def mission_steps(t: np.ndarray, res: MissionResult) -> np.ndarray:
    """Per record time, the plan step of the last stage entered by then (-1 before any)."""
    recs = [r for r in res.records if r.step >= 0]
    starts = np.array([r.t_start for r in recs], dtype=float)
    steps = np.array([-1] + [r.step for r in recs], dtype=np.int64)
    return steps[np.searchsorted(starts, t, side="right")]


def record_mission(
    mission: str,
    seed: int,
    workdir: str | Path,
    runtime,
    *,
    record_every: int = 25,
    method: str = "mpar",
    condition: str = "C0",
    params: UAMParams = DEFAULT_PARAMS,
) -> tuple[EpisodeRecord, MissionResult]:
    """Fly mission ``(mission, seed)`` with the full expert system and record it (module doc).

    ``workdir`` receives the scene (``<workdir>/scene/scene.usda``); ``runtime`` is a
    :class:`~pipeline.runtime.settings.Runtime`.  The record's arrays are
    empty unless the mission succeeded.  ``planning_s`` is the wall time of the
    scene, graph and composition; ``execution_s`` that of the run (local plans included).
    """
    t0 = time.perf_counter()
    ms = prepare(mission, seed, workdir, offscreen=(64, 64))
    text = mission_instruction(ms.layout, np.random.default_rng([int(seed), MISSION_TEXT_STREAM]))
    try:
        plan = compose(ms, text)
    except CompositionError as exc:
        res = MissionResult(
            mission, int(seed), None, text, None, terminated=f"cannot compose {text!r}: {exc}"
        )
        rec = EpisodeRecord(
            mission,
            int(seed),
            mission_outcome(res),
            time.perf_counter() - t0,
            0.0,
            0.0,
            instruction=text,
        )
        return rec, res
    t_prep = time.perf_counter() - t0
    settings = ExecutorSettings(method=method, condition=condition, record_every=record_every)
    ex = RecordingExecutor(
        ms.scene, ms.graph, runtime, OracleSkills(runtime, params), settings, params
    )
    res = ex.run(plan, int(seed), ms.expected)
    outcome = mission_outcome(res)
    arrays = {}
    if outcome.kept:
        arrays = ex.runner.arrays()
        arrays["mission_step"] = mission_steps(arrays["t"], res)
    local = [r.t_end for r in res.records if r.stage == "local" and r.ok]
    rec = EpisodeRecord(
        mission,
        int(seed),
        outcome,
        t_prep,
        res.wall_s,
        res.duration,
        local[-1] if outcome.kept and local else None,
        arrays,
        instruction=text,
    )
    return rec, res


def record_episode(folder: Path, inputs: Mapping) -> dict:
    """Build a whole-task shard in ``folder`` (a :class:`~pipeline.infra.shards.ShardJob` build)."""
    folder = Path(folder)
    rec, res = record_mission(
        inputs["task"],
        int(inputs["seed"]),
        folder,
        runtime_settings(inputs["runtime"]),
        record_every=inputs["record_every"],
        method=inputs["method"],
        condition=inputs["condition"],
    )
    outcome = res.to_json()
    outcome.pop("wall_s", None)  # wall clock: the record's timing, not the shard's bytes
    write_json(folder / MISSION_FILE, outcome)
    if rec.kept:
        save_record(rec, folder / ROLLOUT_FILE)
    else:
        shutil.rmtree(folder / SCENE_DIR, ignore_errors=True)  # nothing will replay it
    meta = rec.meta()
    meta["reason_key"] = meta.pop("key")
    n = int(rec.arrays["t"].size) if rec.kept else 0
    file = ROLLOUT_FILE if rec.kept else None
    milestones = [bool(m) for m in res.milestones]
    return {
        **meta,
        "n_records": n,
        "file": file,
        "milestones": milestones,
        "mission_file": MISSION_FILE,
        TIMING: rec.timing(),
    }


def whole_task_jobs(
    families: Sequence[str],
    seeds_per_family: int,
    seed_base: int,
    root: Path,
    *,
    runtime: RuntimeConfig,
    record_every: int = 25,
    method: str = "mpar",
    condition: str = "C0",
) -> list[ShardJob]:
    """One shard job per (family, seed), families in order, seeds from :func:`mission_seeds`."""
    fingerprint, rt = code_fingerprint(WHOLE_TASK_CODE), to_dict(runtime)  # as the marker holds
    jobs = []
    for mission in families:
        for seed in mission_seeds(mission, seeds_per_family, seed_base):
            key = f"{mission}/{seed}"
            inputs = {
                "task": mission,
                "seed": int(seed),
                "stage": str(Path(root) / key / SCENE_DIR / STAGE_FILE),
                "record_every": int(record_every),
                "method": method,
                "condition": condition,
                "runtime": rt,
            }
            digest = shard_hash(inputs, fingerprint, ignore=("stage",))  # not its location
            jobs.append(ShardJob(str(root), key, digest, inputs, record_episode))
    return jobs


def build_whole_task_rollouts(
    families: Sequence[str],
    seeds_per_family: int,
    seed_base: int,
    root: str | Path,
    executor,
    *,
    runtime: RuntimeConfig,
    record_every: int = 25,
) -> RolloutSetReport:
    """Record (or reuse) every whole-task mission into ``root`` (module doc).

    ``runtime``: the ``runtime`` config group (the caller's: the stage passes its own).  The
    report and ``<root>/index.json`` are the plan stage's.
    """
    t0 = time.perf_counter()
    root = Path(root)
    jobs = whole_task_jobs(
        families, seeds_per_family, seed_base, root, runtime=runtime, record_every=record_every
    )
    run = run_shards(jobs, root, executor, "whole_task", [INDEX_FILE])
    index = [
        {"key": j.key, **m["result"], "hash": j.hash}
        for j, m in zip(jobs, run.markers, strict=True)
    ]
    write_json(root / INDEX_FILE, {"episodes": index, "failures": failure_summary(index)})
    seconds = time.perf_counter() - t0
    return RolloutSetReport(
        index, run.built, run.cached, run.pruned, seconds, run.timings, run.repaired
    )
