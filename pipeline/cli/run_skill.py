"""``uam-run-skill``: run one local skill in MuJoCo from a verified runtime bundle.

    uam-run-skill --bundle models/bundle.tar --task grasp_rect_block --seed 0 \\
        [--method mpar|nominal_time|rtc_direct] [--condition C0|C1|C2|C3] \\
        [--source policy|oracle] [--server HOST:PORT] [--lerobot-policy PATH] \\
        [--out outputs/run_skill]

The bundle is loaded and checked first (:func:`pipeline.runtime.bundle.core.load_bundle`);
its ``runtime.json`` gives the realization, limits and latency settings.  A
scene of ``--task`` is drawn from ``--seed`` (the scenes stage's randomiser),
compiled with cameras at the policy's image size, and the episode runs on the
simulated clock (:mod:`pipeline.runtime.episode.loop`) with the bundle's policy in
process, a stock LeRobot checkpoint in process (``--lerobot-policy``, a
``pretrained_model`` folder of lerobot-train: :mod:`pipeline.runtime.serving.lerobot_stock`),
a policy server at ``--server``, or the expert oracle
(:func:`pipeline.runtime.episode.skill.run_skill`).
Writes ``result.json`` (outcome, metrics, every chunk and handoff) and
``trajectory.png`` (the base path over the scene from above) to ``--out``.
Exit status 0 on success of the task, 1 on failure, 2 on bad input.
``python -m pipeline.cli.run_skill`` is the same command.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from pipeline import constants as C
from pipeline.cli import fail
from pipeline.runtime.episode.skill import policy_client, run_skill

PROG = "uam-run-skill"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run one local skill from a bundle.")
    p.add_argument("--bundle", required=True, help="runtime bundle folder or .tar")
    p.add_argument("--task", required=True, choices=C.SKILLS)
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument(
        "--method",
        default=None,
        choices=("mpar", "nominal_time", "rtc_direct"),
        help="realization (default: the bundle's)",
    )
    p.add_argument("--condition", default="C0", choices=("C0", "C1", "C2", "C3"))
    p.add_argument("--source", default="policy", choices=("policy", "oracle"))
    p.add_argument("--server", default=None, help="HOST:PORT of a running uam-serve")
    p.add_argument(
        "--lerobot-policy",
        default=None,
        metavar="PATH",
        help="a LeRobot pretrained_model folder: the policy, in process",
    )
    p.add_argument("--device", default="cpu")
    p.add_argument("--slack", type=float, default=6.0, help="oracle: s beyond the expert's plan")
    p.add_argument("--timeout", type=float, default=30.0, help="policy: simulated s (default 30)")
    p.add_argument("--out", default="outputs/run_skill", help="folder for result.json and plot")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the episode and print its outcome; 0 on success, 1 on failure, 2 on bad input."""
    p = parser()
    args = p.parse_args(argv)
    if args.lerobot_policy and (args.server or args.source == "oracle"):
        p.error("--lerobot-policy is the in-process policy: not with --server or --source oracle")
    from pipeline.runtime.bundle.core import BundleError, load_bundle  # lazy: loads mujoco

    try:
        bundle = load_bundle(args.bundle)
    except (BundleError, FileNotFoundError) as exc:
        return fail(PROG, exc)
    out_dir = Path(args.out)
    with bundle:
        client = None
        if args.source == "policy":
            try:
                client = policy_client(
                    bundle,
                    server=args.server,
                    device=args.device,
                    lerobot_policy=args.lerobot_policy,
                    seed=args.seed,
                )
            except ValueError as exc:
                return fail(PROG, exc)
        try:
            out = run_skill(
                bundle,
                args.task,
                args.seed,
                out_dir,
                method=args.method,
                condition=args.condition,
                client=client,
                slack=args.slack,
                timeout=args.timeout,
            )
        finally:
            if client is not None:
                client.close()
    m = out.metrics
    print(
        f"{args.task}/{args.seed} {out.method} {args.condition}: "
        f"{'success' if out.success else 'failure: ' + out.result.reason}; chunks {m.chunks}, "
        f"rejected {m.rejected}, phase P50 {m.phase_p50:.3f} s, realization P95 "
        f"{m.realize_p95_ms:.1f} ms -> {out_dir}"
    )
    return 0 if out.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
