"""``uam-run-mission``: run one cross-site mission in MuJoCo through the Scene Graph executor.

    uam-run-mission --mission water_then_discard --seed 0 [--ablation -G|-R|-H] \\
        [--source oracle|policy --bundle models/bundle.tar] [--method mpar] \\
        [--condition C0] [--composer rules|fixed] [--out outputs/run_mission]

The mission scene of ``(--mission, --seed)`` is prepared, its instruction drawn (or
``--instruction``), composed into a plan and executed with the expert oracle or the
bundle's trained policy for the local skills, all by :mod:`.mission`.  The runtime
settings come from the bundle's ``runtime.json`` or, without a bundle, the config.  Writes
``result.json`` (:meth:`~.outcome.MissionResult.to_json`), ``scene_graph.json``,
``plan.json`` and ``mission.png`` (:func:`~.mission.write_mission_outputs`).
Exit status 0 on mission success, 1 on failure, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline import constants as C
from pipeline.scenegraph.mission import (
    MISSION_TEXT_STREAM,
    PolicySkills,
    compose,
    mission_instruction,
    mission_runtime,
    prepare,
    run_mission,
    write_mission_outputs,
)

PROG = "uam-run-mission"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run one cross-site mission.")
    p.add_argument("--mission", required=True, choices=C.MISSIONS)
    p.add_argument("--seed", type=int, default=0, help="mission scene seed (default 0)")
    p.add_argument("--ablation", default=None, choices=("-G", "-R", "-H"))
    p.add_argument("--source", default="oracle", choices=("oracle", "policy"))
    p.add_argument("--bundle", default=None, help="runtime bundle (needed for --source policy)")
    p.add_argument("--method", default=None, choices=("mpar", "nominal_time", "rtc_direct"))
    p.add_argument("--condition", default="C0", choices=("C0", "C1", "C2", "C3"))
    p.add_argument("--composer", default="rules", choices=("rules", "fixed"))
    p.add_argument("--instruction", default=None, help="mission text (default: drawn)")
    p.add_argument("--timeout", type=float, default=40.0, help="policy: simulated s per skill")
    p.add_argument("--out", default="outputs/run_mission")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from pipeline.runtime.bundle import BundleError, load_bundle
    from pipeline.scenegraph.composer import CompositionError
    from pipeline.scenegraph.executor import OracleSkills

    if args.source == "policy" and not args.bundle:
        print(f"{PROG}: error: --source policy needs --bundle", file=sys.stderr)
        return 2
    try:
        bundle = load_bundle(args.bundle) if args.bundle else None
    except (BundleError, FileNotFoundError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runtime = mission_runtime(bundle)
    method = args.method or runtime.realization
    client = renderer = None
    try:
        if args.source == "policy":
            from pipeline.runtime.skill import policy_client
            from pipeline.sim.render import MultiViewRenderer

            client = policy_client(bundle, seed=args.seed)
            h, w = client.metadata["image_size"]
            ms = prepare(args.mission, args.seed, out, offscreen=(w, h))
            renderer = MultiViewRenderer(ms.scene.model, w, h, "fast")
            skills = PolicySkills(client, renderer, args.seed, args.timeout)
        else:
            ms = prepare(args.mission, args.seed, out)
            skills = OracleSkills(runtime)
        text = args.instruction or mission_instruction(
            ms.layout, np.random.default_rng([args.seed, MISSION_TEXT_STREAM])
        )
        try:
            plan = compose(ms, text, args.composer)
        except CompositionError as exc:
            print(f"{PROG}: error: cannot compose {text!r}: {exc}", file=sys.stderr)
            return 2
        res = run_mission(ms, plan, runtime, skills, args.seed, ablation=args.ablation,
                          method=method, condition=args.condition)  # fmt: skip
    finally:
        if renderer is not None:
            renderer.close()
        if client is not None:
            client.close()
        if bundle is not None:
            bundle.close()
    write_mission_outputs(out, ms, plan, res)
    counts = ", ".join(f"{k} {a}/{n}" for k, (a, n) in res.counts().items() if n)
    verdict = "success" if res.success else f"failure at {res.failure[0]}: {res.failure[1]}"
    print(
        f"{args.mission}/{args.seed} {args.ablation or 'full'} ({text!r}): {verdict}; "
        f"{counts}; {res.duration:.1f} s simulated, {res.wall_s:.1f} s wall -> {out}"
    )
    return 0 if res.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
