"""The robot's onboard signals, read from MuJoCo: what a failure detector may see.

:class:`OnboardSignals` is one step of what the robot itself measures: the grip command it
sent, its two finger encoders (the finger joints' positions), one touch reading per finger
pad, and its measured whole-body state (base position and velocity, arm joints, the tool
point from forward kinematics).  Nothing in it names an object or reads an object's pose,
unlike :class:`~pipeline.tasks.stepinfo.StepInfo`, whose per-object pad forces are simulator
truth for the success predicates.

The pad reading stands in for a touch sensor on each pad: the normal contact force summed
over *every* contact of that pad geom (``C.PAD_GEOMS``), whatever the other geom is (an
object, the table, a wall), from ``mujoco.mj_contactForce``.  It is computed from the
contacts MuJoCo already has; the robot's MJCF gets no sensor, so the model (and every
dataset recorded with it) stays as it is.  As in :mod:`pipeline.tasks.contacts`, after
``mj_step`` the contacts and ``site_xpos`` describe the state at the start of that step,
one timestep behind ``qpos``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import constants as C
from pipeline.mj import mujoco
from pipeline.robot.mjio import UAMInterface
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams

_SHAPES = {
    "finger_q": (2,),
    "pad_force": (2,),
    "base_pos": (3,),
    "base_vel": (3,),
    "theta": (3,),
    "tcp_pos": (3,),
}


def pad_opening(finger_q, params: UAMParams = DEFAULT_PARAMS) -> float:
    """Distance (m) between the two pads' inner faces at finger positions ``finger_q``.

    Each finger body sits ``pad_gap`` off the wrist's axis and slides outwards by its joint
    position; its pad's inner face is flush with the body's origin plane
    (:func:`pipeline.robot.model.uam_xml`), so the opening is ``2 pad_gap + q_left + q_right``.
    """
    q = np.asarray(finger_q, dtype=float)
    return float(2.0 * params.pad_gap + q[0] + q[1])


@dataclass(frozen=True, slots=True)
class OnboardSignals:
    """One step of the robot's own measurements (module doc); world frame, SI units."""

    t: float  # s, simulated time
    grip_command: float  # the action's g; > 0.5 commands closure
    finger_q: np.ndarray  # (2,) left, right finger joint positions (m, 0 = closed)
    pad_force: np.ndarray  # (2,) left, right pad touch readings (N, summed normal force)
    base_pos: np.ndarray  # (3,) measured base position
    base_vel: np.ndarray  # (3,) measured base linear velocity
    theta: np.ndarray  # (3,) measured arm joint angles
    tcp_pos: np.ndarray  # (3,) tool centre point by forward kinematics

    def __post_init__(self) -> None:
        for name, shape in _SHAPES.items():
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ValueError(
                    f"OnboardSignals.{name} must have shape {shape}, got {value.shape}"
                )
            object.__setattr__(self, name, value)
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "grip_command", float(self.grip_command))

    @property
    def closed(self) -> bool:
        """Whether closure is commanded (g > 0.5)."""
        return self.grip_command > C.GRIPPER_CLOSE_THRESHOLD

    def opening(self, params: UAMParams = DEFAULT_PARAMS) -> float:
        """Distance between the pads' inner faces (:func:`pad_opening`)."""
        return pad_opening(self.finger_q, params)


class OnboardExtractor:
    """Cached MuJoCo indices to read :class:`OnboardSignals` from ``data`` each step."""

    def __init__(self, model: mujoco.MjModel, *, prefix: str = "") -> None:
        self.model = model
        self.uam = UAMInterface(model, prefix)
        try:
            pads = [model.geom(prefix + n).id for n in C.PAD_GEOMS]
        except KeyError as exc:
            raise ValueError(f"model has no finger pad geoms (prefix {prefix!r}): {exc}") from exc
        self.is_pad = np.zeros(model.ngeom, dtype=bool)
        self.is_pad[pads] = True
        self.side = {g: k for k, g in enumerate(pads)}
        self._buf = np.zeros(6)

    def pad_forces(self, data: mujoco.MjData) -> np.ndarray:
        """(left, right) normal force summed over every active contact of each pad geom."""
        out = np.zeros(2)
        if data.ncon == 0:
            return out
        con = data.contact
        geom = con.geom
        on_pad = self.is_pad[geom]  # (ncon, 2): one gather, then a loop over the few pad rows
        rows = np.flatnonzero((on_pad[:, 0] | on_pad[:, 1]) & (con.efc_address >= 0))
        for i in rows.tolist():
            mujoco.mj_contactForce(self.model, data, i, self._buf)
            for g in geom[i].tolist():
                if g in self.side:
                    out[self.side[g]] += self._buf[0]
        return out

    def __call__(self, data: mujoco.MjData, t: float, grip_command: float) -> OnboardSignals:
        """The signals of ``data`` at simulated time ``t`` under grip command ``grip_command``."""
        u = self.uam
        qa, va = u.base_qadr, u.base_vadr
        return OnboardSignals(
            t,
            grip_command,
            data.qpos[u.finger_qadr],
            self.pad_forces(data),
            data.qpos[qa : qa + 3].copy(),  # slices are views of data: copied
            data.qvel[va : va + 3].copy(),
            data.qpos[u.arm_qadr],
            data.site_xpos[u.tcp_site].copy(),
        )
