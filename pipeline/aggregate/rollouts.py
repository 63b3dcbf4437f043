"""Aggregation rollouts: the current policy in MuJoCo on fresh training scenes, relabelled.

One rollout is (round, skill, seed): the scene ``layout_for_seed(skill, seed)`` with its
instruction drawn as the evaluation draws it, a latency condition drawn from the seed
among ``conditions``, and the policy in process through the runtime as evaluated
(``method``: MPAR by default, the bundle's runtime settings).  Every ``CHUNK_DT`` on the
simulated clock :class:`WindowRecorder` takes the visited state, renders the base and
wrist cameras with the render stage's renderer and preset, and relabels the state with
the expert (:mod:`.relabel`).  The rollout ends on success (plus the episode's 0.5 s),
a collision, an unrecoverable state or the timeout; the windows of the last ``CUT_S``
before a collision or an unrecoverable state are dropped, not relabelled.

Each rollout is a shard (:mod:`pipeline.infra.shards`) holding a frames shard
(:mod:`pipeline.data.frames`: ``windows.safetensors``, ``base/``, ``wrist/``) when it
kept a window, and ``rollout.json`` (outcome, counts, the replan check) always.
"""

from __future__ import annotations

import functools
import shutil
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from pipeline import constants as C
from pipeline.aggregate.relabel import (
    Relabel,
    Relabeler,
    replan_error,
    unrecoverable,
    window_arrays,
)
from pipeline.data.frames import write_frames_shard
from pipeline.data.windows import EpisodeWindows
from pipeline.infra.atomic import write_json
from pipeline.infra.threads import one_thread
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime import RUNTIME_CODE
from pipeline.runtime.episode.latency import LatencyModel
from pipeline.runtime.episode.policy_source import PolicySource
from pipeline.runtime.serving.client import InProcessClient
from pipeline.runtime.settings import runtime_settings
from pipeline.tasks.goals import interaction_goal
from pipeline.tasks.skills import instruction

ROLLOUT_FILE = "rollout.json"
CUT_S = 0.5  # s of windows dropped before a collision or an unrecoverable state
_CONDITION_STREAM = 0xA66E  # the condition draw's own stream
_SCENE_STREAM = 0x51DE  # the instruction draw: the evaluation's (eval/local_skills.py)
_CHECK_STREAM = 0xC8EC  # which window the replan check takes
ROLLOUT_CODE = (
    "pipeline/aggregate/relabel.py",
    "pipeline/aggregate/rollouts.py",
    *RUNTIME_CODE,
)


class WindowRecorder:
    """Every ``CHUNK_DT`` of an episode: the state, its two images and its relabel.

    Call :meth:`start` before the episode runs; it records window 0 and schedules the
    next ones on the runner's clock.  Sets the episode's ``stop_reason`` on an
    unrecoverable state.
    """

    def __init__(self, episode, layout, relabeler: Relabeler, renderer) -> None:
        self.episode, self.layout, self.relabeler = episode, layout, relabeler
        self.renderer = renderer
        runner = episode.runner
        self.t0 = runner.t
        self.obj = layout.held_id or layout.target_id
        self.rest = np.asarray(layout.asset(self.obj).pose.pos, dtype=float)
        self.rows: list[dict] = []
        self.images: list[tuple[np.ndarray, np.ndarray]] = []
        self.states: list = []  # the visited WholeBodyState of each window
        self.labels: list[Relabel] = []  # and its relabel
        self.stop_t: float | None = None

    def start(self) -> None:
        self._capture(self.episode.runner.t)

    def _capture(self, now: float) -> None:
        ep = self.episode
        if ep._ended or ep.stop_reason is not None:
            return
        runner = ep.runner
        state = runner.state()
        self.relabeler.observe(runner.last_info, self.obj)
        label = self.relabeler(now, state)
        why = unrecoverable(runner.last_info, self.layout, self.relabeler, label.tau, self.rest)
        if why is not None:
            ep.stop_reason, self.stop_t = why, now
            return
        views = self.renderer.render(runner.data)
        self.rows.append(window_arrays(state, label))
        self.images.append((views[C.CAMERA_BASE], views[C.CAMERA_WRIST]))
        self.states.append(state)
        self.labels.append(label)
        t_next = self.t0 + len(self.rows) * C.CHUNK_DT
        runner.clock.schedule(t_next, self._capture)

    def kept(self, collided_at: float | None) -> int:
        """How many leading windows to keep: all, or those ``CUT_S`` before the end event."""
        end = self.stop_t if self.stop_t is not None else collided_at
        if end is None:
            return len(self.rows)
        n = int(np.floor((end - CUT_S - self.t0) / C.CHUNK_DT + 1e-9)) + 1
        return max(0, min(n, len(self.rows)))

    def windows(self, n: int) -> EpisodeWindows:
        """The first ``n`` windows (``n >= 1``) as the export's :class:`EpisodeWindows`."""
        rows = self.rows[:n]
        return EpisodeWindows(
            times=np.arange(n, dtype=np.float64) * C.CHUNK_DT,
            record_index=np.arange(n, dtype=np.int64),
            **{f: np.stack([r[f] for r in rows]) for f in rows[0]},
        )


def condition_of(seed: int, conditions) -> str:
    """The latency condition of a rollout, drawn from its seed."""
    rng = np.random.default_rng([int(seed), _CONDITION_STREAM])
    return str(conditions[int(rng.integers(len(conditions)))])


@functools.lru_cache(maxsize=2)
def _inference(policy_dir: str, sha: str):
    """The policy of ``policy_dir`` wrapped for inference, once per worker process."""
    from pipeline.policy.registry import load_policy  # lazy: loads torch
    from pipeline.runtime.serving.inference import PolicyInference  # lazy: loads torch

    policy, processor = load_policy(Path(policy_dir), device="cpu")
    return PolicyInference(policy, processor, seed=0)


def run_rollout(folder: Path, inputs: Mapping) -> dict:
    """One rollout into ``folder`` (module doc); its record.  One BLAS/torch thread."""
    with one_thread():
        return _run_rollout(Path(folder), inputs)


def _run_rollout(folder: Path, inputs: Mapping) -> dict:
    from pipeline.runtime.episode.local import LATENCY_STREAM  # lazy: loads mujoco, pxr, trimesh
    from pipeline.runtime.episode.loop import (  # lazy: loads mujoco, pxr, trimesh
        AsyncEpisode,
        EpisodeSettings,
    )
    from pipeline.scene.randomiser import layout_for_seed  # lazy: loads mujoco, pxr, trimesh
    from pipeline.sim.render import MultiViewRenderer  # lazy: loads mujoco
    from pipeline.sim.synthesis import build_scene, plan_for  # lazy: loads mujoco, pxr, trimesh

    skill, seed, cond = inputs["skill"], int(inputs["seed"]), inputs["condition"]
    settings = runtime_settings(inputs["runtime"])
    layout = layout_for_seed(skill, seed)
    text = instruction(layout, np.random.default_rng([seed, _SCENE_STREAM]))
    goal = interaction_goal(layout)
    plan, problem, _ = plan_for(layout, DEFAULT_PARAMS, None)
    if problem is not None:  # no expert to relabel with: counted, nothing recorded
        record = {
            "skill": skill,
            "seed": seed,
            "condition": cond,
            "instruction": text,
            "success": False,
            "reason": f"no expert plan: {problem}",
            "collision": False,
            "unrecoverable": None,
            "duration": 0.0,
            "n_recorded": 0,
            "n_windows": 0,
        }
        write_json(folder / ROLLOUT_FILE, record)
        return record
    w, h = int(inputs["width"]), int(inputs["height"])
    scene = build_scene(layout, folder / ".scene", offscreen=(w, h))
    source = PolicySource(
        InProcessClient(_inference(inputs["policy"], inputs["policy_sha"])), seed=seed
    )
    takeover = settings.method(inputs["method"], cond, layout)
    latency = LatencyModel(
        cond, settings.config.latency, np.random.default_rng([seed, LATENCY_STREAM])
    )
    episode = EpisodeSettings(
        timeout=float(inputs["timeout"]), obs_period=settings.config.obs_period
    )
    with MultiViewRenderer(scene.model, w, h, inputs["preset"]) as renderer:
        ep = AsyncEpisode(
            scene,
            source,
            takeover,
            latency,
            instruction=text,
            skill=skill,
            settings=episode,
            scales=settings.scales,
            renderer=renderer,
        )
        rec = WindowRecorder(ep, layout, Relabeler(plan, settings.scales), renderer)
        rec.start()
        out = ep.run()
    shutil.rmtree(folder / ".scene", ignore_errors=True)
    res = out.result
    collided_at = ep.runner.t if res.collision else None
    n = rec.kept(collided_at)
    record = {
        "skill": skill,
        "seed": seed,
        "condition": cond,
        "instruction": text,
        "success": bool(out.success),
        "reason": res.reason,
        "collision": bool(res.collision),
        "unrecoverable": ep.stop_reason,
        "duration": round(float(ep.runner.t - rec.t0), 3),
        "n_recorded": len(rec.rows),
        "n_windows": n,
    }
    if inputs.get("replan_check") and n:
        record["replan"] = _replan_check(layout, goal, rec, n, seed)
    if n:
        meta = {
            "task": skill,
            "seed": seed,
            "instruction": text,
            "width": w,
            "height": h,
            "preset": inputs["preset"],
            "source": int(inputs["round"]),
            "condition": cond,
        }
        base = np.stack([b for b, _ in rec.images[:n]])
        wrist = np.stack([x for _, x in rec.images[:n]])
        write_frames_shard(folder, rec.windows(n), base, wrist, meta)
    write_json(folder / ROLLOUT_FILE, record)
    return record


def _replan_check(layout, goal, rec: WindowRecorder, n: int, seed: int) -> dict | None:
    """The relabel against a full replan at one window before the plan's first grip event."""
    plan = rec.relabeler.plan
    first_event = min((e.time for e in plan.events), default=plan.duration)
    early = [i for i in range(n) if rec.labels[i].tau < first_event]
    if not early:
        return None
    i = early[int(np.random.default_rng([seed, _CHECK_STREAM]).integers(len(early)))]
    head = {"window": i, "tau": round(rec.labels[i].tau, 3)}
    try:
        err = replan_error(layout, goal, rec.states[i], rec.labels[i])
    except ValueError as exc:  # no plan from there (a rest pose in an obstacle): counted
        return {**head, "error": str(exc)}
    return {**head, **{k: round(v, 5) for k, v in err.items()}}
