"""Cross-site mission trials (paper, Sec. VII-A/D; Tables I and IV) as cached shards.

One trial is (mission scene, variant): the missions stage's USD scene is
compiled, its Scene Graph is the one the runtime bundle carries (what a
deployed robot would have), the instruction is drawn from the family's
phrasings (seeded by the scene) and composed by the rule composer, and the
:class:`~pipeline.scenegraph.mission.mission_executor.MissionExecutor` runs it with the
variant's switch (``full``, ``-G``, ``-R``, ``-H``) and the local skills from
the bundle's trained policy (cameras rendered per observation) or the expert
oracle.  The full system runs on every scene (Table I); the ablations on the
first ``ablation_per_family`` scenes of each ablation family (Table IV), with
the same scenes, instructions and seeds (paired).  Trials are shards keyed by
their inputs, the bundle's manifest hash and the code; a crashed or timed-out
trial is a failure with its reason.  Mission success is decided from
simulator state by the milestone predicates in order (:mod:`pipeline.scenegraph.mission.outcome`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.eval.local_skills import _policy
from pipeline.eval.mission_plot import plot_mission
from pipeline.eval.mission_report import detection_markdown, mission_section, recovery_markdown
from pipeline.eval.mission_tables import (
    FULL_VARIANTS,
    RECOVERY,
    ablation_table,
    cross_site_table,
    detection_rates,
    detection_table,
    mission_failures,
    recovery_table,
)
from pipeline.eval.monolithic import NAME as BASELINE
from pipeline.eval.threads import single_threaded
from pipeline.eval.trial_kind import EvalRun, Summary, TrialKind, Trials
from pipeline.eval.video import render_video
from pipeline.infra.atomic import write_json
from pipeline.infra.shards import TIMING, ShardJob, code_fingerprint, crash_entry, shard_hash
from pipeline.runtime import RUNTIME_CODE
from pipeline.runtime.serving.client import InProcessClient
from pipeline.runtime.settings import runtime_settings
from pipeline.scenegraph.graph.codec import load
from pipeline.scenegraph.language.composer import RuleComposer
from pipeline.scenegraph.mission.run import (
    MISSION_TEXT_STREAM,
    PolicySkills,
    mission_instruction,
)

NAME = "missions"  # the trial kind (:data:`MISSIONS`)
PREFIX = "missions/"  # its shard keys: missions/<family>/<seed>/<variant>
MISSION_FILE = "mission.json"
PLOT_FILE = "mission.png"
VIDEO_FILE = "mission.mp4"  # the first full-system trial of each family
MISSION_TRIAL_CODE = (
    "pipeline/scenegraph",
    "pipeline/perception",  # the recovery's re-observation
    "pipeline/eval/missions.py",
    *RUNTIME_CODE,
)


def mission_key(mission: str, seed: int, variant: str) -> str:
    return f"{PREFIX}{mission}/{seed}/{variant}"


def mission_jobs(
    entries: Sequence[Mapping],
    missions_root: Path,
    root: Path,
    cfg,
    *,
    runtime: Mapping,
    bundle: str | None,
    bundle_sha: str | None,
) -> list[ShardJob]:
    """One shard per (scene, variant) of the ``eval.missions`` config ``cfg`` (module doc)."""
    if cfg.source == "policy" and not bundle:
        raise ValueError("eval.missions.source 'policy' needs the runtime bundle")
    fingerprint = code_fingerprint(MISSION_TRIAL_CODE)
    jobs, taken = [], {}
    for e in entries:
        n = taken.get(e["mission"], 0)
        taken[e["mission"]] = n + 1
        ablate = e["mission"] in cfg.ablation_families and n < cfg.ablation_per_family
        video = n == 0  # one rollout video per family, of the full system
        for variant in cfg.variants:
            if variant not in FULL_VARIANTS and not ablate:
                continue
            inputs = {
                "mission": e["mission"],
                "seed": int(e["seed"]),
                "variant": variant,
                "stage": str(Path(missions_root) / e["stage"]),
                "graph": e["graph"],
                "expected": dict(e["expected"]),
                "source": cfg.source,
                "method": cfg.method,
                "condition": cfg.condition,
                "skill_timeout": float(cfg.skill_timeout),
                "runtime": dict(runtime),
                "bundle": bundle,
                "bundle_sha": bundle_sha,
                "video": video and variant == "full",
            }
            digest = shard_hash(inputs, fingerprint, ignore=("bundle", "stage"))
            key = mission_key(e["mission"], e["seed"], variant)
            jobs.append(ShardJob(str(root), key, digest, inputs, run_mission_trial))
    return jobs


def run_mission_trial(folder: Path, inputs: Mapping) -> dict:
    """One mission trial into ``folder`` (``mission.json``, ``mission.png``); its summary."""
    return single_threaded(_run, folder, inputs)


def _graph(inputs: Mapping):
    """The Scene Graph the bundle carries for this scene (the missions stage's without one)."""
    name = Path(inputs["graph"]).name
    if inputs["bundle"]:
        from pipeline.runtime.bundle.core import load_bundle  # lazy: loads mujoco

        with load_bundle(inputs["bundle"]) as b:
            carried = {p.name: p for p in b.scene_graph_paths}
            if name not in carried:
                have = sorted(carried)
                raise ValueError(f"the bundle carries no scene graph {name} (has {have})")
            return load(carried[name])
    return load(Path(inputs["stage"]).parents[2] / inputs["graph"])


def _run(folder: Path, inputs: Mapping) -> dict:
    from pipeline.scene.compiler import compile_stage  # lazy: loads mujoco, pxr, trimesh
    from pipeline.scenegraph.mission.mission_executor import (  # lazy: loads mujoco, pxr, trimesh
        ExecutorSettings,
        MissionExecutor,
    )
    from pipeline.scenegraph.mission.oracle_skills import OracleSkills  # lazy: as above
    from pipeline.sim.render import MultiViewRenderer  # lazy: loads mujoco

    seed, variant = int(inputs["seed"]), inputs["variant"]
    runtime = runtime_settings(inputs["runtime"])
    graph = _graph(inputs)
    renderer = None
    if inputs["source"] == "policy":
        inference = _policy(inputs["bundle"], inputs["bundle_sha"])
        h, w = inference.metadata["image_size"]
        scene = compile_stage(inputs["stage"], offscreen=(w, h))
        renderer = MultiViewRenderer(scene.model, w, h, "fast")
        skills = PolicySkills(InProcessClient(inference), renderer, seed, inputs["skill_timeout"])
    else:
        scene = compile_stage(inputs["stage"])
        skills = OracleSkills(runtime)
    try:
        text = mission_instruction(scene.layout, np.random.default_rng([seed, MISSION_TEXT_STREAM]))
        plan = RuleComposer().compose(text, graph)
        settings = ExecutorSettings(
            ablation=None if variant in FULL_VARIANTS else variant,
            method=inputs["method"],
            condition=inputs["condition"],
            recovery=runtime.config.recovery if variant == RECOVERY else None,
        )
        res = MissionExecutor(scene, graph, runtime, skills, settings).run(
            plan, seed, inputs["expected"]
        )
    finally:
        if renderer is not None:
            renderer.close()
    record = res.to_json()
    wall = record.pop("wall_s", None)  # wall clock: the trial's timing, not its bytes
    record.update(variant=variant, source=inputs["source"])
    write_json(folder / MISSION_FILE, record)
    plot_mission(graph, record, folder / PLOT_FILE)
    if inputs.get("video") and len(res.trace["t"]) >= 2:
        render_video(inputs["stage"], res.trace["t"], res.trace["qpos"], folder / VIDEO_FILE)
    return {**mission_summary(record), TIMING: {"wall_s": wall}}


def mission_summary(record: Mapping) -> dict:
    """The index entry of a mission trial (no path, routes or per-chunk records)."""
    keys = (
        "mission",
        "seed",
        "variant",
        "source",
        "success",
        "interface_success",
        "failure",
        "collision",
        "nav_collision",
        "payload_loss",
        "terminated",
        "duration",
        "milestones",
        "expected_milestones",
        "counts",
        "instruction",
        "retries",
    )
    return {**{k: record.get(k) for k in keys}, "local_tries": local_tries(record)}


def local_tries(record: Mapping) -> list[dict]:
    """Every local-skill try of a mission record: its plan step, attempt, whether it
    succeeded and the failure monitor's first detection (None: nothing detected)."""
    out = []
    for r in record.get("records") or []:
        if r["stage"] != "local":
            continue
        first = min(r.get("detections") or [], key=lambda d: d["t"], default=None)
        out.append(
            {
                "step": r["step"],
                "attempt": (r.get("details") or {}).get("attempt", 1),
                "ok": bool(r["ok"]),
                "first": first["kind"] if first else None,
            }
        )
    return out


def crashed_mission(job: ShardJob, reason: str) -> dict:
    """The index entry of a trial that crashed or timed out: a failure with its reason."""
    return crash_entry(
        job,
        ("mission", "seed", "variant", "source"),
        success=False,
        interface_success=False,
        failure=["crash", reason],
        collision=False,
        nav_collision=False,
        payload_loss=False,
        terminated=f"crashed: {reason}",
        counts={},
        milestones=[],
        expected_milestones=None,
    )


def _jobs(run: EvalRun) -> list[ShardJob]:
    """The mission trials of one evaluation: none without the missions stage's scenes."""
    if run.missions_root is None:
        return []
    return mission_jobs(
        run.missions,
        run.missions_root,
        run.root,
        run.ev.missions,
        runtime=run.runtime,
        bundle=run.bundle,
        bundle_sha=run.bundle_sha,
    )


# the figures of the ablation table (Table IV) per variant: mission_<stage>_<variant>
ABLATION_FIGURES = (
    "grounding",
    "transfer",
    "handoff",
    "local",
    "interface",
    "mission",
    "nav_collision",
)


def summarise_missions(run: EvalRun, trials: Trials, timings: Mapping[str, dict]) -> Summary:
    """Tables I (beside the monolithic baseline's trials) and IV, their figures and the
    report's mission section (its plots drawn into the report's folder)."""
    missions, mcfg = trials[NAME], run.ev.missions
    if not missions:
        return Summary()
    families = list(dict.fromkeys(e["mission"] for e in run.missions))
    abl_fams = [f for f in families if f in mcfg.ablation_families]
    cross = cross_site_table(missions, families, trials.get(BASELINE, ()))
    variants = list(mcfg.variants)
    ablation = ablation_table(missions, abl_fams, variants) if len(variants) > 1 else None
    failures = mission_failures(missions)
    recovery = recovery_table(missions) if RECOVERY in variants else None
    lines = mission_section(
        run.report_dir, missions, run.root, cross, ablation, failures, families, abl_fams
    )
    lines += recovery_markdown(recovery) if recovery else []
    detections = detection_table(missions)
    lines += detection_markdown(detections)
    ours = cross["overall"]["ours"]
    metrics = {
        "n_missions": len(missions),
        "mission_success_full": round(ours.rate, 4),
        "mission_successes_full": ours.successes,
    }
    if recovery:
        metrics["mission_success_recovery"] = round(recovery["success"].rate, 4)
        metrics["mission_retries_recovery"] = recovery["retries"]
    metrics.update(detection_rates(detections))
    for v, row in (ablation or {}).items():
        for key in ABLATION_FIGURES:
            k, n = row[key]
            name = v.strip("-").replace("+", "_")  # MLflow's metric names: no '+'
            metrics[f"mission_{key}_{name}"] = round(k / n, 4) if n else None
    return Summary(metrics, lines=tuple(lines))


MISSIONS = TrialKind(NAME, PREFIX, _jobs, run_mission_trial, crashed_mission, summarise_missions)
