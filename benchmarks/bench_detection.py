"""Onboard failure detection against the success predicates: a confusion table; run on demand.

    .venv/bin/python -m benchmarks.bench_detection [--tasks ...] [--seeds 1]
        [--seed-base 900] [--method mpar] [--condition C0] [--preset default]
        [--out outputs/detection_confusion.json]

Every episode is the expert oracle's local skill
(:func:`~pipeline.runtime.episode.local.local_episode` with
:func:`~pipeline.runtime.episode.local.oracle_source`, timed out 4 s after the plan) on the
scene of ``layout_for_seed(task, seed)``, seeds ``seed_base ..`` (fresh scenes, not the
tests'), watched by the default failure monitor (:mod:`pipeline.runtime.episode.detectors`).
Per scene it runs

* ``clean``: nothing injected;
* ``moved`` (a grasp skill): the target removed (:func:`pipeline.sim.faults.removal`)
  ``--lead`` s before the plan's close, so the gripper closes on nothing;
* ``removed`` (a skill that starts holding): the held object removed half way to the plan's
  release (or its end), while it is held.

It prints one line per episode (the predicate's verdict, every detection with its time) and
the confusion tables of the first detected failure (its kind, or ``none``) against the
predicate's verdict (the episode's success: the predicate held, no collision, no warning),
overall and per injection.  Everything also goes to ``--out`` as JSON.
"""

# ruff: noqa: E402 (the imports follow the BLAS thread settings)
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy: L-BFGS-B is ~10x slower with 2 on 2 cores

import argparse
import json
import tempfile
import time
from pathlib import Path

from benchmarks._scene import planned
from pipeline.config.compose import load_config
from pipeline.constants import SKILLS
from pipeline.eval.mission_tables import DETECTIONS as ROWS
from pipeline.eval.mission_tables import VERDICTS, confusion
from pipeline.runtime.episode.latency import CONDITIONS
from pipeline.runtime.episode.local import local_episode, oracle_source
from pipeline.runtime.episode.loop import EpisodeSettings
from pipeline.runtime.settings import METHODS, runtime_settings
from pipeline.sim.faults import removal
from pipeline.sim.synthesis import build_scene

SLACK = 4.0  # s past the plan, as oracle_episode's default


def injections(layout, plan, lead: float) -> dict[str, tuple[str, float] | None]:
    """Injection name -> (object removed, when) for this scene (``clean``: none)."""
    out: dict[str, tuple[str, float] | None] = {"clean": None}
    closes = [e.time for e in plan.events if e.close]
    if layout.held_id is None and closes:
        out["moved"] = (layout.target_id, max(closes[0] - lead, 0.0))
    if layout.held_id is not None:
        opens = [e.time for e in plan.events if not e.close]
        out["removed"] = (layout.held_id, 0.5 * (opens[0] if opens else plan.duration))
    return out


def run_one(scene, plan, fault, args, settings, seed: int) -> dict:
    """One oracle episode with ``fault`` (None or (object, time)) injected."""
    ep = local_episode(
        scene,
        oracle_source(plan, settings, seed),
        args.method,
        args.condition,
        settings,
        seed,
        episode=EpisodeSettings(timeout=plan.duration + SLACK),
    )
    fired: list[float] = []
    if fault is not None:
        r = ep.runner
        ep.runner.clock.schedule(fault[1], removal(r.model, r.data, fault[0], log=fired))
    out = ep.run()
    dets = sorted(out.detections, key=lambda d: d.t)
    return {
        "verdict": "success" if out.success else "failure",
        "reason": out.result.reason if not out.success else "success",
        "injected_at": fired[0] if fired else None,
        "first": dets[0].kind if dets else "none",
        "detections": [d.to_json() for d in dets],
    }


def _tries(rows: list[dict]) -> list[tuple[str, bool]]:
    return [(r["first"], r["verdict"] == "success") for r in rows]


def print_table(title: str, table: dict[str, dict[str, int]]) -> None:
    print(f"\n{title}")
    print(f"  {'first detection':<18}" + "".join(f"{v:>9}" for v in VERDICTS) + f"{'total':>8}")
    for k in ROWS:
        row = table[k]
        print(f"  {k:<18}" + "".join(f"{row[v]:>9}" for v in VERDICTS) + f"{sum(row.values()):>8}")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(SKILLS), choices=SKILLS)
    parser.add_argument("--seeds", type=int, default=1, help="scenes per task")
    parser.add_argument("--seed-base", type=int, default=900, help="the first scene seed")
    parser.add_argument("--method", default="mpar", choices=METHODS)
    parser.add_argument("--condition", default="C0", choices=CONDITIONS)
    parser.add_argument("--preset", default="default")
    parser.add_argument("--lead", type=float, default=0.3, help="s before the close: 'moved'")
    parser.add_argument("--out", type=Path, default=Path("outputs/detection_confusion.json"))
    args = parser.parse_args(argv)
    settings = runtime_settings(load_config([f"preset={args.preset}"]).runtime)
    rows, skipped, wall = [], [], time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="detection_confusion_") as tmp:
        for task in args.tasks:
            for seed in range(args.seed_base, args.seed_base + args.seeds):
                layout, plan, why = planned(task, seed)
                if why is not None:
                    skipped.append({"task": task, "seed": seed, "reason": why})
                    print(f"skipped {task} seed {seed}: {why}")
                    continue
                scene = build_scene(layout, Path(tmp) / f"{task}_{seed}")
                for name, fault in injections(layout, plan, args.lead).items():
                    row = {"task": task, "seed": seed, "injection": name}
                    row.update(run_one(scene, plan, fault, args, settings, seed))
                    rows.append(row)
                    kinds = ", ".join(f"{d['kind']}@{d['t']:.2f}s" for d in row["detections"])
                    at = f" at {row['injected_at']:.2f}s" if row["injected_at"] is not None else ""
                    print(
                        f"{task:<17} seed {seed} {name + at:<16} {row['verdict']:<8} "
                        f"detected: {kinds or 'none'}"
                    )
    wall = time.perf_counter() - wall
    print(
        f"\npreset {args.preset}, {args.method} under {args.condition}: {len(rows)} episodes "
        f"on {len({(r['task'], r['seed']) for r in rows})} scenes in {wall:.0f} s"
    )
    overall = confusion(_tries(rows))
    print_table("first detected failure x predicate verdict (all episodes)", overall)
    by_injection = {}
    for name in ("clean", "moved", "removed"):
        some = [r for r in rows if r["injection"] == name]
        if some:
            by_injection[name] = confusion(_tries(some))
            print_table(f"injection '{name}' ({len(some)} episodes)", by_injection[name])
    report = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "episodes": rows,
        "skipped": skipped,
        "confusion": overall,
        "by_injection": by_injection,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1, allow_nan=False))
    print(f"\nwrote {args.out}")
    return report


if __name__ == "__main__":
    main()
