"""A compiled task scene for the benchmarks (the same seed every run), and the expert's plans."""

from __future__ import annotations

import tempfile
from pathlib import Path

from pipeline.expert.wholebody import plan_skill
from pipeline.scene.compiler import CompiledScene, compile_stage
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.stage import write_stage
from pipeline.tasks.goals import interaction_goal


def bench_scene(task: str = "grasp_bottle", seed: int = 7, offscreen=(224, 224)) -> CompiledScene:
    out = Path(tempfile.mkdtemp(prefix="bench_scene_")) / "scene"
    return compile_stage(write_stage(layout_for_seed(task, seed), out), offscreen=offscreen)


def planned(task: str, seed: int):
    """(layout, the expert's plan or None, why there is none or None) of ``task``/``seed``."""
    layout = layout_for_seed(task, seed)
    try:
        plan = plan_skill(layout, interaction_goal(layout))
    except ValueError as exc:
        return layout, None, f"planning failed: {exc}"
    return layout, plan, None if plan.feasible else "plan infeasible"
