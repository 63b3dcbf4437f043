"""A small MuJoCo scene with the UAM's free base welded in place over a table.

Like :mod:`tests.tasks.physical` (whose block and table it reuses), but the robot keeps its
free joint ``uam_free`` (held by a weld equality, so contact friction stays physical), which
the onboard signals read as a flying robot's.  The arm hangs (servo targets 0), the pads
open around ``block`` (or ``post``, a static geom, with ``static=True``) at the tool point.
"""

from __future__ import annotations

from pipeline.mj import mujoco
from pipeline.robot.model import configure_physics, uam_spec
from tests.tasks.physical import BASE_Z, BLOCK_HALF, TCP_HANGING, add_object, open_gripper_data

GRASP_WIDTH = 2 * BLOCK_HALF[1]  # the block's width across the pads (its local y)


def welded_scene(block_y: float = 0.0, static: bool = False) -> mujoco.MjModel:
    """The welded UAM, a table and ``block`` (free) or ``post`` (static) at ``block_y``."""
    spec = uam_spec()
    configure_physics(spec)
    spec.body("uam_base").pos = [0.0, 0.0, BASE_Z]
    weld = spec.add_equality(
        type=mujoco.mjtEq.mjEQ_WELD, name1="uam_base", objtype=mujoco.mjtObj.mjOBJ_BODY
    )
    weld.solref = [0.004, 1.0]  # as stiff as the 2 ms step allows
    for body in spec.bodies:
        if body.name.startswith("uam_"):
            body.gravcomp = 1.0  # the weld carries no weight, so it does not sag
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1])
    bz = TCP_HANGING[2] - 0.005
    top = bz - BLOCK_HALF[2]
    spec.worldbody.add_geom(
        name="table_a", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, top / 2],
        pos=[0.07, 0.0, top / 2],
    )  # fmt: skip
    pos = (TCP_HANGING[0], block_y, bz)
    if static:
        spec.worldbody.add_geom(
            name="post", type=mujoco.mjtGeom.mjGEOM_BOX, size=BLOCK_HALF, pos=pos
        )
    else:
        add_object(spec, "block", pos, BLOCK_HALF)
    return spec.compile()


def open_data(model: mujoco.MjModel) -> mujoco.MjData:
    """Fingers open (positions and targets), arm hanging."""
    return open_gripper_data(model)


def close(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Command both fingers closed (the controller's target for a close)."""
    for name in ("grip_left", "grip_right"):
        data.ctrl[model.actuator(name).id] = 0.0


def steps(model: mujoco.MjModel, data: mujoco.MjData, seconds: float, each=None) -> None:
    """Step ``seconds`` of physics, calling ``each(t)`` after every step."""
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        if each is not None:
            each(data.time)
