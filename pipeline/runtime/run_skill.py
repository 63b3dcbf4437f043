"""``uam-run-skill``: run one local skill in MuJoCo from a verified runtime bundle.

    uam-run-skill --bundle models/bundle.tar --task grasp_rect_block --seed 0 \\
        [--method mpar|nominal_time|rtc_direct] [--condition C0|C1|C2|C3] \\
        [--source policy|oracle] [--server HOST:PORT] [--lerobot-policy PATH] \\
        [--out outputs/run_skill]

The bundle is loaded and checked first (:func:`pipeline.runtime.bundle.load_bundle`);
its ``runtime.json`` gives the realization, limits and latency settings.  A
scene of ``--task`` is drawn from ``--seed`` (the scenes stage's randomiser),
compiled with cameras at the policy's image size, and the episode runs on the
simulated clock (:mod:`pipeline.runtime.episode`) with the bundle's policy in
process, a stock LeRobot checkpoint in process (``--lerobot-policy``, a
``pretrained_model`` folder of lerobot-train: :mod:`pipeline.runtime.lerobot_stock`),
a policy server at ``--server``, or the expert oracle.  Writes
``result.json`` (outcome, metrics, every chunk and handoff) and
``trajectory.png`` (the base path over the scene from above) to ``--out``.
Exit status 0 on success of the task, 1 on failure, 2 on bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline import constants as C
from pipeline.infra.atomic import write_json

PROG = "uam-run-skill"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description="Run one local skill from a bundle.")
    p.add_argument("--bundle", required=True, help="runtime bundle folder or .tar")
    p.add_argument("--task", required=True, choices=C.SKILLS)
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--method", default=None, choices=("mpar", "nominal_time", "rtc_direct"),
                   help="realization (default: the bundle's)")  # fmt: skip
    p.add_argument("--condition", default="C0", choices=("C0", "C1", "C2", "C3"))
    p.add_argument("--source", default="policy", choices=("policy", "oracle"))
    p.add_argument("--server", default=None, help="HOST:PORT of a running uam-serve")
    p.add_argument("--lerobot-policy", default=None, metavar="PATH",
                   help="a LeRobot pretrained_model folder: the policy, in process")  # fmt: skip
    p.add_argument("--device", default="cpu")
    p.add_argument("--slack", type=float, default=6.0, help="oracle: s beyond the expert's plan")
    p.add_argument("--timeout", type=float, default=30.0, help="policy: simulated s (default 30)")
    p.add_argument("--out", default="outputs/run_skill", help="folder for result.json and plot")
    return p


def _client(args, bundle):
    if args.server:
        from pipeline.runtime.client import PolicyClient

        host, _, port = args.server.rpartition(":")
        return PolicyClient(host or "127.0.0.1", int(port))
    from pipeline.runtime.client import InProcessClient

    if args.lerobot_policy:
        from pipeline.runtime.lerobot_stock import LeRobotInference

        return InProcessClient(LeRobotInference.from_pretrained(args.lerobot_policy, args.device,
                                                                seed=args.seed))  # fmt: skip
    from pipeline.runtime.inference import PolicyInference

    policy, processor = bundle.load_policy(args.device)
    return InProcessClient(PolicyInference(policy, processor, seed=args.seed))


def plot_episode(layout, out, path: Path) -> Path:
    """The static scene's footprints from above with the executed base path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    for s in layout.static:
        if s.name == "floor":
            continue
        (x, y, _), (hx, hy, _) = s.pose.pos, s.half_size
        ax.add_patch(plt.Rectangle((x - hx, y - hy), 2 * hx, 2 * hy, color="0.8"))
    for a in layout.assets:
        ax.plot(*a.pose.pos[:2], "s" if a.instance_id == layout.target_id else ".", color="C1")
    pos = out.trajectory["pos"]
    ax.plot(pos[:, 0], pos[:, 1], color="C0", label=f"{out.method} ({out.condition})")
    for h in out.handoffs:
        k = int(np.argmin(np.abs(out.trajectory["t"] - h.t_handoff)))
        ax.plot(*pos[k, :2], "x", color="C3", ms=4)
    ax.set_aspect("equal")
    ax.set_title(f"{layout.task}: {'success' if out.success else out.result.reason[:50]}")
    ax.legend(loc="best")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def result_dict(out) -> dict:
    """The JSON-ready record of one :class:`~pipeline.runtime.episode.AsyncEpisodeResult`."""
    res = out.result
    return {
        "method": out.method, "condition": out.condition, "success": out.success,
        "reason": res.reason, "duration": res.duration, "collision": res.collision,
        "hold": out.hold, "warning": out.warning, "metrics": out.metrics.to_dict(),
        "chunks": [dataclasses.asdict(c) for c in out.chunks],
        "handoffs": [dict(dataclasses.asdict(h), error=h.error) for h in out.handoffs],
    }  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.lerobot_policy and (args.server or args.source == "oracle"):
        p.error("--lerobot-policy is the in-process policy: not with --server or --source oracle")
    from pipeline.runtime.bundle import BundleError, load_bundle
    from pipeline.runtime.episode import EpisodeSettings
    from pipeline.runtime.local import oracle_episode, run_episode
    from pipeline.runtime.policy_source import PolicySource
    from pipeline.runtime.settings import runtime_settings
    from pipeline.scene.randomiser import layout_for_seed
    from pipeline.sim.render import MultiViewRenderer
    from pipeline.sim.synthesis import build_scene
    from pipeline.tasks.skills import instruction

    try:
        bundle = load_bundle(args.bundle)
    except (BundleError, FileNotFoundError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    with bundle:
        settings = runtime_settings(bundle.runtime)
        method = args.method or settings.realization
        out_dir = Path(args.out)
        out_dir.mkdir(parents=True, exist_ok=True)
        layout = layout_for_seed(args.task, args.seed)
        text = instruction(layout, np.random.default_rng([args.seed, 0x1A57]))
        if args.source == "oracle":
            from pipeline.planning.wholebody import plan_skill
            from pipeline.tasks.goals import interaction_goal

            scene = build_scene(layout, out_dir)
            plan = plan_skill(layout, interaction_goal(layout))
            out = oracle_episode(scene, plan, method, args.condition, settings, args.seed,
                                 slack=args.slack, instruction=text)  # fmt: skip
        else:
            try:
                client = _client(args, bundle)
            except ValueError as exc:
                print(f"{PROG}: error: {exc}", file=sys.stderr)
                return 2
            h, w = client.metadata["image_size"]
            scene = build_scene(layout, out_dir, offscreen=(w, h))
            episode = EpisodeSettings(timeout=args.timeout)
            with MultiViewRenderer(scene.model, w, h, "fast") as renderer:
                out = run_episode(scene, PolicySource(client, seed=args.seed), method,
                                  args.condition, settings, args.seed, instruction=text,
                                  episode=episode, renderer=renderer)  # fmt: skip
            client.close()
    write_json(out_dir / "result.json", result_dict(out))
    plot_episode(layout, out, out_dir / "trajectory.png")
    m = out.metrics
    print(f"{args.task}/{args.seed} {method} {args.condition}: "
          f"{'success' if out.success else 'failure: ' + out.result.reason}; chunks {m.chunks}, "
          f"rejected {m.rejected}, phase P50 {m.phase_p50:.3f} s, realization P95 "
          f"{m.realize_p95_ms:.1f} ms -> {out_dir}")  # fmt: skip
    return 0 if out.success else 1


if __name__ == "__main__":
    raise SystemExit(main())
