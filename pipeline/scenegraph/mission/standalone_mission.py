"""One mission on its own, outside the evaluation: the oracle's or a bundle's policy's skills.

:func:`run_standalone_mission` prepares the mission scene of ``(mission, seed)`` in a folder,
takes the local skills from the expert oracle or from the bundle's trained policy (in
process, cameras at the policy's image size), draws the instruction (or takes the given
one), composes it into a plan and executes it (:mod:`.run`), and writes
``result.json`` (:meth:`~.outcome.MissionResult.to_json`), ``scene_graph.json`` and
``plan.json`` (:func:`~.run.write_mission_outputs`): what ``uam-run-mission``
(:mod:`pipeline.cli.run_mission`, which also draws ``mission.png``) runs.  The policy path
(the runtime's policy client, the renderer) lives here, not in :mod:`.run`, so the
whole-task rollouts that build on :mod:`.run` do not import it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.runtime.episode.skill import policy_client
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.language.composer import CompositionError
from pipeline.scenegraph.mission.outcome import MissionResult
from pipeline.scenegraph.mission.run import (
    MISSION_TEXT_STREAM,
    PolicySkills,
    compose,
    mission_instruction,
    mission_runtime,
    prepare,
    run_mission,
    write_mission_outputs,
)


@dataclass(frozen=True)
class StandaloneMission:
    """What one standalone mission ran: its instruction, its result and the graph it ran in."""

    instruction: str
    result: MissionResult
    graph: SceneGraph


def run_standalone_mission(
    mission: str,
    seed: int,
    out: Path,
    bundle=None,
    *,
    runtime=None,
    source: str = "oracle",
    method: str | None = None,
    condition: str = "C0",
    composer: str = "rules",
    instruction: str | None = None,
    timeout: float = 40.0,
    ablation: str | None = None,
    recovery: bool = False,
) -> StandaloneMission:
    """Prepare, compose, execute and write the mission ``(mission, seed)`` into ``out``.

    ``source`` ``"policy"`` takes the skills from ``bundle``'s policy (``timeout`` simulated s per
    skill), ``"oracle"`` from the expert; the runtime settings are ``bundle``'s or, without one,
    ``runtime``'s (the caller's ``runtime`` config group), the realization ``method`` (default:
    theirs) under latency ``condition``.
    ``ablation`` is ``-G``, ``-R``, ``-H`` or None (the full system); ``recovery``: retry a
    skill after a detected failure (the runtime's ``recovery`` settings).  Raises
    :class:`~pipeline.scenegraph.language.plan.CompositionError` naming the instruction when it
    cannot be composed (nothing written then but the scene), ValueError when ``"policy"`` has no
    bundle.
    """
    # lazy: loads mujoco, pxr, trimesh
    from pipeline.scenegraph.mission.oracle_skills import OracleSkills

    if source == "policy" and bundle is None:
        raise ValueError("a mission with source 'policy' needs a bundle (its policy)")
    out.mkdir(parents=True, exist_ok=True)
    runtime = mission_runtime(bundle, runtime)
    client = renderer = None
    try:
        if source == "policy":
            from pipeline.sim.render import MultiViewRenderer  # lazy: loads mujoco

            client = policy_client(bundle, seed=seed)
            h, w = client.metadata["image_size"]
            ms = prepare(mission, seed, out, offscreen=(w, h))
            renderer = MultiViewRenderer(ms.scene.model, w, h, "fast")
            skills = PolicySkills(client, renderer, seed, timeout)
        else:
            ms = prepare(mission, seed, out)
            skills = OracleSkills(runtime)
        text = instruction or mission_instruction(
            ms.layout, np.random.default_rng([seed, MISSION_TEXT_STREAM])
        )
        try:
            plan = compose(ms, text, composer)
        except CompositionError as exc:
            raise CompositionError(
                f"cannot compose {text!r}: {exc}", exc.reason, exc.candidates
            ) from exc
        res = run_mission(
            ms,
            plan,
            runtime,
            skills,
            seed,
            ablation=ablation,
            method=method or runtime.config.realization,
            condition=condition,
            recovery=runtime.config.recovery if recovery else None,
        )
    finally:
        if renderer is not None:
            renderer.close()
        if client is not None:
            client.close()
    write_mission_outputs(out, ms, plan, res)
    return StandaloneMission(text, res, ms.graph)
