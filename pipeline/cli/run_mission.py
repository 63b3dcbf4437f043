"""``uam-run-mission``: run one cross-site mission in MuJoCo through the Scene Graph executor.

    uam-run-mission --mission water_then_discard --seed 0 [--ablation -G|-R|-H] [--recovery] \\
        [--source oracle|policy --bundle models/bundle.tar] [--method mpar] \\
        [--condition C0] [--composer rules|fixed] [--out outputs/run_mission]

The mission scene of ``(--mission, --seed)`` is prepared, its instruction drawn (or
``--instruction``), composed into a plan and executed with the expert oracle or the
bundle's trained policy for the local skills
(:func:`pipeline.scenegraph.mission.standalone_mission.run_standalone_mission`).  The runtime
settings come from the bundle's ``runtime.json`` or, without a bundle, the config composed
here.  Writes ``result.json``, ``scene_graph.json``, ``plan.json`` and ``mission.png`` to
``--out``.
Exit status 0 on mission success, 1 on failure, 2 on bad input.
``python -m pipeline.cli.run_mission`` is the same command.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from pipeline import constants as C
from pipeline.cli import fail
from pipeline.config import load_config
from pipeline.eval.mission_plot import plot_mission
from pipeline.scenegraph.language.composer import CompositionError
from pipeline.scenegraph.mission.standalone_mission import run_standalone_mission

PROG = "uam-run-mission"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run one cross-site mission.")
    p.add_argument("--mission", required=True, choices=C.MISSIONS)
    p.add_argument("--seed", type=int, default=0, help="mission scene seed (default 0)")
    p.add_argument("--ablation", default=None, choices=("-G", "-R", "-H"))
    p.add_argument(
        "--recovery",
        action="store_true",
        help="re-observe, re-ground and retry a skill after a detected failure (runtime.recovery)",
    )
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
    """Run the mission and print its outcome; 0 on success, 1 on failure, 2 on bad input."""
    args = parser().parse_args(argv)
    from pipeline.runtime.bundle.core import BundleError, load_bundle  # lazy: loads mujoco

    if args.source == "policy" and not args.bundle:
        return fail(PROG, "--source policy needs --bundle")
    try:
        bundle = load_bundle(args.bundle) if args.bundle else None
    except (BundleError, FileNotFoundError) as exc:
        return fail(PROG, exc)
    out = Path(args.out)
    try:
        run = run_standalone_mission(
            args.mission,
            args.seed,
            out,
            bundle,
            runtime=None if bundle is not None else load_config([]).runtime,
            source=args.source,
            method=args.method,
            condition=args.condition,
            composer=args.composer,
            instruction=args.instruction,
            timeout=args.timeout,
            ablation=args.ablation,
            recovery=args.recovery,
        )
    except CompositionError as exc:
        return fail(PROG, exc)
    finally:
        if bundle is not None:
            bundle.close()
    res = run.result
    plot_mission(run.graph, res.to_json(), out / "mission.png")
    counts = ", ".join(f"{k} {a}/{n}" for k, (a, n) in res.counts().items() if n)
    verdict = "success" if res.success else f"failure at {res.failure[0]}: {res.failure[1]}"
    print(
        f"{args.mission}/{args.seed} {args.ablation or 'full'}{' + recovery' * args.recovery} "
        f"({run.instruction!r}): {verdict}; "
        f"{counts}; {res.duration:.1f} s simulated, {res.wall_s:.1f} s wall -> {out}"
    )
    return 0 if res.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
