"""One local-skill episode: its policy client, its run (oracle or policy), record and plot.

:func:`run_skill` is one episode from a verified bundle into a folder, what ``uam-run-skill``
(:mod:`pipeline.cli.run_skill`) runs; the pieces are also used by the evaluation's trials
(:mod:`pipeline.eval.local_skills`, :func:`result_dict`) and by ``uam-run-mission``
(:func:`policy_client`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from pipeline.expert.wholebody import plan_skill
from pipeline.infra.atomic import write_json
from pipeline.runtime.episode.policy_source import PolicySource
from pipeline.runtime.serving.client import InProcessClient, PolicyClient
from pipeline.runtime.settings import runtime_settings
from pipeline.tasks.goals import interaction_goal
from pipeline.tasks.skills import instruction

INSTRUCTION_STREAM = 0x1A57  # seed stream of the instruction draw, beside the scene seed


def policy_client(
    bundle,
    *,
    server: str | None = None,
    lerobot_policy: str | None = None,
    device: str = "cpu",
    seed: int = 0,
):
    """The chunk client: a policy server (``server``, ``HOST:PORT``), a stock LeRobot
    checkpoint in process (``lerobot_policy``) or the bundle's policy in process, on
    ``device`` and seeded by ``seed``."""
    if server:
        host, _, port = server.rpartition(":")
        return PolicyClient(host or "127.0.0.1", int(port))

    if lerobot_policy:
        from pipeline.runtime.serving.lerobot_stock import LeRobotInference  # lazy: loads torch

        return InProcessClient(LeRobotInference.from_pretrained(lerobot_policy, device, seed=seed))
    from pipeline.runtime.serving.inference import PolicyInference  # lazy: loads torch

    policy, processor = bundle.load_policy(device)
    return InProcessClient(PolicyInference(policy, processor, seed=seed))


def plot_episode(layout, out, path: Path) -> Path:
    """The static scene's footprints from above with the executed base path."""
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

    fig, ax = plt.subplots(figsize=(6, 6))
    for s in layout.static:
        if s.name == "floor":
            continue
        (x, y, _), (hx, hy, _) = s.pose.pos, s.half_size
        ax.add_patch(plt.Rectangle((x - hx, y - hy), 2 * hx, 2 * hy, color="0.8"))
    ax.add_patch(plt.Rectangle((0, 0), 0, 0, color="0.8", label="walls, tables, furniture"))
    others = [a.pose.pos[:2] for a in layout.assets if a.instance_id != layout.target_id]
    if others:
        ax.plot(*np.asarray(others).T, ".", color="C1", label="other objects")
    target = layout.asset(layout.target_id).pose.pos[:2]
    ax.plot(*target, "s", color="C1", label=f"target ({layout.target_id})")
    pos = out.trajectory["pos"]
    ax.plot(pos[:, 0], pos[:, 1], color="C0", label=f"base path, {out.method} ({out.condition})")
    ax.plot(*pos[0, :2], "o", color="C0", ms=5, label="start")
    ks = [int(np.argmin(np.abs(out.trajectory["t"] - h.t_handoff))) for h in out.handoffs]
    if ks:
        ax.plot(*pos[ks, :2].T, "x", color="C3", ms=4, ls="none", label="chunk handoffs")
    ax.set_aspect("equal")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")
    ax.set_title(f"{layout.task}: {'success' if out.success else out.result.reason[:50]}")
    ax.legend(loc="best", fontsize=7)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def result_dict(out) -> dict:
    """The JSON-ready record of one :class:`~pipeline.runtime.episode.loop.AsyncEpisodeResult`."""
    res = out.result
    return {
        "method": out.method,
        "condition": out.condition,
        "success": out.success,
        "reason": res.reason,
        "duration": res.duration,
        "collision": res.collision,
        "hold": out.hold,
        "warning": out.warning,
        "metrics": out.metrics.to_dict(),
        "chunks": [dataclasses.asdict(c) for c in out.chunks],
        "handoffs": [dict(dataclasses.asdict(h), error=h.error) for h in out.handoffs],
        "detections": [d.to_json() for d in out.detections],  # recorded only (detect.py)
    }


def oracle_skill_episode(
    layout,
    out_dir: Path,
    method: str,
    condition: str,
    settings,
    seed: int,
    *,
    slack: float,
    instruction: str,
):
    """The expert oracle's episode on ``layout``'s scene, compiled under ``out_dir``."""
    from pipeline.runtime.episode.local import oracle_episode  # lazy: loads mujoco, pxr, trimesh
    from pipeline.sim.synthesis import build_scene  # lazy: loads mujoco, pxr, trimesh

    scene = build_scene(layout, out_dir)
    plan = plan_skill(layout, interaction_goal(layout))
    return oracle_episode(
        scene, plan, method, condition, settings, seed, slack=slack, instruction=instruction
    )


def policy_skill_episode(
    client,
    layout,
    out_dir: Path,
    method: str,
    condition: str,
    settings,
    seed: int,
    *,
    timeout: float,
    instruction: str,
):
    """``client``'s episode on ``layout``'s scene, with cameras at the policy's image size."""
    from pipeline.runtime.episode.local import run_episode  # lazy: loads mujoco, pxr, trimesh
    from pipeline.runtime.episode.loop import EpisodeSettings  # lazy: loads mujoco, pxr, trimesh
    from pipeline.sim.render import MultiViewRenderer  # lazy: loads mujoco
    from pipeline.sim.synthesis import build_scene  # lazy: loads mujoco, pxr, trimesh

    h, w = client.metadata["image_size"]
    scene = build_scene(layout, out_dir, offscreen=(w, h))
    episode = EpisodeSettings(timeout=timeout)
    with MultiViewRenderer(scene.model, w, h, "fast") as renderer:
        return run_episode(
            scene,
            PolicySource(client, seed=seed),
            method,
            condition,
            settings,
            seed,
            instruction=instruction,
            episode=episode,
            renderer=renderer,
        )


def run_skill(
    bundle,
    task: str,
    seed: int,
    out_dir: Path,
    *,
    method: str | None = None,
    condition: str = "C0",
    client=None,
    slack: float = 6.0,
    timeout: float = 30.0,
):
    """One episode of ``task`` on the scene of ``seed`` with ``bundle``'s runtime settings.

    The chunk source is the expert oracle (``client`` None; ``slack`` s beyond its plan) or
    ``client`` (:func:`policy_client`; ``timeout`` simulated s), the realization ``method``
    (default: the bundle's) under latency ``condition``.  Writes ``result.json``
    (:func:`result_dict`) and ``trajectory.png`` (:func:`plot_episode`) to ``out_dir`` and
    returns the :class:`~pipeline.runtime.episode.loop.AsyncEpisodeResult`.
    """
    from pipeline.scene.randomiser import layout_for_seed  # lazy: loads mujoco, pxr, trimesh

    settings = runtime_settings(bundle.runtime)
    method = method or settings.config.realization
    out_dir.mkdir(parents=True, exist_ok=True)
    layout = layout_for_seed(task, seed)
    text = instruction(layout, np.random.default_rng([seed, INSTRUCTION_STREAM]))
    if client is None:
        out = oracle_skill_episode(
            layout, out_dir, method, condition, settings, seed, slack=slack, instruction=text
        )
    else:
        out = policy_skill_episode(
            client,
            layout,
            out_dir,
            method,
            condition,
            settings,
            seed,
            timeout=timeout,
            instruction=text,
        )
    write_json(out_dir / "result.json", result_dict(out))
    plot_episode(layout, out, out_dir / "trajectory.png")
    return out
