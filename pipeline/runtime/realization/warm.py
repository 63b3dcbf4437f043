"""The realization's compiled kernels loaded before the first chunk arrives (issue 20).

A process's first takeover used to pay for importing numba and loading every cached
kernel it touches (MINCO, the fused penalties, the scene distances, the clearance
penalty, the tracking and progress terms): 0.8-0.9 s on the first chunk of an episode
against about 60 ms for the others.  :func:`warm_once` realizes one synthetic chunk,
a short forward motion beside a wall and above a table (so that the clearance and
whole-body envelope terms are priced too), through a :class:`~.mpar.Takeover` built on
the caller's limits with that scene, once per process, and throws the result away:
the takeover has no state, so nothing of it reaches an episode.  The runtime
(:meth:`pipeline.runtime.settings.Runtime.method`) calls it when it builds a takeover.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from pipeline.config.runtime_schema import RuntimeConfig
from pipeline.data.encoding import WorldChunk
from pipeline.expert.obstacles import CollisionGroup, planning_params
from pipeline.planning.sdf import OrientedBox, SceneGeometry
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.realization.envelope import SkillEnvelope
from pipeline.runtime.realization.mpar import MeasuredState, Takeover
from pipeline.runtime.realization.path import HandoffState
from pipeline.runtime.realization.realize import Limits
from pipeline.runtime.realization.trajectory import HoldTrajectory

_warmed: dict[str, float] = {}  # "seconds": the first call's, once it ran
HOVER = np.array([0.0, 0.0, 1.0])
Z3 = np.zeros(3)


def _chunk(k: int = 10) -> WorldChunk:
    """A forward motion of 0.45 m at hover height with an arm swing, the gripper closing."""
    s = (np.arange(k) + 1) * 0.25
    pos = HOVER + np.stack([0.18 * s, 0.03 * np.sin(1.5 * s), 0.01 * s], 1)
    joints = np.stack([0.3 + 0.1 * s, 0.4 - 0.15 * s, -0.1 * s], 1)
    grip = (np.arange(k) >= k // 2).astype(float)
    return WorldChunk(joints=joints, grip=grip, pos=pos, yaw=0.1 * np.sin(0.8 * s))


def _scene() -> tuple[SceneGeometry, SkillEnvelope]:
    """A wall 5 cm beside the base spheres' path and a table 0.4 m under the hover."""
    wall = OrientedBox.from_pose((0.3, 0.35, 1.0), (1, 0, 0, 0), (0.4, 0.1, 0.4), "warm_wall")
    table = OrientedBox.from_pose((0.3, 0.0, 0.2), (1, 0, 0, 0), (1.0, 1.0, 0.4), "warm_table")
    params, sets = planning_params(DEFAULT_PARAMS)
    group = CollisionGroup("warm/gripper", SceneGeometry([table]), sets.gripper, 0.01)
    return SceneGeometry([wall]), SkillEnvelope(params, (group,))


def warm_once(config: RuntimeConfig, opt: Limits, check: Limits) -> float:
    """Realize the synthetic chunk once per process (module doc); the seconds the first
    call took (the same figure again on later calls, which do nothing)."""
    if "seconds" in _warmed:
        return _warmed["seconds"]
    start = time.perf_counter()
    scene, envelope = _scene()
    takeover = Takeover(
        config,
        replace(opt, scene=scene, envelope=envelope),
        replace(check, scene=scene, envelope=envelope),
    )
    theta = np.array([0.3, 0.4, 0.0])
    hold = HoldTrajectory(HOVER.copy(), 0.0, theta, 0.0)
    measured = MeasuredState(HandoffState(HOVER.copy(), Z3, 0.0, 0.0, theta, Z3), Z3)
    takeover(_chunk(), 0.0, 0.1, measured, hold)
    _warmed["seconds"] = time.perf_counter() - start
    return _warmed["seconds"]
