"""One phase of the whole-body expert: a joint MINCO problem between two rest poses.

A phase moves the UAM from one :class:`~pipeline.planning.ik.RestPose` to
the next.  Base position (MINCO s = 4, 3-D), yaw (s = 2) and the three arm
joints (s = 2) share one set of piece durations and are optimised together
(paper, Sec. V-C: the flat output z = [p, psi, theta] of QuadHand's
whole-body planning), with free intermediate waypoints, the time weight,
the control effort and sampled penalties on the base speed, acceleration,
thrust, tilt, body and yaw rates, the joint limits and rates and the
whole-body clearance of every :class:`~.obstacles.CollisionGroup`.  Both
ends are rest states, so consecutive phases join with zero velocity,
acceleration and jerk (C^3 continuity of the base).  A *dwell* is a phase
that holds its pose for a given time (e.g. while the gripper closes).

After the solve, :func:`solve_phase` runs the dense feasibility check of
:mod:`.feasibility` against the untightened limits and the clearance of
every group (> 0: no contact in the planner's geometry); a failed check is
retried with heavier penalties and one more piece.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.constants import GRAVITY
from pipeline.expert.obstacles import CollisionGroup, GroupedCollisionPenalty
from pipeline.planning.bounds import ArmBounds, BaseBounds
from pipeline.planning.collision import sphere_centers
from pipeline.planning.feasibility import FeasibilityReport, check_feasibility
from pipeline.planning.ik import RestPose
from pipeline.planning.minco import Minco
from pipeline.planning.optimize import LbfgsOptions, Problem, TrajectorySpec
from pipeline.planning.penalties import arm_penalties, base_penalties
from pipeline.planning.poly import PolyTrajectory
from pipeline.robot.params import UAMParams


@dataclass(frozen=True)
class MotionLimits:
    """The base and arm limits of one phase (the dense check uses them as given)."""

    base: BaseBounds
    arm: ArmBounds

    def arm_tightened(self, fraction: float) -> ArmBounds:
        """Joint ranges shrunk by ``fraction`` of 0.1 rad and rates by ``fraction``."""
        a = self.arm
        return ArmBounds(
            tuple(v + 0.1 * fraction for v in a.lower),
            tuple(v - 0.1 * fraction for v in a.upper),
            tuple(v * (1.0 - fraction) for v in a.rate),
        )


@dataclass(frozen=True)
class MotionProfile:
    """Named limits of one kind of motion (free transit or fine motion at an object).

    Speeds in m/s, accelerations in m/s^2, angles in rad, rates in rad/s;
    ``joint_rate_fraction`` scales the arm's joint-rate limits.
    """

    v_max: float
    a_max: float
    tilt_max: float
    body_rate_max: float
    yaw_rate_max: float
    joint_rate_fraction: float

    def __post_init__(self) -> None:
        self.limits(UAMParams())  # BaseBounds / ArmBounds validate every field

    def limits(self, params: UAMParams, joint_margin: float = 0.02) -> MotionLimits:
        """The :class:`MotionLimits` of this profile for ``params`` (thrust from the rotors)."""
        base = BaseBounds.from_profile(params, self)
        arm = ArmBounds.from_limits(params.joint_limits, joint_margin, self.joint_rate_fraction)
        return MotionLimits(base, arm)


@dataclass(frozen=True)
class PhaseOptions:
    """Weights and solver settings of the phase problems."""

    time_weight: float = 20.0
    limit_weight: float = 1e4
    collision_weight: float = 1e5
    n_intervals: int = 12
    bound_safety: float = 0.08
    check_dt: float = 0.01
    retries: int = 2
    lbfgs: LbfgsOptions = field(default_factory=lambda: LbfgsOptions(rel_tol=1e-6, max_iter=400))

    def __post_init__(self) -> None:
        for name in ("time_weight", "limit_weight", "collision_weight", "check_dt"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"PhaseOptions.{name} must be positive, got {v!r}")
        if not (isinstance(self.retries, int) and self.retries >= 0):
            raise ValueError(f"PhaseOptions.retries must be an integer >= 0, got {self.retries!r}")


@dataclass(frozen=True, eq=False)
class PhaseSpec:
    """What one phase must do: rest pose to rest pose (or a dwell) under limits and groups."""

    name: str
    start: RestPose
    end: RestPose
    limits: MotionLimits
    groups: tuple[CollisionGroup, ...] = ()
    n_pieces: int = 1
    dwell: float | None = None  # hold ``start`` this long instead of moving

    def __post_init__(self) -> None:
        if not (isinstance(self.n_pieces, int) and self.n_pieces >= 1):
            raise ValueError(f"phase {self.name!r}: n_pieces must be an integer >= 1")
        if self.dwell is not None and not (math.isfinite(self.dwell) and self.dwell > 0):
            raise ValueError(f"phase {self.name!r}: dwell must be positive, got {self.dwell!r}")


@dataclass(frozen=True)
class GroupClearance:
    """Smallest clearance of one collision group over a phase (m, > 0 is free)."""

    group: str
    clearance: float
    time: float  # phase-local
    obstacle: str


@dataclass(frozen=True, eq=False)
class PhaseReport:
    """Dense feasibility of a phase, its clearances and what the optimiser did."""

    feasibility: FeasibilityReport
    clearances: tuple[GroupClearance, ...]
    iterations: int
    attempts: int
    message: str

    @property
    def ok(self) -> bool:
        return self.feasibility.ok and all(c.clearance > 0.0 for c in self.clearances)

    def problems(self) -> list[str]:
        """One line per violated limit or contact."""
        out = [
            f"{c.name} {c.worst:.4f} beyond {c.limit:.4f} at t={c.time:.2f}s"
            for c in self.feasibility.violated
        ]
        out += [
            f"{c.group} clearance {c.clearance:.4f} m to {c.obstacle} at t={c.time:.2f}s"
            for c in self.clearances
            if c.clearance <= 0.0
        ]
        return out


@dataclass(frozen=True, eq=False)
class PlannedPhase:
    """A solved phase on the plan's clock: starts at ``t0``, lasts ``duration``."""

    name: str
    t0: float
    base: PolyTrajectory  # 3-D, s = 4
    yaw: PolyTrajectory  # 1-D, s = 2
    arm: PolyTrajectory  # 3-D, s = 2
    start: RestPose
    end: RestPose
    report: PhaseReport

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t0) and self.t0 >= 0):
            raise ValueError(f"phase {self.name!r}: t0 must be finite and >= 0, got {self.t0!r}")
        for k, dim in (("base", 3), ("yaw", 1), ("arm", 3)):
            tr = getattr(self, k)
            if tr.dim != dim or not np.allclose(tr.durations, self.base.durations, rtol=1e-12):
                raise ValueError(f"phase {self.name!r}: {k} must be {dim}-D on the base's pieces")

    @property
    def duration(self) -> float:
        return self.base.total_duration


def _rest_states(pose: RestPose) -> dict[str, np.ndarray]:
    base = np.zeros((4, 3))
    base[0] = pose.pos
    arm = np.zeros((2, 3))
    arm[0] = pose.theta
    return {"base": base, "yaw": np.array([[pose.yaw], [0.0]]), "arm": arm}


def _initial_duration(spec: PhaseSpec) -> float:
    """A duration that respects the limits for a rest-to-rest septic/cubic (x 1.3)."""
    b, a = spec.limits.base, spec.limits.arm
    dist = float(np.linalg.norm(spec.end.pos - spec.start.pos))
    acc = min(b.a_max, GRAVITY * math.tan(b.tilt_max or 1.0))
    dq = np.abs(spec.end.theta - spec.start.theta) / np.asarray(a.rate)
    dyaw = abs(spec.end.yaw - spec.start.yaw) / (b.yaw_rate_max or 1.0)
    t = max(0.5, 2.2 * dist / b.v_max, math.sqrt(7.5 * dist / acc), 1.9 * float(dq.max()))
    return 1.3 * max(t, 1.9 * dyaw)


def _specs(spec: PhaseSpec, n: int) -> list[TrajectorySpec]:
    head, tail = _rest_states(spec.start), _rest_states(spec.end)
    frac = (np.arange(1, n) / n)[:, None]
    out = []
    for name, s in (("base", 4), ("yaw", 2), ("arm", 2)):
        q0 = head[name][0] + frac * (tail[name][0] - head[name][0])
        out.append(
            TrajectorySpec(name, s, head[name], tail[name], q0.reshape(n - 1, head[name].shape[1]))
        )
    return out


def _penalties(spec: PhaseSpec, params: UAMParams, opt: PhaseOptions, scale: float):
    pens = base_penalties(spec.limits.base.tightened(opt.bound_safety), opt.limit_weight * scale)
    pens += arm_penalties(spec.limits.arm_tightened(opt.bound_safety), opt.limit_weight * scale)
    if spec.groups:
        pens.append(GroupedCollisionPenalty(spec.groups, params, opt.collision_weight * scale))
    return pens


def _constant(pose: RestPose, duration: float) -> dict[str, PolyTrajectory]:
    st = _rest_states(pose)
    s = {"base": 4, "yaw": 2, "arm": 2}
    return {
        k: Minco.solve(s[k], st[k], st[k], np.zeros((0, st[k].shape[1])), [duration]).trajectory
        for k in st
    }


def _report(spec, trajs, params, opt, iterations, attempts, message) -> PhaseReport:
    base, yaw, arm = trajs["base"], trajs["yaw"], trajs["arm"]
    feas = check_feasibility(
        base, spec.limits.base, yaw=yaw, arm=arm, arm_bounds=spec.limits.arm, dt=opt.check_dt
    )
    t, (pos, acc) = base.sample(opt.check_dt, orders=(0, 2))
    yaw_v, theta = yaw.evaluate(t)[:, 0], arm.evaluate(t)
    cl, centres = [], sphere_centers(params, pos, acc, yaw_v, theta)
    for g in spec.groups:
        c, k, obstacle = g.clearance_at(params, centres)
        cl.append(GroupClearance(g.name, c, float(t[k]), obstacle))
    return PhaseReport(feas, tuple(cl), iterations, attempts, message)


def solve_phase(spec: PhaseSpec, params: UAMParams, opt: PhaseOptions, t0: float = 0.0):
    """Optimise (or hold, for a dwell) one phase; returns a :class:`PlannedPhase`.

    ``params`` must carry the spheres the groups index (see
    :func:`.obstacles.planning_params`).  Deterministic: no randomness.
    """
    if spec.dwell is not None:
        trajs = _constant(spec.start, spec.dwell)
        rep = _report(spec, trajs, params, opt, 0, 0, "dwell")
        return PlannedPhase(spec.name, t0, **trajs, start=spec.start, end=spec.start, report=rep)
    best = None
    for attempt in range(opt.retries + 1):
        n = spec.n_pieces + attempt
        problem = Problem(
            _specs(spec, n),
            np.full(n, _initial_duration(spec) / n),
            _penalties(spec, params, opt, 10.0**attempt),
            time_weight=opt.time_weight,
            n_intervals=opt.n_intervals,
        )
        res = problem.solve(opt.lbfgs)
        trajs = {k: m.trajectory for k, m in res.trajectories.items()}
        it, msg = res.report.iterations, res.report.message
        rep = _report(spec, trajs, params, opt, it, attempt + 1, msg)
        best = (trajs, rep)
        if rep.ok:
            break
    trajs, rep = best
    return PlannedPhase(spec.name, t0, **trajs, start=spec.start, end=spec.end, report=rep)
