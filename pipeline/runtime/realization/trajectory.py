"""Committed whole-body command trajectories: what the controller follows between handoffs.

Three kinds share one interface (``t_start``, ``t_end``, ``command(t)``,
``phase_at(t)``):

* :class:`HoldTrajectory`: hover at a pose (before the first chunk);
* :class:`RealizedTrajectory`: the progress-parameterised MINCO realization of
  MPAR and nominal-time (Sec. V-C): base (s = 4), yaw and arm (s = 2) pieces
  from ``t_start`` with a piecewise-linear phase map ``s(t)`` through its
  vertex phases; gripper commands trigger on that retimed progress;
* :class:`DirectTrajectory`: RTC-Direct's forwarding of the chunk's action
  references on the chunk's own clock (phase = elapsed time), no realization.

Past ``t_end`` a trajectory holds its final state at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.constants import PHYSICS_TIMESTEP
from pipeline.planning.poly import PolyTrajectory
from pipeline.robot.state import WholeBodyReference
from pipeline.runtime.realization.path import ARM, POS, YAW, HandoffState, WholeBodyPath

Z3 = np.zeros(3)


@dataclass(frozen=True)
class CommandState:
    """The commanded whole-body state x_c at one time, with the derivatives MPAR needs."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    jerk: np.ndarray
    yaw: float
    yaw_rate: float
    theta: np.ndarray
    theta_dot: np.ndarray
    grip: float

    def handoff(self) -> HandoffState:
        return HandoffState(self.pos, self.vel, self.yaw, self.yaw_rate, self.theta, self.theta_dot)

    def reference(self) -> WholeBodyReference:
        return WholeBodyReference(
            self.pos.copy(),
            self.vel.copy(),
            self.acc.copy(),
            self.jerk.copy(),
            float(self.yaw),
            float(self.yaw_rate),
            self.theta.copy(),
            self.theta_dot.copy(),
            float(self.grip),
        )

    def at_rest(self) -> CommandState:
        return CommandState(self.pos, Z3, Z3, Z3, self.yaw, 0.0, self.theta, Z3, self.grip)


@dataclass(frozen=True)
class HoldTrajectory:
    """Hover at a fixed whole-body pose from ``t_start`` on."""

    pos: np.ndarray
    yaw: float
    theta: np.ndarray
    grip: float
    t_start: float = 0.0

    @property
    def t_end(self) -> float:
        return self.t_start

    def command(self, t: float) -> CommandState:
        p, th = np.asarray(self.pos, float), np.asarray(self.theta, float)
        return CommandState(p, Z3, Z3, Z3, float(self.yaw), 0.0, th, Z3, float(self.grip))

    def phase_at(self, t: float) -> float | None:
        return None


def _eval(traj: PolyTrajectory, t: float, order: int) -> np.ndarray:
    return traj.evaluate(np.array([t]), order)[0]


@dataclass(frozen=True, eq=False)
class RealizedTrajectory:
    """MINCO pieces from ``t_start`` with the phase map of their vertices (module doc).

    ``knot_times`` are times from ``t_start`` of the piece boundaries (first 0,
    last the total duration) and ``knot_phases`` the path phase at each: the
    bridge's start phase, ``s_join``, ``s_1 .. s_M`` and ``s_K``.
    """

    base: PolyTrajectory
    yaw: PolyTrajectory
    arm: PolyTrajectory
    t_start: float
    knot_times: np.ndarray
    knot_phases: np.ndarray
    path: WholeBodyPath
    grip_before: float  # the command at the takeover, held until ``first_waypoint`` is reached
    first_waypoint: int = 0  # waypoints before it were passed before the takeover

    @staticmethod
    def waypoints_passed(path: WholeBodyPath, s_start: float) -> int:
        """How many of ``path``'s waypoints lie at or before the takeover phase ``s_start``.

        Their gripper events belong to the execution the takeover replaced (paper,
        Sec. V-A: commands trigger with progress *after execution starts*), so they
        do not fire again: a close that the previous trajectory already commanded is
        not undone by a new chunk whose earlier waypoints still say open.
        """
        return int(np.searchsorted(path.s, s_start + 1e-9, side="right"))

    @property
    def duration(self) -> float:
        return float(self.base.total_duration)

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration

    def phase_at(self, t: float) -> float:
        return float(np.interp(t - self.t_start, self.knot_times, self.knot_phases))

    def grip_at(self, t: float) -> float:
        s = self.phase_at(t)
        k = int(np.searchsorted(self.path.s, s + 1e-9, side="right")) - 1
        if k < self.first_waypoint:
            return float(self.grip_before)
        return float(self.path.grip[min(k, self.path.s.size - 1)])

    def _table(self) -> dict:
        """The trajectory sampled on the physics-step grid from t_start (built on first use)."""
        tab = self.__dict__.get("_tab")
        if tab is None:
            u = np.arange(int(self.duration / PHYSICS_TIMESTEP) + 1) * PHYSICS_TIMESTEP
            tab = {f"b{d}": self.base.evaluate(u, d) for d in range(4)}
            tab.update(
                y0=self.yaw.evaluate(u, 0)[:, 0],
                y1=self.yaw.evaluate(u, 1)[:, 0],
                a0=self.arm.evaluate(u, 0),
                a1=self.arm.evaluate(u, 1),
            )
            object.__setattr__(self, "_tab", tab)
        return tab

    def command(self, t: float) -> CommandState:
        """x_c(t): exact on the physics-step grid (a table lookup), evaluated between."""
        u = min(max(t - self.t_start, 0.0), self.duration)
        k = u / PHYSICS_TIMESTEP
        i = round(k)
        tab = self._table()
        if abs(k - i) < 1e-6 and i < tab["y0"].size:
            cmd = CommandState(
                tab["b0"][i],
                tab["b1"][i],
                tab["b2"][i],
                tab["b3"][i],
                float(tab["y0"][i]),
                float(tab["y1"][i]),
                tab["a0"][i],
                tab["a1"][i],
                self.grip_at(t),
            )
            return cmd.at_rest() if t - self.t_start > self.duration else cmd
        pos, vel, acc, jerk = (_eval(self.base, u, d) for d in range(4))
        yaw, yaw_rate = _eval(self.yaw, u, 0)[0], _eval(self.yaw, u, 1)[0]
        theta, theta_dot = _eval(self.arm, u, 0), _eval(self.arm, u, 1)
        cmd = CommandState(pos, vel, acc, jerk, yaw, yaw_rate, theta, theta_dot, self.grip_at(t))
        return cmd.at_rest() if t - self.t_start > self.duration else cmd


@dataclass(frozen=True, eq=False)
class DirectTrajectory:
    """RTC-Direct: the chunk's references on its own clock, s = t - t_o (module doc).

    ``path`` is the chunk's path with the observation anchor prepended as the
    phase-0 waypoint, so references exist from the observation time on; no
    realization, no feasibility check.  Velocity and acceleration are the
    interpolant's phase derivatives at rate 1, jerk zero.
    """

    path: WholeBodyPath
    t_start: float  # when the chunk took over (its arrival)

    @property
    def t_end(self) -> float:
        return self.path.t_obs + self.path.s_end

    def phase_at(self, t: float) -> float:
        return float(self.path.clip(t - self.path.t_obs))

    def command(self, t: float) -> CommandState:
        s = t - self.path.t_obs
        q = self.path.evaluate(np.array([s]), 0)[0]
        if s >= self.path.s_end or s <= self.path.s0:
            dq = ddq = np.zeros(7)
        else:
            dq, ddq = (
                self.path.evaluate(np.array([s]), 1)[0],
                self.path.evaluate(np.array([s]), 2)[0],
            )
        grip = float(self.path.grip_at(s))
        return CommandState(
            q[POS],
            dq[POS],
            ddq[POS],
            Z3,
            float(q[YAW][0]),
            float(dq[YAW][0]),
            q[ARM],
            dq[ARM],
            grip,
        )
