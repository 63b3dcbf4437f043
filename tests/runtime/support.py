"""Shared builders of the runtime tests: a smooth chunk path, command states, limits."""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np

from pipeline.config.compose import load_config
from pipeline.config.runtime_schema import RuntimeConfig
from pipeline.planning.bounds import ArmBounds, BaseBounds
from pipeline.planning.sdf import OrientedBox, SceneGeometry
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.realization.path import WholeBodyPath
from pipeline.runtime.realization.realize import Limits
from pipeline.runtime.realization.trajectory import CommandState, HoldTrajectory

Z3 = np.zeros(3)


@functools.cache
def runtime_config() -> RuntimeConfig:
    """The smoke preset's ``runtime`` group: the values the YAML states, not the classes."""
    return load_config(["preset=smoke"]).runtime


def chunk_arrays(k: int = 10, speed: float = 0.3):
    """(pos, yaw, theta, grip) of a smooth forward motion with an arm swing."""
    s = (np.arange(k) + 1) * 0.25
    pos = np.stack([speed * s, 0.05 * np.sin(1.5 * s), 1.0 + 0.02 * s], 1)
    yaw = 0.15 * np.sin(0.8 * s)
    theta = np.stack([0.3 + 0.1 * s, 0.4 - 0.15 * s, -0.1 * s], 1)
    grip = (np.arange(k) >= 6).astype(float)
    return pos, yaw, theta, grip


def make_path(t_obs: float = 0.0, **kw) -> WholeBodyPath:
    return WholeBodyPath(*chunk_arrays(**kw), t_obs=t_obs)


def state_on(path: WholeBodyPath, s: float, rate: float = 1.0, grip: float = 0.0) -> CommandState:
    """The command state on ``path`` at phase ``s`` moving at progress rate ``rate``."""
    q = [path.evaluate(np.array([s]), d)[0] for d in range(4)]
    r = [rate**d for d in range(4)]
    pos, vel, acc, jerk = (r[d] * q[d][:3] for d in range(4))
    yaw, yaw_rate = float(q[0][3]), float(r[1] * q[1][3])
    return CommandState(pos, vel, acc, jerk, yaw, yaw_rate, q[0][4:], r[1] * q[1][4:], grip)


class Fixed:
    """An 'active trajectory' that is one command state at every time (for unit tests)."""

    def __init__(self, cmd: CommandState, t_end: float = 10.0) -> None:
        self.cmd, self.t_end, self.t_start = cmd, t_end, 0.0

    def command(self, t):
        return self.cmd


def hold_at(path: WholeBodyPath, s: float) -> HoldTrajectory:
    q = path.evaluate(np.array([s]))[0]
    return HoldTrajectory(q[:3], float(q[3]), q[4:], 0.0)


def limits(
    scene: SceneGeometry | None = None, v_max: float = 1.0, a_max: float = 2.0, rate: float = 1.0
) -> Limits:
    p = DEFAULT_PARAMS
    body = tuple(s for s in p.collision_spheres if s.body == "base")
    base = BaseBounds.from_params(
        p, v_max=v_max, a_max=a_max, tilt_max=0.5, body_rate_max=2.0, yaw_rate_max=1.0
    )
    return Limits(
        base,
        ArmBounds.from_limits(p.joint_limits, 0.0, rate),
        replace(p, collision_spheres=body),
        scene,
    )


def wall_beside(path: WholeBodyPath, gap: float = 0.2) -> SceneGeometry:
    """A box beside the path's middle, ``gap`` m from the base's path in y."""
    q = path.evaluate(np.array([1.3]))[0]
    centre = q[:3] + np.array([0.0, gap + 0.25, 0.0])
    return SceneGeometry([OrientedBox.from_pose(centre, (1, 0, 0, 0), (0.4, 0.1, 0.4), "wall")])


def table_below(path: WholeBodyPath, gap: float, margin: float = 0.008):
    """A whole-body envelope: a table whose top is ``gap`` m below the path's lowest
    gripper sphere (the planning model), kept ``margin`` m from the gripper spheres."""
    from pipeline.expert.obstacles import CollisionGroup, planning_params
    from pipeline.planning.collision import clearances

    params, sets = planning_params(DEFAULT_PARAMS)
    q = path.evaluate(np.linspace(path.s0, path.s_end, 60))
    far = SceneGeometry(
        [OrientedBox.from_pose((0.4, 0.0, -5.0), (1, 0, 0, 0), (3.0, 3.0, 0.4), "table")]
    )
    d = clearances(far, params, q[:, :3], np.zeros((60, 3)), q[:, 3], q[:, 4:7])
    lift = float(d[:, list(sets.gripper), 0].min()) - gap
    table = SceneGeometry(
        [OrientedBox.from_pose((0.4, 0.0, -5.0 + lift), (1, 0, 0, 0), (3.0, 3.0, 0.4), "table")]
    )
    from pipeline.runtime.realization.envelope import SkillEnvelope

    return SkillEnvelope(params, (CollisionGroup("support/gripper", table, sets.gripper, margin),))


def with_envelope(lim: Limits, envelope) -> Limits:
    return replace(lim, envelope=envelope)
