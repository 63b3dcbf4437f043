"""Paired local-skill trials under C0-C3 (paper, Sec. VII-C, Table II) as cached shards.

One trial is (task, scene seed, condition, method): the scene is drawn from
the seed with the scenes stage's randomiser, and the same scenes, seeds and
latency draws are used for every method and condition (paired trials).  The
chunk source is the bundle's trained policy (in process, cameras rendered
per observation), a stock LeRobot checkpoint the same way (``eval.source`` ``lerobot``:
:mod:`pipeline.runtime.serving.lerobot_stock`, keyed by the checkpoint's digest) or the
expert oracle.  Each trial is a shard
(:mod:`pipeline.infra.shards`) keyed by its inputs, the bundle's manifest hash
and the code, run through the executor with its per-task timeout; a trial
that crashes or times out is recorded as a failure with its reason
(:func:`collect`), never dropped.  Success is decided by the task predicate
on simulator state, never by what a component reports.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.config.errors import ConfigError
from pipeline.config.validate import to_dict
from pipeline.constants import GRIPPER_CLOSE_THRESHOLD
from pipeline.eval import diagnostic
from pipeline.eval.tables import collision_runs, failure_counts, mechanism_table, success_table
from pipeline.eval.threads import single_threaded
from pipeline.eval.trial_kind import EvalRun, Summary, TrialKind, Trials
from pipeline.expert.wholebody import plan_skill
from pipeline.infra.atomic import write_json
from pipeline.infra.shards import (
    TIMING,
    ShardJob,
    code_fingerprint,
    collect_shards,
    crash_entry,
    shard_hash,
)
from pipeline.runtime import RUNTIME_CODE
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.runtime.episode.metrics import without_wall_clock
from pipeline.runtime.episode.policy_source import PolicySource
from pipeline.runtime.episode.skill import result_dict
from pipeline.runtime.episode.sources import OracleSource, ShadowedSource
from pipeline.runtime.serving.client import InProcessClient
from pipeline.runtime.settings import runtime_settings
from pipeline.tasks.goals import interaction_goal
from pipeline.tasks.skills import instruction

NAME = "local_skills"  # the trial kind (:data:`LOCAL_SKILLS`)
PREFIX = ""  # its shard keys: <task>/<seed>/<condition>/<method>, under no prefix
TRIAL_FILE = "trial.json"
INDEX_FILE = "index.json"
# The code a trial's result depends on (its shard hash): not the tables and the report,
# so that rewording the report reuses every trial.
TRIAL_CODE = ("pipeline/eval/local_skills.py", *RUNTIME_CODE)
# the stage's code (dvc.yaml deps): the trials' and the whole of pipeline/eval
EVAL_CODE = (*(c for c in TRIAL_CODE if not c.startswith("pipeline/eval/")), "pipeline/eval")
SOURCES = ("policy", "oracle", "lerobot")  # eval.source: the chunk source of the trials
_SCENE_STREAM = 0x51DE  # instruction draws, apart from the scene's own
# (phrase of the predicate's reason, failure class) for the failure analysis
FAILURE_KEYS = (
    ("not grasped", "acquisition_miss"), ("drop", "drop"), ("released", "release"),
    ("pour", "pour"), ("touches its support", "not_lifted"),
    ("not commanded", "gripper_not_closed"),
)  # fmt: skip


def trial_key(task: str, seed: int, condition: str, method: str) -> str:
    return f"{PREFIX}{task}/{seed}/{condition}/{method}"


def trial_jobs(
    tasks: Sequence[str],
    seeds: Sequence[int],
    conditions: Sequence[str],
    methods: Sequence[str],
    root: Path,
    *,
    source: str,
    runtime: Mapping,
    bundle: str | None,
    bundle_sha: str | None,
    timeout: float,
    lerobot: str | None = None,
    lerobot_sha: str | None = None,
) -> list[ShardJob]:
    """One shard job per paired trial (module doc), in table order.

    ``lerobot``/``lerobot_sha``: the stock checkpoint and its digest (source ``lerobot``).
    """
    if source not in SOURCES:
        raise ValueError(f"eval source must be one of {SOURCES}, got {source!r}")
    if source == "policy" and not bundle:
        raise ValueError("eval source 'policy' needs the runtime bundle")
    if source == "lerobot" and not (lerobot and lerobot_sha):
        raise ValueError("eval source 'lerobot' needs the checkpoint and its digest")
    stock = {"lerobot_policy": lerobot, "lerobot_sha": lerobot_sha} if source == "lerobot" else {}
    fingerprint = code_fingerprint(TRIAL_CODE)
    jobs = []
    for task in tasks:
        for seed in seeds:
            for cond in conditions:
                for method in methods:
                    inputs = {
                        "task": task,
                        "seed": int(seed),
                        "condition": cond,
                        "method": method,
                        "source": source,
                        "runtime": dict(runtime),
                        "bundle": bundle,
                        "bundle_sha": bundle_sha,
                        "timeout": float(timeout),
                        **stock,
                    }
                    digest = shard_hash(inputs, fingerprint, ignore=("bundle", "lerobot_policy"))
                    key = trial_key(task, seed, cond, method)
                    jobs.append(ShardJob(str(root), key, digest, inputs, run_trial))
    return jobs


@functools.lru_cache(maxsize=2)
def _policy(bundle: str, sha: str | None):
    """The bundle's policy wrapped for inference, loaded once per worker process."""
    from pipeline.runtime.bundle.core import load_bundle  # lazy: loads mujoco
    from pipeline.runtime.serving.inference import PolicyInference  # lazy: loads torch

    with load_bundle(bundle) as b:
        policy, processor = b.load_policy("cpu")
    return PolicyInference(policy, processor, seed=0)


@functools.lru_cache(maxsize=2)
def _stock(path: str, sha: str):
    """The stock LeRobot checkpoint wrapped for inference, loaded once per worker process."""
    from pipeline.runtime.serving.lerobot_stock import LeRobotInference  # lazy: loads torch

    return LeRobotInference.from_pretrained(path, "cpu", seed=0)


def _inference(inputs: Mapping):
    """The trial's policy: the stock checkpoint (source ``lerobot``) or the bundle's."""
    if inputs["source"] == "lerobot":
        return _stock(inputs["lerobot_policy"], inputs["lerobot_sha"])
    return _policy(inputs["bundle"], inputs["bundle_sha"])


def lerobot_checkpoint(ev) -> tuple[str | None, str | None]:
    """(absolute path, digest) of ``eval.lerobot_policy`` with source ``lerobot``, else Nones.

    ConfigError naming the key when the path is not a LeRobot ``pretrained_model`` folder.
    """
    if ev.source != "lerobot":
        return None, None
    from pipeline.runtime.serving.lerobot_stock import checkpoint_digest  # lazy: loads torch

    try:
        return str(Path(ev.lerobot_policy).resolve()), checkpoint_digest(ev.lerobot_policy)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"eval.lerobot_policy: {exc}") from exc


def classify_failure(out) -> str:
    """The stage a failed trial failed in: collision, warning, rejected, acquisition, ..."""
    res, m = out.result, out.metrics
    if out.warning:
        return "mujoco_warning"
    if res.collision:
        return "collision"
    if m.chunks and m.rejected == m.chunks:
        return "rejected_handoffs"
    reason = res.reason.lower()
    for key, name in FAILURE_KEYS:
        if key in reason:
            return name
    return "timeout"


def failure_reason(failure: str | None, reason: str, chunks: int) -> str:
    """The reason a trial record states: a failure classed ``rejected_handoffs`` says so
    first, before what the task's predicate found at the end."""
    if failure == "rejected_handoffs":
        return f"every one of the {chunks} chunks was rejected at its handoff; then {reason}"
    return reason


def run_trial(folder: Path, inputs: Mapping) -> dict:
    """Run one trial into ``folder`` (``trial.json``) and return its summary.

    One BLAS and one torch thread per trial: the executor already runs one trial per
    core, and oversubscribed threads made the realization several times slower.
    """
    return single_threaded(_run_trial, folder, inputs)


def _run_trial(folder: Path, inputs: Mapping) -> dict:
    from pipeline.runtime.episode.local import (  # lazy: loads mujoco, pxr, trimesh
        oracle_episode,
        run_episode,
    )
    from pipeline.runtime.episode.loop import EpisodeSettings  # lazy: loads mujoco, pxr, trimesh
    from pipeline.scene.randomiser import layout_for_seed  # lazy: loads mujoco, pxr, trimesh
    from pipeline.sim.render import MultiViewRenderer  # lazy: loads mujoco
    from pipeline.sim.synthesis import build_scene  # lazy: loads mujoco, pxr, trimesh

    task, seed = inputs["task"], int(inputs["seed"])
    settings = runtime_settings(inputs["runtime"])
    layout = layout_for_seed(task, seed)
    text = instruction(layout, np.random.default_rng([seed, _SCENE_STREAM]))
    method, cond = inputs["method"], inputs["condition"]
    if inputs["source"] == "oracle":
        scene = build_scene(layout, folder)
        plan = plan_skill(layout, interaction_goal(layout))
        out = oracle_episode(scene, plan, method, cond, settings, seed, instruction=text)
    else:
        inference = _inference(inputs)
        h, w = inference.metadata["image_size"]
        scene = build_scene(layout, folder, offscreen=(w, h))
        expert = OracleSource(plan_skill(layout, interaction_goal(layout)), scales=settings.scales)
        source = ShadowedSource(PolicySource(InProcessClient(inference), seed=seed), expert)
        with MultiViewRenderer(scene.model, w, h, "fast") as renderer:
            out = run_episode(
                scene,
                source,
                method,
                cond,
                settings,
                seed,
                instruction=text,
                episode=EpisodeSettings(timeout=inputs["timeout"]),
                renderer=renderer,
            )
    record = result_dict(out)
    if inputs["source"] != "oracle":
        goal = interaction_goal(layout).tcp_pos
        record["shadow"] = shadow_bins(shadow_errors(source.records, out.trajectory, goal))
    failure = None if out.success else classify_failure(out)
    record["reason"] = failure_reason(failure, record["reason"], out.metrics.chunks)
    record.update(
        task=task,
        seed=seed,
        instruction=text,
        failure=failure,
        approach=approach(interaction_goal(layout).tcp_pos, out.trajectory, out.chunks),
    )
    record["trajectory"] = {k: np.asarray(v).tolist() for k, v in out.trajectory.items()}
    record = without_wall_clock(record)  # the same trial gives the same bytes
    write_json(folder / TRIAL_FILE, record)
    timing = {"realize_ms": [round(float(c.realize_ms), 3) for c in out.chunks]}
    return {**summary(record), TIMING: timing}  # the stage's metrics only (shards module doc)


def summary(record: Mapping) -> dict:
    """The index entry of a trial (no per-chunk records)."""
    keys = (
        "task",
        "seed",
        "condition",
        "method",
        "success",
        "reason",
        "failure",
        "collision",
        "approach",
        "shadow",
    )
    return {**{k: record.get(k) for k in keys}, "metrics": record["metrics"]}


def approach(goal_tcp, trajectory: Mapping, chunks: Sequence = ()) -> dict:
    """How near the TCP came to the interaction goal's TCP position, and the gripper's close.

    ``closest``/``final``: TCP distances [m] at the nearest recorded state and the last one;
    ``t_closest``: when; ``t_close``: the first recorded time the grip was commanded closed
    (None: never); ``close_dist``: the TCP's distance then.  From the episode trajectory's
    ``tcp`` and ``grip`` records (module doc of :mod:`pipeline.runtime.episode.loop`).  Of the
    chunks (:class:`~pipeline.runtime.episode.metrics.ChunkRecord`): ``close_chunks``, how many
    asked for a close in any entry, and ``last_reach`` [m], how far the last one asked the
    base to go (None without chunks).
    """
    t = np.asarray(trajectory["t"], dtype=float)
    tcp = np.asarray(trajectory["tcp"], dtype=float).reshape(-1, 3)
    if not len(t) or len(tcp) != len(t):
        raise ValueError(f"approach: {len(t)} times but {len(tcp)} TCP positions")
    dist = np.linalg.norm(tcp - np.asarray(goal_tcp, dtype=float).reshape(3), axis=1)
    k = int(np.argmin(dist))
    closed = np.flatnonzero(np.asarray(trajectory["grip"], dtype=float) > GRIPPER_CLOSE_THRESHOLD)
    c = int(closed[0]) if closed.size else None
    return {
        "closest": round(float(dist[k]), 4),
        "t_closest": round(float(t[k]), 3),
        "final": round(float(dist[-1]), 4),
        "t_close": None if c is None else round(float(t[c]), 3),
        "close_dist": None if c is None else round(float(dist[c]), 4),
        "close_chunks": sum(any(g > GRIPPER_CLOSE_THRESHOLD for g in ch.grip) for ch in chunks),
        "last_reach": round(float(chunks[-1].reach), 4) if chunks else None,
    }


# TCP distance to the interaction goal [m] binning the closed-loop diagnostic (upper edges)
SHADOW_EDGES = (0.05, 0.10, 0.20, 0.40, float("inf"))


def _first_close(chunk: np.ndarray) -> int | None:
    closed = np.flatnonzero(chunk[:, 3] > GRIPPER_CLOSE_THRESHOLD)
    return int(closed[0]) if closed.size else None


def shadow_errors(records: Sequence, trajectory: Mapping, goal_tcp) -> list[dict]:
    """Per observation of a trial, the source's chunk against the expert's from that state.

    ``dist``: the TCP's distance to the interaction goal at the observation (the recorded
    TCP nearest in time); ``pos``: the mean base-position error over the entries [m];
    ``joint``: the mean absolute joint error [rad]; ``grip``: the share of entries whose
    close / open command agrees; ``close``/``expert_close``: the first entry asking for a
    close (None: none) in the source's and the expert's chunk.
    """
    t = np.asarray(trajectory["t"], dtype=float)
    tcp = np.asarray(trajectory["tcp"], dtype=float).reshape(-1, 3)
    goal = np.asarray(goal_tcp, dtype=float).reshape(3)
    out = []
    for r in records:
        k = int(np.clip(np.searchsorted(t, r.t_obs), 0, len(t) - 1))
        a, e = np.asarray(r.chunk, float), np.asarray(r.expert, float)
        closed_a, closed_e = a[:, 3] > GRIPPER_CLOSE_THRESHOLD, e[:, 3] > GRIPPER_CLOSE_THRESHOLD
        out.append(
            {
                "t_obs": round(float(r.t_obs), 3),
                "dist": float(np.linalg.norm(tcp[k] - goal)),
                "pos": float(np.linalg.norm(a[:, 4:7] - e[:, 4:7], axis=1).mean()),
                "joint": float(np.abs(a[:, :3] - e[:, :3]).mean()),
                "grip": float(np.mean(closed_a == closed_e)),
                "close": _first_close(a),
                "expert_close": _first_close(e),
            }
        )
    return out


def shadow_bins(errors: Sequence[Mapping]) -> list[dict]:
    """The diagnostic per distance bin (:data:`SHADOW_EDGES`): count and sums to pool.

    Sums, not means, so that bins pool over trials exactly (``pos_sum / n``).
    ``expert_closes``: observations whose expert chunk asks for a close; ``both_close``:
    those where the source's chunk asks for one too.
    """
    bins = []
    lo = 0.0
    for hi in SHADOW_EDGES:
        sel = [e for e in errors if lo <= e["dist"] < hi]
        bins.append(
            {
                "lo": lo,
                "hi": None if hi == float("inf") else hi,
                "n": len(sel),
                "pos_sum": round(sum(e["pos"] for e in sel), 6),
                "joint_sum": round(sum(e["joint"] for e in sel), 6),
                "grip_sum": round(sum(e["grip"] for e in sel), 6),
                "expert_closes": sum(e["expert_close"] is not None for e in sel),
                "both_close": sum(
                    e["expert_close"] is not None and e["close"] is not None for e in sel
                ),
            }
        )
        lo = hi
    return bins


def collect(
    jobs: Sequence[ShardJob],
    root: Path,
    executor,
    desc: str = "evaluate",
    crashed=None,
    key: str = "trials",
):
    """:func:`~pipeline.infra.shards.collect_shards` defaulting to the local-skill failure entry."""
    return collect_shards(
        jobs, root, executor, crashed or crashed_trial, desc=desc, key=key, index_file=INDEX_FILE
    )


def crashed_trial(job: ShardJob, reason: str) -> dict:
    """The index entry of a trial that crashed or timed out: a failure with its reason."""
    return crash_entry(
        job,
        ("task", "seed", "condition", "method"),
        success=False,
        reason=f"crashed: {reason}",
        failure="crash",
        collision=False,
        metrics={},
    )


def bundle_runtime(runtime, bundle_dir: Path | None) -> tuple[dict, str | None]:
    """(runtime parameters, manifest sha256): the bundle's when there is one, else those of
    the ``runtime`` group ``runtime``."""
    if bundle_dir is None:
        return to_dict(runtime), None
    sha = hashlib.sha256((Path(bundle_dir) / MANIFEST_FILE).read_bytes()).hexdigest()
    return json_runtime(bundle_dir), sha


def local_jobs(run: EvalRun) -> list[ShardJob]:
    """The paired local-skill trials of the ``eval`` group (Table II)."""
    ev = run.ev
    seeds = [ev.seed_base + i for i in range(ev.trials_per_cell)]
    stock, stock_sha = lerobot_checkpoint(ev)
    return trial_jobs(
        ev.tasks,
        seeds,
        ev.conditions,
        ev.methods,
        run.root,
        source=ev.source,
        runtime=run.runtime,
        bundle=run.bundle,
        bundle_sha=run.bundle_sha,
        timeout=ev.timeout,
        lerobot=stock,
        lerobot_sha=stock_sha,
    )


def local_results(ev, index: Sequence[Mapping], preset: str | None = None) -> tuple[dict, dict]:
    """(metrics, tables) of the local-skill trials of the ``eval`` group ``ev``: Tables II and
    III, failures, collisions; ``preset`` is named in the report."""
    success = success_table(index, ev.methods, ev.tasks, ev.conditions)
    mech_conds = tuple(c for c in ("C2", "C3") if c in ev.conditions) or tuple(ev.conditions)
    both = all(m in ev.methods for m in ("nominal_time", "mpar"))
    mech = mechanism_table(index, mech_conds) if both else None
    failures, collisions = failure_counts(index), collision_runs(index, ev.methods)
    info = {
        "preset": preset,
        "source": ev.source,
        "methods": ev.methods,
        "conditions": ev.conditions,
        "trials_per_cell": ev.trials_per_cell,
    }
    metrics = {"n_trials": len(index), "n_crashed": sum(e.get("failure") == "crash" for e in index)}
    for m in ev.methods:
        metrics[f"success_{m}"] = round(success["overall"][m].rate, 4)
        metrics[f"collisions_{m}"] = collisions[m]
        for c in ev.conditions:
            metrics[f"success_{m}_{c}"] = round(success["condition"][c][m].rate, 4)
    if mech is not None:
        for c in mech_conds:
            for name in ("phase_p50", "phase_p95", "skipped_arc", "repeated_arc"):
                for m in ("nominal_time", "mpar"):
                    v = mech[c][name][m]
                    metrics[f"{name}_{m}_{c}"] = None if v != v else round(v, 4)
        for m in ("nominal_time", "mpar"):
            v = mech["rejection_pct"][m]
            metrics[f"rejection_pct_{m}"] = None if v != v else round(v, 3)
    tables = {
        "success": success,
        "mech": mech,
        "failures": failures,
        "collisions": collisions,
        "info": info,
    }
    return metrics, tables


def summarise_local(run: EvalRun, trials: Trials, timings: Mapping[str, dict]) -> Summary:
    """The local-skill figures (:func:`local_results`, the realization's timings of the
    trials built in this run) and the tables report.md lays out."""
    local = trials[NAME]
    metrics, tables = local_results(run.ev, local, run.preset)
    timed = [{**e, **timings[e["key"]]} for e in local if e["key"] in timings]
    metrics.update(diagnostic.realization_metrics(timed, run.ev.methods))
    return Summary(metrics, tables=tables)


LOCAL_SKILLS = TrialKind(NAME, PREFIX, local_jobs, run_trial, crashed_trial, summarise_local)


def json_runtime(bundle_dir: Path) -> dict:
    """The runtime parameters the bundle deploys (``runtime.json``)."""
    return json.loads((Path(bundle_dir) / "runtime.json").read_text(encoding="utf-8"))
