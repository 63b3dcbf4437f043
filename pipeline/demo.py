"""The foundation demo (``make demo``; outside the DVC pipeline).

Samples a task scene with the seeded randomiser, writes it as USD, compiles it
to MuJoCo and flies a scripted mission with the whole-body controller: a side
grasp of the target at the start site (grasp tasks), then a transfer through
the doorway of the partition to the other site carrying the object.  Base and
wrist images are rendered from one physics state at each milestone; a top-down
plot of the flight and ``summary.json`` (tracking error, collisions, grasp
predicate) are written beside them.

    uam-demo --out data/demo [demo.seed=7 demo.task=grasp_bottle ...]

(:mod:`pipeline.cli.demo`, also ``python -m pipeline.cli.demo``).  Settings: the ``demo``
and ``render`` groups of the typed configuration (``configs/``, :mod:`pipeline.config`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image

from pipeline.config import Config
from pipeline.infra.atomic import write_json, write_with
from pipeline.infra.progress import progress_bar
from pipeline.scene.checks import approach_base
from pipeline.scene.compiler import compile_stage
from pipeline.scene.environment import environment_from_static
from pipeline.scene.layout import SceneLayout
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.reach import GRASP_ARM
from pipeline.scene.stage import write_stage
from pipeline.sim.episode import scene_runner
from pipeline.sim.render import MultiViewRenderer
from pipeline.sim.scripted import Keyframe, ScriptedReference
from pipeline.tasks.skills import instruction

CRUISE_Z = 1.5
STOW_ARM = (0.3, 0.3, 0.0)


def doorway(layout: SceneLayout) -> tuple[float, float]:
    """(x, y) of the centre of the partition's doorway."""
    south, north = layout.static_prim("partition_south"), layout.static_prim("partition_north")
    y_lo = south.pose.pos[1] + south.half_size[1]
    y_hi = north.pose.pos[1] - north.half_size[1]
    return south.pose.pos[0], 0.5 * (y_lo + y_hi)


def _site_of(layout: SceneLayout) -> str:
    return layout.asset(layout.receptacle_id or layout.target_id).area


def _grasp_keys(layout: SceneLayout) -> list[tuple[str | None, Keyframe]]:
    """Side grasp of a resting target: standoff, approach, close, lift."""
    base = approach_base(layout)
    obj = np.asarray(layout.asset(layout.target_id).pose.pos[:2])
    u = obj - base[:2]
    u /= np.linalg.norm(u)
    yaw = math.atan2(u[1], u[0])
    stand = (*(base[:2] - 0.25 * u), base[2])
    lift = (base[0], base[1], base[2] + 0.15)
    return [
        (None, Keyframe(stand, yaw, GRASP_ARM, 0.0, dwell=0.8)),
        ("reach", Keyframe(tuple(base), yaw, GRASP_ARM, 0.0, dwell=0.6, max_acc=0.25)),
        (None, Keyframe(tuple(base), yaw, GRASP_ARM, 1.0, dwell=1.0)),
        ("lifted", Keyframe(lift, yaw, GRASP_ARM, 1.0, dwell=1.0, max_acc=0.25)),
    ]


def mission_keyframes(layout: SceneLayout) -> list[tuple[str | None, Keyframe]]:
    """(capture name or None, keyframe) pairs of the scripted mission."""
    u = layout.uam
    g0 = 1.0 if u.grip_closed else 0.0
    keys: list[tuple[str | None, Keyframe]] = [("start", Keyframe(u.pos, u.yaw, u.theta, g0, 1.0))]
    if layout.held_id is None:
        keys += _grasp_keys(layout)
    grip = keys[-1][1].grip_close
    arm = keys[-1][1].theta if grip > 0.5 else STOW_ARM
    env = environment_from_static(layout.static)
    here = _site_of(layout)
    there = "site_b" if here == "site_a" else "site_a"
    sign = 1.0 if there == "site_b" else -1.0
    dx, dy = doorway(layout)
    table = layout.static_prim(env.sites[there].table)
    a = env.sites[there].approach_yaw
    reach = table.half_size[1] + 0.8
    goal = (table.pose.pos[0] + reach * math.cos(a), table.pose.pos[1] + reach * math.sin(a))
    last = keys[-1][1].pos
    travel = 0.0 if sign > 0 else math.pi
    keys += [
        (None, Keyframe((last[0], last[1], CRUISE_Z), keys[-1][1].yaw, arm, grip)),
        (
            None,
            Keyframe((last[0], dy, CRUISE_Z), math.pi / 2, arm, grip),
        ),  # north, clear of the pillar
        (None, Keyframe((dx - sign * 0.9, dy, CRUISE_Z), travel, arm, grip)),
        ("doorway", Keyframe((dx, dy, CRUISE_Z), travel, arm, grip)),
        (None, Keyframe((dx + sign * 0.9, dy, CRUISE_Z), travel, arm, grip)),
        (None, Keyframe((goal[0], dy, CRUISE_Z), travel, arm, grip)),
        ("arrival", Keyframe((*goal, table.half_size[2] * 2 + 0.6), a + math.pi, arm, grip, 1.5)),
    ]
    yaws = np.unwrap([k.yaw for _, k in keys])
    return [
        (name, Keyframe(k.pos, float(y), k.theta, k.grip_close, k.dwell, k.max_acc))
        for (name, k), y in zip(keys, yaws, strict=True)
    ]


def capture_times(source: ScriptedReference, names: list[str | None]) -> dict[str, float]:
    """Time at the end of each named keyframe's dwell (where the UAM has settled)."""
    ends = [source.keyframes[0].dwell] + [
        t0 + d + k.dwell for (t0, d), k in zip(source.segments, source.keyframes[1:], strict=True)
    ]
    return {n: t - 0.05 for n, t in zip(names, ends, strict=True) if n}


def run_demo(cfg: Config, out: Path) -> dict:
    """Build, fly and render the demo of ``cfg.demo`` (images per ``cfg.render``) into ``out``.

    Returns the summary that is also written to ``out/summary.json``.
    """
    from pipeline.demo_report import plot_flight, tracking_summary  # lazy: loads matplotlib

    out.mkdir(parents=True, exist_ok=True)
    layout = layout_for_seed(cfg.demo.task, cfg.demo.seed)
    stage_path = write_stage(layout, out / "scene")
    w, h = cfg.render.width, cfg.render.height
    scene = compile_stage(stage_path, offscreen=(w, h))
    runner = scene_runner(scene)
    keys = mission_keyframes(layout)
    source = ScriptedReference([k for _, k in keys], max_speed=cfg.demo.cruise_speed)
    images: dict[str, dict[str, np.ndarray]] = {}
    with MultiViewRenderer(scene.model, w, h, cfg.render.preset) as renderer:
        for name, t in capture_times(source, [n for n, _ in keys]).items():
            runner.clock.schedule(
                t, lambda _now, n=name: images.__setitem__(n, renderer.render(runner.data))
            )
        with progress_bar(round(source.duration + 0.5, 1), "demo flight", unit="sim s") as bar:
            result = runner.run(source, source.duration + 0.5, progress=lambda t: bar.update(0.5))
    files = []
    for name, pair in images.items():
        for cam, img in pair.items():
            path = out / f"{name}_{cam}.png"
            write_with(path, lambda p, img=img: Image.fromarray(img).save(p, format="PNG"))
            files.append(path.name)
    write_with(out / "flight.png", lambda p: plot_flight(layout, scene, runner, images, p))
    summary = {
        "task": layout.task,
        "seed": layout.seed,
        "instruction": instruction(layout, np.random.default_rng(layout.seed)),
        "scene": str(stage_path.relative_to(out)),
        "duration_s": round(result.duration, 3),
        "collision": result.collision,
        "collision_pair": result.collision_pair,
        "predicate_success": bool(runner.predicate.success),
        "predicate_reason": result.reason,
        **tracking_summary(scene, runner),
        "images": sorted(files),
    }
    write_json(out / "summary.json", summary)
    return summary
