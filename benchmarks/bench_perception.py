"""Perception benchmark: object estimates from the UAM's own views against the true boxes.

For every skill and seeds ``first .. first + N - 1``: compile the seeded layout, hold the
UAM at its initial state and run :func:`pipeline.perception.observe.observe` once with
the default depth noise (and once more with ``partial=False``).  Each estimate is judged
by the true box of its instance (:func:`pipeline.perception.truth.true_box`).  Prints per
skill the fraction of the layout's instances estimated (and estimated from views that
show them whole), the centre error (median, p90, max) of all estimates and of the
whole-view ones, the extent error (largest half-extent error per instance: median, p90,
max; the estimate's extent is the layout's known size along the world axes, so this is
that size against the rendered meshes, such as a cup's handle or a pot's foliage, and a
held object's tilt) and the wall milliseconds per observation (both cameras rendered,
noise, estimates).
Run with ``python -m benchmarks.bench_perception [--seeds 5] [--first 1000]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.perception.observe import HEIGHT, WIDTH, DepthNoise, DepthSegRenderer, observe
from pipeline.perception.truth import true_box
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.synthesis import build_scene


def _errors(compiled, data, ests) -> tuple[list[float], list[float]]:
    """(centre errors, largest half-extent errors) in metres, one per estimate."""
    centre, extent = [], []
    for e in ests:
        c, h = true_box(compiled.model, data, compiled.body_ids[e.instance])
        centre.append(float(np.linalg.norm(np.asarray(e.centre) - c)))
        extent.append(float(np.max(np.abs(np.asarray(e.half) - h))))
    return centre, extent


def run_seed(skill: str, seed: int, size: tuple[int, int], folder: Path) -> dict:
    """One layout observed once (and once with partial=False): counts, errors and timing."""
    layout = layout_for_seed(skill, seed)
    compiled = build_scene(layout, folder / f"{skill}_{seed}", offscreen=size)
    data = mujoco.MjData(compiled.model)
    compiled.reset(data)
    with DepthSegRenderer(compiled.model, *size) as renderer:
        observe(renderer, data, layout, 0.0, DepthNoise(), np.random.default_rng(0))  # warm-up
        start = time.perf_counter()
        ests = observe(renderer, data, layout, 0.0, DepthNoise(), np.random.default_rng(seed))
        elapsed = time.perf_counter() - start
        whole = observe(
            renderer, data, layout, 0.0, DepthNoise(), np.random.default_rng(seed), partial=False
        )
    centre, extent = _errors(compiled, data, ests)
    return {
        "instances": len(layout.assets),
        "seen": len(ests),
        "whole": len(whole),
        "centre": centre,
        "extent": extent,
        "centre_whole": _errors(compiled, data, whole)[0],
        "ms": elapsed * 1e3,
    }


def _stats(values: list[float]) -> str:
    """'median / p90 / max' in centimetres."""
    if not values:
        return f"{'-':>17}"
    v = np.asarray(values) * 100
    return f"{np.median(v):5.2f} {np.percentile(v, 90):5.2f} {v.max():5.2f}"


def _pooled(runs: list[dict], key: str) -> list[float]:
    return [x for r in runs for x in r[key]]


def _row(name: str, runs: list[dict]) -> str:
    total = sum(r["instances"] for r in runs)
    seen, whole = sum(r["seen"] for r in runs), sum(r["whole"] for r in runs)
    errors = (_stats(_pooled(runs, k)) for k in ("centre", "centre_whole", "extent"))
    return (
        f"{name:<16} {total:>5} {seen / total:>6.0%} {whole / total:>6.0%}  "
        + "  ".join(errors)
        + f"  {np.median([r['ms'] for r in runs]):6.1f}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per skill")
    parser.add_argument("--first", type=int, default=1000, help="first seed")
    parser.add_argument("--skills", nargs="+", default=list(C.SKILLS), choices=C.SKILLS)
    parser.add_argument("--width", type=int, default=WIDTH)
    parser.add_argument("--height", type=int, default=HEIGHT)
    args = parser.parse_args(argv)
    size = (args.width, args.height)
    seeds = range(args.first, args.first + args.seeds)
    print(f"{args.width}x{args.height}, {DepthNoise()}, seeds {seeds.start}..{seeds.stop - 1}")
    head = (
        f"{'skill':<16} {'inst':>5} {'seen':>6} {'whole':>6}  {'centre cm (all)':>17}  "
        f"{'centre cm (whole)':>17}  {'extent cm':>17}  {'ms/obs':>6}"
    )
    print(head)
    print(" " * 36 + f"  {'med':>5} {'p90':>5} {'max':>5}" * 3)
    print("-" * len(head))
    everything = []
    with tempfile.TemporaryDirectory(prefix="perception_bench_") as tmp:
        for skill in args.skills:
            runs = [run_seed(skill, seed, size, Path(tmp)) for seed in seeds]
            everything += runs
            print(_row(skill, runs), flush=True)
    print("-" * len(head))
    print(_row("all", everything))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
