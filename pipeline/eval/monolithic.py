"""The monolithic whole-task VLA baseline of Table I: one policy for the whole mission.

"The baseline receives the complete mission instruction and generates rolling
whole-body action chunks without relational grounding, topology-guided
transfer, or feasible handoff ... its outputs are realized using the same MPAR
module as ours" (paper, Sec. VII-A).  A trial runs the whole-task policy
(trained on complete-mission demonstrations, :mod:`pipeline.baseline.whole_task`)
from the mission scene's start under one
:class:`~pipeline.runtime.episode.loop.AsyncEpisode` with MPAR, the mission
instruction as its prompt, for ``timeout`` simulated seconds.  Success is the
same as the full system's: :class:`MilestoneSequence` observes the mission's
milestone predicates in order on simulator state (acquisition, then watering
with the bottle held, then release ...), and a collision ends the trial.

Trials are shards ``whole_task/<family>/<seed>`` keyed by their inputs, the
policy checkpoint's hash and the code, beside the other evaluation trials.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.eval.stats import wilson
from pipeline.eval.threads import single_threaded
from pipeline.eval.trial_kind import EvalRun, Summary, TrialKind, Trials
from pipeline.infra.atomic import write_json
from pipeline.infra.shards import ShardJob, code_fingerprint, shard_hash
from pipeline.runtime import RUNTIME_CODE
from pipeline.runtime.episode.latency import LatencyModel
from pipeline.runtime.episode.metrics import without_wall_clock
from pipeline.runtime.episode.policy_source import PolicySource
from pipeline.runtime.serving.client import InProcessClient
from pipeline.runtime.settings import runtime_settings
from pipeline.scenegraph.mission.run import MISSION_TEXT_STREAM, mission_instruction
from pipeline.tasks.monitors import build_collision_monitor, build_predicate

NAME = "whole_task"  # the trial kind (:data:`WHOLE_TASK`)
PREFIX = "whole_task/"  # its shard keys: whole_task/<family>/<seed>
TRIAL_FILE = "whole_task.json"
WHOLE_TASK_TRIAL_CODE = (
    "pipeline/eval/monolithic.py",
    *RUNTIME_CODE,
    "pipeline/scenegraph/mission/mission_scene.py",
    "pipeline/scenegraph/mission/run.py",
)
_LATENCY_STREAM = 0x7A7E


class MilestoneSequence:
    """The mission's milestone predicates observed in order (the evaluator of Table I).

    ``update`` feeds the snapshot to the current milestone's predicate only;
    once it holds, the next one starts.  ``success`` when the last one held.
    """

    def __init__(self, predicates: Sequence, names: Sequence[str]) -> None:
        if not predicates or len(predicates) != len(names):
            raise ValueError("MilestoneSequence needs one name per predicate, at least one")
        self.predicates, self.names = list(predicates), list(names)
        self.reset()

    def reset(self) -> None:
        for p in self.predicates:
            p.reset()
        self.current, self.times = 0, []
        self.success, self.success_time = False, None

    def update(self, info) -> None:
        if self.success:
            return
        p = self.predicates[self.current]
        p.update(info)
        if p.success:
            self.times.append(p.success_time)
            self.current += 1
            if self.current == len(self.predicates):
                self.success, self.success_time = True, p.success_time

    @property
    def achieved(self) -> int:
        return len(self.times)

    def reason(self) -> str:
        if self.success:
            return f"every milestone, the last at t={self.success_time:.3f}s"
        name = self.names[self.current]
        return (
            f"milestone {self.current + 1} ({name}) not observed: "
            f"{self.predicates[self.current].reason()}"
        )


def milestone_sequence(layout) -> MilestoneSequence:
    """The milestone predicates of a mission layout, in order."""
    from pipeline.scenegraph.mission.mission_scene import (  # lazy: loads mujoco, pxr, trimesh
        mission_truth,
        step_layout,
    )

    truth = mission_truth(layout)
    preds = [
        build_predicate(step_layout(layout, m.skill, m.target, m.receptacle), m.skill)
        for m in truth
    ]
    return MilestoneSequence(preds, [m.skill for m in truth])


def checkpoint_sha(policy_dir: str | Path) -> str:
    """A digest of a checkpoint folder's files (names and bytes)."""
    h = hashlib.sha256()
    for p in sorted(Path(policy_dir).rglob("*")):
        if p.is_file():
            h.update(p.relative_to(policy_dir).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def whole_task_jobs(
    entries: Sequence[Mapping],
    missions_root: Path,
    root: Path,
    *,
    policy_dir: str,
    runtime: Mapping,
    method: str,
    condition: str,
    timeout: float,
) -> list[ShardJob]:
    """One shard per mission scene (the full system's Table I scenes)."""
    fingerprint = code_fingerprint(WHOLE_TASK_TRIAL_CODE)
    sha = checkpoint_sha(policy_dir)
    jobs = []
    for e in entries:
        inputs = {
            "mission": e["mission"],
            "seed": int(e["seed"]),
            "stage": str(Path(missions_root) / e["stage"]),
            "policy": str(policy_dir),
            "policy_sha": sha,
            "runtime": dict(runtime),
            "method": method,
            "condition": condition,
            "timeout": float(timeout),
        }
        digest = shard_hash(inputs, fingerprint, ignore=("stage", "policy"))
        jobs.append(
            ShardJob(
                str(root),
                f"{PREFIX}{e['mission']}/{e['seed']}",
                digest,
                inputs,
                run_whole_task_trial,
            )
        )
    return jobs


@functools.lru_cache(maxsize=1)
def _inference(policy_dir: str, sha: str):
    from pipeline.policy.registry import load_policy  # lazy: loads torch
    from pipeline.runtime.serving.inference import PolicyInference  # lazy: loads torch

    policy, processor = load_policy(policy_dir, device="cpu")
    return PolicyInference(policy.eval(), processor, seed=0)


def run_whole_task_trial(folder: Path, inputs: Mapping) -> dict:
    """One monolithic mission trial into ``folder``; its index entry."""
    return single_threaded(_run, folder, inputs)


def _run(folder: Path, inputs: Mapping) -> dict:
    from pipeline.runtime.episode.loop import (  # lazy: loads mujoco, pxr, trimesh
        AsyncEpisode,
        EpisodeSettings,
    )
    from pipeline.scene.compiler import compile_stage  # lazy: loads mujoco, pxr, trimesh
    from pipeline.sim.render import MultiViewRenderer  # lazy: loads mujoco
    from pipeline.sim.runner import EpisodeRunner  # lazy: loads mujoco
    from pipeline.tasks.contacts import StepInfoExtractor  # lazy: loads mujoco

    seed = int(inputs["seed"])
    settings = runtime_settings(inputs["runtime"])
    inference = _inference(inputs["policy"], inputs["policy_sha"])
    h, w = inference.metadata["image_size"]
    scene = compile_stage(inputs["stage"], offscreen=(w, h))
    layout, model = scene.layout, scene.model
    text = mission_instruction(layout, np.random.default_rng([seed, MISSION_TEXT_STREAM]))
    sequence = milestone_sequence(layout)
    runner = EpisodeRunner(
        model,
        keyframe=scene.init_key,
        predicate=sequence,
        snapshot=StepInfoExtractor(model, tuple(a.instance_id for a in layout.assets)),
        collision_monitor=build_collision_monitor(layout),
        record_every=25,
    )
    takeover = settings.method(inputs["method"], inputs["condition"], layout)
    latency = LatencyModel(
        inputs["condition"], settings.config.latency, np.random.default_rng([seed, _LATENCY_STREAM])
    )
    episode = EpisodeSettings(timeout=inputs["timeout"], obs_period=settings.config.obs_period)
    with MultiViewRenderer(model, w, h, "fast") as renderer:
        out = AsyncEpisode(
            scene,
            PolicySource(InProcessClient(inference), seed=seed),
            takeover,
            latency,
            instruction=text,
            settings=episode,
            scales=settings.scales,
            renderer=renderer,
            runner=runner,
            layout=layout,
        ).run()
    res = out.result
    failure = None
    if not out.success:
        failure = "collision" if res.collision else "mujoco_warning" if out.warning else "timeout"
    record = {
        "mission": inputs["mission"],
        "seed": seed,
        "instruction": text,
        "success": bool(out.success),
        "milestones": sequence.achieved,
        "expected_milestones": len(sequence.names),
        "milestone_times": sequence.times,
        "reason": out.warning or res.reason,
        "failure": failure,
        "collision": bool(res.collision),
        "duration": res.duration,
        "metrics": without_wall_clock(out.metrics.to_dict()),  # the same bytes every run
        "trajectory": {k: np.asarray(v).tolist() for k, v in out.trajectory.items()},
    }
    write_json(folder / TRIAL_FILE, record)
    return {
        k: record[k]
        for k in (
            "mission",
            "seed",
            "success",
            "milestones",
            "expected_milestones",
            "reason",
            "failure",
            "collision",
        )
    }


def crashed_whole_task(job: ShardJob, reason: str) -> dict:
    """The index entry of a trial that crashed or timed out: a failure with its reason."""
    i = job.inputs
    return {
        "mission": i["mission"],
        "seed": i["seed"],
        "success": False,
        "milestones": 0,
        "expected_milestones": None,
        "reason": f"crashed: {reason}",
        "failure": "crash",
        "collision": False,
    }


def _jobs(run: EvalRun) -> list[ShardJob]:
    """The baseline's trials on the mission scenes, with ``eval.missions.baseline`` and a
    whole-task policy; none otherwise."""
    mcfg = run.ev.missions
    if run.missions_root is None or not mcfg.baseline or run.baseline is None:
        return []
    return whole_task_jobs(
        run.missions,
        run.missions_root,
        run.root,
        policy_dir=run.baseline,
        runtime=run.runtime,
        method=mcfg.method,
        condition=mcfg.condition,
        timeout=mcfg.baseline_timeout,
    )


def summarise_whole_task(run: EvalRun, trials: Trials, timings: Mapping[str, dict]) -> Summary:
    """The baseline's mission success (Table I's first column, which the mission trials'
    summary lays out beside theirs)."""
    whole = trials[NAME]
    if not whole:
        return Summary()
    base = wilson(sum(bool(e["success"]) for e in whole), len(whole))
    return Summary(
        {
            "n_whole_task": len(whole),
            "mission_success_whole_task": round(base.rate, 4),
            "mission_successes_whole_task": base.successes,
        }
    )


WHOLE_TASK = TrialKind(
    NAME, PREFIX, _jobs, run_whole_task_trial, crashed_whole_task, summarise_whole_task
)
