"""Whole-body transfer references, their execution in MuJoCo and handoff verification.

Algorithm 1's ExecuteTransfer and VerifyHandoff (paper, Sec. VI-C):

* :class:`TransferReference`: the corridor MINCO base trajectory of
  :func:`~.routing.plan_transfer` with yaw and arm blended by minimum-jerk
  segments: yaw over the whole flight, the arm over its last stretch (the
  free-space cells keep their clearance around a carried arm; the handoff's
  joints are certified only in its approach box), each segment long enough for
  the yaw-rate and joint-rate caps.  A transfer shorter than a blend hovers at
  the handoff until it is done.
  The yaw may be confined to a window (the executor's: after the base has left
  the start's approach box, before it enters the handoff's, where the
  whole body is certified only at the frozen yaw: :func:`yaw_window`).
* :class:`PoseMove`: a rest-to-rest minimum-jerk move of the whole body (the
  Recover steps).
* :func:`fly`: step an :class:`~pipeline.sim.runner.EpisodeRunner` along a
  reference, stopping at a collision, recording the base path.
* :func:`verify_handoff`: hold the handoff and pass control on only once the
  measured pose and motion have stayed inside :class:`HandoffTolerance` for
  ``dwell`` s; rejected if that has not happened ``settle`` s after arrival.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.planning.ik import RestPose
from pipeline.robot.state import WholeBodyReference
from pipeline.sim.runner import EpisodeRunner, MuJoCoWarning


def _blend(s: float) -> tuple[float, float]:
    """Minimum-jerk h(s) and h'(s) on [0, 1] (clamped outside)."""
    if s <= 0.0:
        return 0.0, 0.0
    if s >= 1.0:
        return 1.0, 0.0
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


def wrap_to(yaw: float, near: float) -> float:
    """``yaw`` plus a multiple of 2 pi, within pi of ``near``."""
    return near + (yaw - near + math.pi) % (2 * math.pi) - math.pi


def blend_time(delta: float, rate: float, minimum: float = 0.5) -> float:
    """Duration of a minimum-jerk segment over ``delta`` with peak rate <= ``rate``."""
    return max(minimum, 1.875 * abs(delta) / rate)


@dataclass(frozen=True, eq=False)
class TransferReference:
    """Base along ``base`` (a PolyTrajectory from ``t_start``), yaw and arm blended (module doc)."""

    base: object
    t_start: float
    start: RestPose
    end: RestPose
    grip: float
    yaw_rate: float = 0.8  # rad/s peak of the yaw blend
    joint_rate: float = 0.8  # rad/s peak of the arm blend
    yaw_window: tuple[float, float] | None = None  # when the yaw may turn (default: all)
    yaw_from: float = field(init=False)
    yaw_time: float = field(init=False)
    arm_time: float = field(init=False)
    arm_from: float = field(init=False)
    duration: float = field(init=False)

    def __post_init__(self) -> None:
        end = RestPose(self.end.pos, wrap_to(self.end.yaw, self.start.yaw), self.end.theta)
        object.__setattr__(self, "end", end)
        t_base = float(self.base.total_duration)
        lo, hi = self.yaw_window if self.yaw_window is not None else (0.0, t_base)
        if not 0.0 <= lo <= hi:
            raise ValueError(f"TransferReference.yaw_window must be 0 <= lo <= hi, got {lo}, {hi}")
        yaw_t = max(hi - lo, blend_time(end.yaw - self.start.yaw, self.yaw_rate))
        object.__setattr__(self, "yaw_from", float(lo))
        dq = float(np.max(np.abs(end.theta - self.start.theta)))
        arm_t = blend_time(dq, self.joint_rate)
        object.__setattr__(self, "yaw_time", yaw_t)
        object.__setattr__(self, "arm_time", arm_t)
        object.__setattr__(self, "arm_from", max(0.0, t_base - arm_t))
        object.__setattr__(self, "duration", max(lo + yaw_t, self.arm_from + arm_t))

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration

    def __call__(self, t: float, state=None) -> WholeBodyReference:
        tau = min(max(t - self.t_start, 0.0), self.duration)
        tb = min(tau, float(self.base.total_duration))
        moving = tau < float(self.base.total_duration)
        p = self.base.evaluate(np.array([tb]), 0)[0]
        v, a, j = (
            self.base.evaluate(np.array([tb]), k)[0] if moving else np.zeros(3) for k in (1, 2, 3)
        )
        hy, dhy = _blend((tau - self.yaw_from) / self.yaw_time)
        dyaw = self.end.yaw - self.start.yaw
        ha, dha = _blend((tau - self.arm_from) / self.arm_time)
        dth = self.end.theta - self.start.theta
        return WholeBodyReference(
            pos=p,
            vel=v,
            acc=a,
            jerk=j,
            yaw=self.start.yaw + hy * dyaw,
            yaw_rate=dhy * dyaw / self.yaw_time,
            theta=self.start.theta + ha * dth,
            theta_dot=dha * dth / self.arm_time,
            grip_close=self.grip,
        )


def yaw_window(base, start_box=None, end_box=None, dt: float = 0.02) -> tuple[float, float]:
    """(leave, enter): when ``base`` has left ``start_box`` for good and first enters
    ``end_box`` (for good) -- Polyhedra or None; (0, T) without boxes."""
    T = float(base.total_duration)
    t = np.linspace(0.0, T, max(2, math.ceil(T / dt) + 1))
    p = base.evaluate(t, 0)
    lo, hi = 0.0, T
    if start_box is not None:
        inside = np.asarray(start_box.contains(p), bool)
        if inside.any():
            lo = float(t[min(np.flatnonzero(inside)[-1] + 1, len(t) - 1)])
    if end_box is not None:
        inside = np.asarray(end_box.contains(p), bool)
        outside = np.flatnonzero(~inside)
        hi = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(t) else T
    return (lo, hi) if hi >= lo else (lo, lo)


@dataclass(frozen=True, eq=False)
class PoseMove:
    """A rest-to-rest minimum-jerk move of base, yaw and arm from ``t_start``."""

    t_start: float
    start: RestPose
    end: RestPose
    grip: float
    max_speed: float = 0.4  # m/s
    max_acc: float = 1.0  # m/s^2
    rate: float = 0.8  # rad/s, yaw and joints
    duration: float = field(init=False)

    def __post_init__(self) -> None:
        end = RestPose(self.end.pos, wrap_to(self.end.yaw, self.start.yaw), self.end.theta)
        object.__setattr__(self, "end", end)
        d = float(np.linalg.norm(end.pos - self.start.pos))
        dq = max(float(np.max(np.abs(end.theta - self.start.theta))), abs(end.yaw - self.start.yaw))
        t = max(
            blend_time(d, self.max_speed, 1.0),
            math.sqrt(5.774 * d / self.max_acc),
            blend_time(dq, self.rate),
        )
        object.__setattr__(self, "duration", t)

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration

    def __call__(self, t: float, state=None) -> WholeBodyReference:
        T = self.duration
        s = min(max((t - self.t_start) / T, 0.0), 1.0)
        h = s**3 * (10 - 15 * s + 6 * s * s)
        h1 = 30 * s * s * (1 - s) ** 2 / T
        h2 = 60 * s * (1 - s) * (1 - 2 * s) / T**2
        h3 = 60 * (1 - 6 * s + 6 * s * s) / T**3 if 0.0 < s < 1.0 else 0.0
        dp = self.end.pos - self.start.pos
        dth = self.end.theta - self.start.theta
        dy = self.end.yaw - self.start.yaw
        return WholeBodyReference(
            pos=self.start.pos + h * dp,
            vel=h1 * dp,
            acc=h2 * dp,
            jerk=h3 * dp,
            yaw=self.start.yaw + h * dy,
            yaw_rate=h1 * dy,
            theta=self.start.theta + h * dth,
            theta_dot=h1 * dth,
            grip_close=self.grip,
        )


@dataclass
class FlightLog:
    """The base path flown (for plots) and how a flight ended."""

    t: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)
    warning: str | None = None

    def add(self, t: float, pos) -> None:
        self.t.append(float(t))
        self.pos.append(np.asarray(pos, float).copy())


def collided(runner: EpisodeRunner) -> bool:
    cm = runner.collision_monitor
    return bool(cm is not None and cm.collided)


def fly(
    runner: EpisodeRunner, reference, until: float, log: FlightLog, every: int = 25, stop=None
) -> bool:
    """Step ``runner`` along ``reference(t)`` up to time ``until``; False on collision or warning.

    ``stop(runner)`` may end the flight early (True: stop).
    """
    n = max(0, round((until - runner.t) / runner.clock.dt))
    try:
        for i in range(n):
            runner.step(reference(runner.t))
            if i % every == 0:
                log.add(runner.t, runner.state().pos)
            if collided(runner):
                return False
            if stop is not None and stop(runner):
                break
    except MuJoCoWarning as exc:
        log.warning = str(exc)
        return False
    log.add(runner.t, runner.state().pos)
    return True


@dataclass(frozen=True)
class HandoffTolerance:
    """How close the measured state must be to the handoff before control passes on."""

    pos: float = 0.05  # m
    yaw: float = 0.08  # rad
    joints: float = 0.08  # rad, each
    speed: float = 0.10  # m/s
    dwell: float = 0.2  # s inside before it passes
    settle: float = 2.5  # s after arrival before it is rejected

    def __post_init__(self) -> None:
        for name in ("pos", "yaw", "joints", "speed", "dwell", "settle"):
            if not getattr(self, name) > 0:
                raise ValueError(f"HandoffTolerance.{name} must be > 0")


def handoff_errors(state, pose: RestPose) -> dict[str, float]:
    """Position, yaw, worst joint error and base speed of ``state`` against ``pose``."""
    return {
        "pos": float(np.linalg.norm(state.pos - pose.pos)),
        "yaw": abs(wrap_to(float(state.yaw), float(pose.yaw)) - float(pose.yaw)),
        "joints": float(np.max(np.abs(np.asarray(state.theta) - pose.theta))),
        "speed": float(np.linalg.norm(state.vel)),
    }


def within(errors: dict[str, float], tol: HandoffTolerance) -> bool:
    return all(errors[k] <= getattr(tol, k) for k in ("pos", "yaw", "joints", "speed"))


@dataclass
class HandoffCheck:
    """Outcome of :func:`verify_handoff`: passed?, when, the errors at the decision."""

    passed: bool
    t: float
    errors: dict[str, float]
    reason: str


def verify_handoff(
    runner: EpisodeRunner, pose: RestPose, grip: float, tol: HandoffTolerance, log: FlightLog
) -> HandoffCheck:
    """Hold ``pose`` until the state has stayed within ``tol`` for ``tol.dwell`` s (module doc)."""
    hold = WholeBodyReference.hold(pose.pos, pose.yaw, pose.theta, grip)
    need = max(1, round(tol.dwell / runner.clock.dt))
    run, t_end = 0, runner.t + tol.settle
    errors = handoff_errors(runner.state(), pose)
    try:
        while runner.t < t_end - 1e-12:
            runner.step(hold)
            if collided(runner):
                return HandoffCheck(False, runner.t, errors, "collision while settling")
            errors = handoff_errors(runner.state(), pose)
            run = run + 1 if within(errors, tol) else 0
            if run >= need:
                log.add(runner.t, runner.state().pos)
                return HandoffCheck(True, runner.t, errors, "inside the tolerances")
    except MuJoCoWarning as exc:
        log.warning = str(exc)
        return HandoffCheck(False, runner.t, errors, f"simulation warning: {exc}")
    log.add(runner.t, runner.state().pos)
    worst = [k for k in ("pos", "yaw", "joints", "speed") if errors[k] > getattr(tol, k)]
    detail = ", ".join(f"{k} {errors[k]:.3f} > {getattr(tol, k)}" for k in worst)
    return HandoffCheck(False, runner.t, errors, f"not settled within {tol.settle} s: {detail}")
