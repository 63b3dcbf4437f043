"""Mission success with and without recovery, under injected faults; run on demand.

    .venv/bin/python -m benchmarks.bench_recovery [--families ...] [--seeds 2]
        [--seed-base 900] [--nudge 0.08] [--out outputs/recovery.json]

Every mission is the expert oracle's (``OracleSkills``) on a fresh mission scene
(``prepare(family, seed)``, seeds ``seed_base ..``), run twice: by the paper's executor
(``full``) and with ``runtime.recovery`` (``full+recovery``), each under three injections
into the mission's first grasp:

* ``clean``: nothing injected;
* ``nudged``: the target slides ``--nudge`` m toward its support's centre 0.3 s before the
  oracle closes the gripper (as a failed grasp's push would leave it; its orientation kept),
  so the close misses;
* ``removed``: the target leaves the room at that moment.

The executor has no event hook, so the injection subclasses its ``AsyncEpisode`` for the
run (restored after).  It prints one line per mission (success, the retries and their
triggers, what ended it) and the success counts per injection and variant; everything also
goes to ``--out`` as JSON.
"""

# ruff: noqa: E402 (the imports follow the BLAS thread settings)
from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import contextlib
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.config.compose import load_config
from pipeline.runtime.settings import runtime_settings
from pipeline.scenegraph.mission import mission_executor as X
from pipeline.scenegraph.mission.oracle_skills import OracleSkills
from pipeline.scenegraph.mission.run import (
    MISSION_TEXT_STREAM,
    compose,
    mission_instruction,
    prepare,
    run_mission,
)
from pipeline.sim.faults import FAR_AWAY, removal

FAMILIES = ("water_plant", "store_rect_block", "discard_empty_bottle")
INJECTIONS = ("clean", "nudged", "removed")
VARIANTS = ("full", "full+recovery")


@contextlib.contextmanager
def injected(target: str, to):
    """The executor's episodes, the first of which moves ``target`` to ``to`` (None: clean)
    0.3 s before its plan's first close."""
    original, fired = X.AsyncEpisode, []

    class Injecting(original):
        def run(self):
            if to is not None and not fired:
                fired.append(True)
                close = next((e.time for e in self.source.plan.events if e.close), None)
                if close is not None:
                    r = self.runner
                    slide = removal(r.model, r.data, target, to, turn=False)
                    r.clock.schedule(self.t0 + close - 0.3, slide)
            return original.run(self)

    X.AsyncEpisode = Injecting
    try:
        yield
    finally:
        X.AsyncEpisode = original


def destination(layout, target: str, injection: str, nudge: float):
    """Where ``injection`` puts the target (None: nowhere)."""
    if injection == "clean":
        return None
    if injection == "removed":
        return FAR_AWAY
    asset = layout.asset(target)
    pos = np.asarray(asset.pose.pos, float)
    centre = np.asarray(layout.static_prim(asset.support).pose.pos, float)
    d = centre[:2] - pos[:2]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    return pos + nudge * np.array([d[0], d[1], 0.0])


def one(ms, plan, runtime, seed: int, variant: str, to) -> dict:
    target = ms.layout.target_id
    recovery = runtime.config.recovery if variant == "full+recovery" else None
    with injected(target, to):
        res = run_mission(ms, plan, runtime, OracleSkills(runtime), seed, recovery=recovery)
    return {
        "success": res.success,
        "milestones": res.milestones,
        "retries": res.retries(),
        "failure": list(res.failure) if res.failure else None,
        "duration": res.duration,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--families", nargs="+", default=list(FAMILIES))
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--seed-base", type=int, default=900)
    p.add_argument("--nudge", type=float, default=0.08)
    p.add_argument("--out", type=Path, default=Path("outputs/recovery.json"))
    args = p.parse_args(argv)
    runtime = runtime_settings(load_config([]).runtime)
    rows, wall = [], time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_recovery_") as tmp:
        for family in args.families:
            for seed in range(args.seed_base, args.seed_base + args.seeds):
                ms = prepare(family, seed, Path(tmp) / f"{family}_{seed}")
                rng = np.random.default_rng([seed, MISSION_TEXT_STREAM])
                plan = compose(ms, mission_instruction(ms.layout, rng))
                for injection in INJECTIONS:
                    to = destination(ms.layout, ms.layout.target_id, injection, args.nudge)
                    for variant in VARIANTS:
                        row = {"family": family, "seed": seed, "injection": injection}
                        row |= {"variant": variant, **one(ms, plan, runtime, seed, variant, to)}
                        rows.append(row)
                        tries = ", ".join(f"{r['trigger']}->{r['then']}" for r in row["retries"])
                        print(
                            f"{family:<22} {seed} {injection:<8} {variant:<14} "
                            f"{'success' if row['success'] else 'failure':<8} "
                            f"retries [{tries}] {row['failure'] or ''}",
                            flush=True,
                        )
    print("\nmission success (injection x variant)")
    print(f"  {'injection':<10}" + "".join(f"{v:>16}" for v in VARIANTS))
    for injection in INJECTIONS:
        cells = []
        for v in VARIANTS:
            sel = [r for r in rows if r["injection"] == injection and r["variant"] == v]
            cells.append(f"{sum(r['success'] for r in sel)}/{len(sel)}")
        print(f"  {injection:<10}" + "".join(f"{c:>16}" for c in cells))
    print(f"\n{len(rows)} missions in {time.perf_counter() - wall:.0f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
