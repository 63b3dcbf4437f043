"""The expert's whole-body clearance penalty, compiled against numpy; run on demand.

    .venv/bin/python -m benchmarks.bench_collision [--tasks ...] [--seeds 2] [--calls 40]

Plans each task's local skill on ``--seeds`` scenes with the whole-body expert
(kernels on) and records the first ``--calls`` evaluations of every
:class:`~pipeline.expert.obstacles.GroupedCollisionPenalty` (its sampled inputs, as the
optimiser gave them).  Then, in this one process, it times those evaluations again with
the kernels on (:mod:`pipeline.planning._sdf_jit`) and on the numpy path, checks that
both give the same cost and gradients, and prints the milliseconds per evaluation and
the ratio; and the planning seconds per episode, kernels on.
"""

# ruff: noqa: E402 (the imports follow the BLAS thread settings)
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as every stage process

import argparse
import time

import numpy as np

from pipeline.constants import SKILLS
from pipeline.expert.obstacles import GroupedCollisionPenalty
from pipeline.expert.wholebody import plan_skill
from pipeline.planning import jitswitch
from pipeline.scene.randomiser import layout_for_seed
from pipeline.tasks.goals import interaction_goal


def record(tasks, seeds, calls: int) -> tuple[list, float, int]:
    """(the recorded (penalty, samples), planning s per episode, episodes planned)."""
    seen, original = [], GroupedCollisionPenalty.evaluate

    def recording(self, samples):
        if len(seen) < calls * len(tasks) * len(seeds):
            seen.append((self, {k: [np.array(a) for a in v] for k, v in samples.items()}))
        return original(self, samples)

    GroupedCollisionPenalty.evaluate = recording
    try:
        t0, n = time.perf_counter(), 0
        for task in tasks:
            for seed in seeds:
                layout = layout_for_seed(task, seed)
                try:
                    plan_skill(layout, interaction_goal(layout))
                    n += 1
                except ValueError as exc:
                    print(f"  {task}/{seed}: not planned ({exc})")
        return seen, (time.perf_counter() - t0) / max(n, 1), n
    finally:
        GroupedCollisionPenalty.evaluate = original


def timed(seen, jit: bool, repeat: int) -> tuple[float, list]:
    """(ms per evaluation, the outputs) over the recorded evaluations."""
    with jitswitch.enabled(jit):
        outs = [pen.evaluate(s) for pen, s in seen]  # warm (compiles once)
        t0 = time.perf_counter()
        for _ in range(repeat):
            for pen, s in seen:
                pen.evaluate(s)
    return (time.perf_counter() - t0) * 1e3 / (repeat * len(seen)), outs


def same(a, b) -> float:
    """The largest relative difference between two evaluations' values and gradients."""
    worst = float(np.max(np.abs(a[0] - b[0])) / max(np.max(np.abs(b[0])), 1e-300))
    for name, by_order in b[1].items():
        for d, g in by_order.items():
            scale = max(float(np.max(np.abs(g))), 1e-300)
            worst = max(worst, float(np.max(np.abs(a[1][name][d] - g))) / scale)
    return worst


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=list(SKILLS), choices=SKILLS)
    parser.add_argument("--seeds", type=int, default=2, help="scenes per task (seeds 0..)")
    parser.add_argument("--calls", type=int, default=40, help="evaluations kept per episode")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    if not jitswitch.available():
        raise SystemExit("bench_collision: numba is not importable here")
    seen, plan_s, n = record(args.tasks, range(args.seeds), args.calls)
    ms_jit, fast = timed(seen, True, args.repeat)
    ms_np, ref = timed(seen, False, args.repeat)
    worst = max(same(a, b) for a, b in zip(fast, ref, strict=True))
    shapes = sorted({s["base"][0].shape[:2] for _, s in seen})
    print(f"{len(seen)} evaluations recorded from {n} plans (samples {shapes[0]}..{shapes[-1]})")
    print(f"numpy    {ms_np:8.3f} ms per evaluation")
    print(f"kernels  {ms_jit:8.3f} ms per evaluation   {ms_np / ms_jit:5.1f}x")
    print(f"largest relative difference {worst:.1e}")
    print(f"planning {plan_s:.2f} s per episode (kernels on)")
    return {"numpy_ms": ms_np, "kernel_ms": ms_jit, "worst": worst, "plan_s": plan_s}


if __name__ == "__main__":
    main()
