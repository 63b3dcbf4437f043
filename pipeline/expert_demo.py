"""Plan and execute one expert episode of every local skill, with image strips (issue 3).

For each skill: sample the seeded layout, plan it with the whole-body
expert (:func:`pipeline.expert.wholebody.plan_skill`), execute it in
MuJoCo (:func:`pipeline.sim.expert.execute_plan`) and render the base and
wrist cameras at about six moments (the start and the ends of the main
phases), written as one PNG strip per skill (top row base, bottom row
wrist) plus ``summary.json`` (kept or the rejection reason, planning and
execution wall time, simulated time, phases): :func:`run_expert_demo`.

    uam-expert-demo --out data/expert_demo [--seed 0] [--skills grasp_bottle ...]

(:mod:`pipeline.cli.expert_demo`, also ``python -m pipeline.cli.expert_demo``).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from pipeline import constants as C
from pipeline.infra.atomic import write_text
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.expert import classify, execute_plan
from pipeline.sim.render import MultiViewRenderer
from pipeline.sim.synthesis import EpisodeRecord, build_scene, plan_for

N_FRAMES = 6


def frame_times(plan, n: int = N_FRAMES) -> list[float]:
    """The start, the end of each main phase, then midpoints of the longest phases, up to ``n``."""
    ends = [p.t0 + p.duration - 0.05 for p in plan.phases if p.name != "settle"]
    times = sorted({0.05, *ends})
    by_length = sorted(plan.phases, key=lambda p: -p.duration)
    for p in by_length:
        if len(times) >= n:
            break
        times.append(p.t0 + 0.5 * p.duration)
    return sorted(times)[:n]


def strip(captures: list[tuple[float, dict]], labels: list[str]) -> Image.Image:
    """One image: base frames on top, wrist frames below, a label on each column."""
    base = [c[1][C.CAMERA_BASE] for c in captures]
    wrist = [c[1][C.CAMERA_WRIST] for c in captures]
    img = Image.fromarray(np.vstack([np.hstack(base), np.hstack(wrist)]))
    draw = ImageDraw.Draw(img)
    w = base[0].shape[1]
    for i, text in enumerate(labels):
        draw.rectangle([i * w, 0, i * w + 7 * len(text) + 6, 14], fill=(0, 0, 0))
        draw.text((i * w + 3, 1), text, fill=(255, 255, 255))
    return img


def _atomic_save(img: Image.Image, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    try:
        img.save(tmp, format="PNG")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def demo_skill(skill: str, seed: int, out: Path, size: int) -> dict:
    """Plan, execute and render one episode of ``skill``; returns its summary entry."""
    layout = layout_for_seed(skill, seed)
    plan, error, t_plan = plan_for(layout, DEFAULT_PARAMS, None)
    if error is not None:
        outcome = classify(planning_error=error)
        rec = EpisodeRecord(skill, seed, outcome, t_plan, 0.0, 0.0)
        return {**rec.meta(), **rec.timing(), "strip": None}
    scene = build_scene(layout, out / "scenes" / f"{skill}_{seed}", offscreen=(size, size))
    with MultiViewRenderer(scene.model, size, size, "fast") as renderer:
        t0 = time.perf_counter()
        rollout = execute_plan(
            scene, plan, capture=renderer.render, capture_times=frame_times(plan)
        )
        t_exec = time.perf_counter() - t0
    res = rollout.result
    record = EpisodeRecord(
        skill, seed, rollout.outcome, t_plan, t_exec, res.duration, res.success_time
    )
    labels = [f"{plan.phase_at(t).name} {t:.1f}s" for t, _ in rollout.captures]
    path = out / f"{skill}_seed{seed}_strip.png"
    _atomic_save(strip(rollout.captures, labels), path)
    phases = [[p.name, round(p.t0, 3), round(p.duration, 3)] for p in plan.phases]
    extra = {"plan_duration": round(plan.duration, 3), "phases": phases, "frames": labels}
    return {**record.meta(), **record.timing(), **extra, "strip": path.name}


def run_expert_demo(
    out: Path,
    seed: int = 0,
    skills: Sequence[str] = C.SKILLS,
    size: int = 224,
    on_skill: Callable[[str, dict], None] | None = None,
) -> dict:
    """One episode of each of ``skills`` on the scenes of ``seed`` into ``out``, cameras of
    ``size`` pixels (:func:`demo_skill`), and ``out/summary.json``; returns the summary.

    ``on_skill(skill, entry)`` is called after each skill with its summary entry.
    """
    out.mkdir(parents=True, exist_ok=True)
    summary = {"seed": seed, "skills": {}}
    for skill in skills:
        entry = demo_skill(skill, seed, out, size)
        summary["skills"][skill] = entry
        if on_skill is not None:
            on_skill(skill, entry)
    write_text(out / "summary.json", json.dumps(summary, indent=2))
    return summary
