"""Injected faults for failure-detection experiments: an object taken out of the scene.

:func:`remove_object` moves a movable asset's free joint far outside the room, at rest,
above the floor plane (MuJoCo's planes are infinite), so it leaves the gripper or its
support without touching anything on the way.  :func:`removal` is the same as an event for
an episode's :class:`~pipeline.sim.clock.SimClock` (``clock.schedule(t, removal(...))``):
the target moved away before the gripper closes on it, or a held object lost mid-hold.
Only ``data`` changes, never the model, so the same compiled scene serves clean runs.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.mj import mujoco

FAR_AWAY = (40.0, 40.0, 0.5)  # m, world: well outside the 8 x 6 m room


def remove_object(
    model: mujoco.MjModel, data: mujoco.MjData, object_id: str, to=FAR_AWAY, turn: bool = True
):
    """Put ``object_id`` (free joint ``<id>_free``) at ``to``, at rest: upright, or in its
    orientation of the moment with ``turn=False`` (a slide)."""
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{object_id}_free")
    if jid < 0 or model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError(f"remove_object: the model has no free joint {object_id + '_free'!r}")
    qa, va = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
    quat = [1.0, 0.0, 0.0, 0.0] if turn else list(data.qpos[qa + 3 : qa + 7])
    data.qpos[qa : qa + 7] = [*np.asarray(to, dtype=float).reshape(3), *quat]
    data.qvel[va : va + 6] = 0.0


def removal(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    object_id: str,
    to=FAR_AWAY,
    log=None,
    turn: bool = True,
) -> Callable[[float], None]:
    """A clock event removing ``object_id``; ``log`` (a list) gets the time it fired."""

    def fire(t: float) -> None:
        remove_object(model, data, object_id, to, turn)
        if log is not None:
            log.append(float(t))

    return fire
