"""Measured-progress-aligned realization (MPAR) of asynchronous action chunks (paper, Sec. V).

When a chunk observed at ``t_o`` arrives at ``t_r``, :class:`Takeover` runs
every step of Sec. V-B/C:

1. :func:`schedule_handoff`: ``t_h = max(t_o + T_target, t_r + T_lead)``,
   restricted to the committed trajectory's valid horizon; the committed
   trajectory stays active until then.
2. :func:`predict_handoff` (eq. 2): the measured-minus-commanded residual at
   ``t_r`` propagated over ``t_h - t_r`` onto the command at ``t_h``.
3. :func:`align_phase` (eq. 3): the predicted state projected onto the fresh
   path inside ``W(s_nom)``, ``s_nom = t_h - t_o``; accepted only within the
   recovery bound and when it improves on ``s_nom``, else ``s_nom``.
   Nominal-time alignment (the ablation) skips this step.
4. :func:`search_bridge` (eq. 4 of the takeover): a C2 bridge from the exact
   active command state at ``t_h`` to ``q(s_join)``, matching the path's
   phase derivatives; candidates that break the base speed, acceleration,
   yaw-rate or joint-rate limits are rejected.
5. :class:`~pipeline.runtime.realization.realize.ProgressProblem` (eq. 5-6): the
   progress-parameterised MINCO realization of bridge and path suffix, then
   a dense feasibility check before commitment.  Without an admissible
   takeover the chunk is rejected and the committed trajectory stays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from pipeline.config.runtime_schema import BridgeConfig, ProjectionConfig, RuntimeConfig
from pipeline.data.encoding import WorldChunk
from pipeline.planning.feasibility import FeasibilityReport, check_feasibility
from pipeline.planning.poly import PolyTrajectory, deriv_factors
from pipeline.robot.state import wrap_angle
from pipeline.runtime.realization.clearance import with_clearance, with_envelope
from pipeline.runtime.realization.path import (
    ARM,
    DEFAULT_SCALES,
    POS,
    YAW,
    DisagreementScales,
    HandoffState,
    WholeBodyPath,
    disagreement,
    project,
)
from pipeline.runtime.realization.realize import Limits, ProgressProblem
from pipeline.runtime.realization.trajectory import CommandState, RealizedTrajectory


def schedule_handoff(t_o: float, t_r: float, active_end: float, t_target: float, t_lead: float):
    """t_h = max(t_o + T_target, t_r + T_lead), restricted to the committed trajectory."""
    t_h = max(t_o + t_target, t_r + t_lead)
    if active_end >= t_r + t_lead:
        t_h = min(t_h, active_end)
    return float(t_h)


@dataclass(frozen=True)
class MeasuredState:
    """The state estimate at t_r: a :class:`HandoffState` plus the base acceleration."""

    state: HandoffState
    acc: np.ndarray


def predict_handoff(
    measured: MeasuredState, cmd_r: CommandState, cmd_h: CommandState, dt_h: float
) -> HandoffState:
    """Eq. 2: the residual x_m(t_r) - x_c(t_r) propagated over dt_h onto x_c(t_h)."""
    m = measured.state
    dp, dv, da = m.pos - cmd_r.pos, m.vel - cmd_r.vel, measured.acc - cmd_r.acc
    dpsi = float(wrap_angle(m.yaw - cmd_r.yaw))
    dpsi_dot = m.yaw_rate - cmd_r.yaw_rate
    dth, dth_dot = m.theta - cmd_r.theta, m.theta_dot - cmd_r.theta_dot
    return HandoffState(
        pos=cmd_h.pos + dp + dv * dt_h + 0.5 * da * dt_h**2,
        vel=cmd_h.vel + dv + da * dt_h,
        yaw=float(cmd_h.yaw + dpsi + dpsi_dot * dt_h),
        yaw_rate=float(cmd_h.yaw_rate + dpsi_dot),
        theta=cmd_h.theta + dth + dth_dot * dt_h,
        theta_dot=cmd_h.theta_dot + dth_dot,
    )


@dataclass(frozen=True)
class Alignment:
    """The takeover phase chosen at one handoff and why."""

    s_nom: float
    s_hat: float  # the phase used (s_nom when the projection was not accepted)
    d_nom: float
    d_hat: float
    accepted: bool
    reason: str


def align_phase(
    path: WholeBodyPath,
    x_hat: HandoffState,
    s_nom: float,
    ps: ProjectionConfig,
    scales: DisagreementScales,
) -> Alignment:
    """Eq. 3 with its acceptance rule (module doc)."""
    s_nom_c = float(path.clip(s_nom))
    d_nom = float(disagreement(path, x_hat, np.array([s_nom_c]), scales)[0])
    s_hat, d_hat = project(path, x_hat, scales, s_nom - ps.back, s_nom + ps.ahead, ps.step)
    if d_hat > ps.max_disagreement:
        return Alignment(s_nom_c, s_nom_c, d_nom, d_hat, False, "outside the recovery bound")
    if not d_hat < (1.0 - ps.min_improvement) * d_nom:
        return Alignment(s_nom_c, s_nom_c, d_nom, d_hat, False, "no improvement on s_nom")
    return Alignment(s_nom_c, s_hat, d_nom, d_hat, True, "projected")


@dataclass(frozen=True, eq=False)
class Bridge:
    """An admissible C2 bridge: duration, join phase and its single polynomial pieces."""

    t_b: float
    s_join: float
    rate: float
    base: PolyTrajectory
    yaw: PolyTrajectory
    arm: PolyTrajectory


def _hermite(head: np.ndarray, tail: np.ndarray, t_b: float) -> PolyTrajectory:
    """The one polynomial piece of degree 2s - 1 matching s derivatives at both ends."""
    s = head.shape[0]
    n = 2 * s
    fac = deriv_factors(n)
    a = np.zeros((n, n))
    tp = t_b ** np.arange(n)
    for d in range(s):
        a[d, d] = fac[d, d]
        a[s + d, d:] = fac[d, d:] * tp[: n - d]
    coef = np.linalg.solve(a, np.concatenate([head, tail]))
    return PolyTrajectory(coef[None], np.array([t_b]))


def _join(path: WholeBodyPath, s_join: float) -> list[np.ndarray]:
    """q(s_join) and its first two phase derivatives."""
    return [path.evaluate(np.array([s_join]), d)[0] for d in range(3)]


def _base_piece(q, cmd: CommandState, t_b: float, r: float) -> PolyTrajectory:
    """The C2 (quintic) base bridge from the command onto ``q`` at progress rate ``r``."""
    tail = np.stack([q[0][POS], r * q[1][POS], r * r * q[2][POS]])
    return _hermite(np.stack([cmd.pos, cmd.vel, cmd.acc]), tail, t_b)


def _yaw_arm_pieces(q, cmd: CommandState, t_b: float, r: float):
    """The C1 (cubic) yaw and arm bridges from the command onto ``q`` at rate ``r``."""
    yaw = _hermite(np.array([[cmd.yaw], [cmd.yaw_rate]]), np.stack([q[0][YAW], r * q[1][YAW]]), t_b)
    arm = _hermite(np.stack([cmd.theta, cmd.theta_dot]), np.stack([q[0][ARM], r * q[1][ARM]]), t_b)
    return yaw, arm


def _bridge_pieces(path: WholeBodyPath, cmd: CommandState, s_join: float, t_b: float, r: float):
    """C2 base (quintic) and C1 yaw/arm (cubic) bridges from the command onto q(s_join)."""
    q = _join(path, s_join)
    return (_base_piece(q, cmd, t_b, r), *_yaw_arm_pieces(q, cmd, t_b, r))


def _grid(piece: PolyTrajectory, dt: float) -> np.ndarray:
    return np.arange(0.0, piece.total_duration + 1e-9, dt)


def _base_ok(base: PolyTrajectory, limits: Limits, dt: float) -> bool:
    t = _grid(base, dt)
    vel, acc = base.evaluate(t, 1), base.evaluate(t, 2)
    b = limits.base
    return not (np.max((vel * vel).sum(1)) > b.v_max**2 or np.max((acc * acc).sum(1)) > b.a_max**2)


def _yaw_arm_ok(yaw: PolyTrajectory, arm: PolyTrajectory, limits: Limits, dt: float) -> bool:
    t = _grid(yaw, dt)
    b = limits.base
    if b.yaw_rate_max is not None and np.max(np.abs(yaw.evaluate(t, 1))) > b.yaw_rate_max:
        return False
    return bool(np.all(np.abs(arm.evaluate(t, 1)) <= np.asarray(limits.arm.rate)))


def search_bridge(
    path: WholeBodyPath, cmd: CommandState, s_from: float, bs: BridgeConfig, limits: Limits
) -> Bridge | None:
    """The shortest admissible bridge from the command at t_h onto the path (module doc).

    Candidates are tried in order, durations first; the yaw and arm pieces of one are
    built only once its base piece keeps the limits (most candidates fail there)."""
    for t_b in bs.durations:
        for rate in bs.rates:
            s_join = max(s_from + rate * t_b, path.s0)
            if s_join > path.s_end - bs.min_suffix:
                continue
            q = _join(path, s_join)
            base = _base_piece(q, cmd, t_b, rate)
            if not _base_ok(base, limits, bs.check_dt):
                continue
            yaw, arm = _yaw_arm_pieces(q, cmd, t_b, rate)
            if _yaw_arm_ok(yaw, arm, limits, bs.check_dt):
                return Bridge(t_b, s_join, rate, base, yaw, arm)
    return None


@dataclass(frozen=True, eq=False)
class TakeoverResult:
    """What one arriving chunk led to (accepted with its trajectory, or rejected and why)."""

    accepted: bool
    reason: str
    t_h: float
    s_nom: float
    s_tilde: float | None
    path: WholeBodyPath
    alignment: Alignment | None = None
    bridge: Bridge | None = None
    trajectory: RealizedTrajectory | None = None
    feasibility: FeasibilityReport | None = None
    unsafe: bool = False  # committed although the dense check failed (check disabled)
    realize_ms: float = 0.0
    iterations: int = 0


class Takeover:
    """MPAR (``align=True``) or the nominal-time ablation (``align=False``), same realization."""

    def __init__(
        self,
        settings: RuntimeConfig,
        opt_limits: Limits,
        check_limits: Limits,
        *,
        align: bool = True,
        scales: DisagreementScales = DEFAULT_SCALES,
    ) -> None:
        self.settings, self.opt_limits, self.check_limits = settings, opt_limits, check_limits
        self.align, self.scales = align, scales
        self.spheres = check_limits.spheres

    @property
    def name(self) -> str:
        return "mpar" if self.align else "nominal_time"

    def __call__(
        self, chunk: WorldChunk, t_o: float, t_r: float, measured: MeasuredState, active
    ) -> TakeoverResult:
        start = time.perf_counter()
        st = self.settings
        t_h = schedule_handoff(t_o, t_r, active.t_end, st.t_target, st.t_lead)
        cmd_r, cmd_h = active.command(t_r), active.command(t_h)
        path = WholeBodyPath.from_chunk(chunk, t_obs=t_o, yaw_near=cmd_h.yaw)
        s_nom = t_h - t_o

        def done(**kw) -> TakeoverResult:
            ms = 1e3 * (time.perf_counter() - start)
            return TakeoverResult(t_h=t_h, s_nom=s_nom, path=path, realize_ms=ms, **kw)

        if s_nom > path.s_end - st.bridge.min_suffix:
            return done(accepted=False, reason="chunk expired before the handoff", s_tilde=None)
        alignment = None
        s_tilde = float(path.clip(s_nom))
        if self.align:
            x_hat = predict_handoff(measured, cmd_r, cmd_h, t_h - t_r)
            alignment = align_phase(path, x_hat, s_nom, st.projection, self.scales)
            s_tilde = alignment.s_hat
        bridge = search_bridge(path, cmd_h, s_tilde, st.bridge, self.opt_limits)
        if bridge is None:
            return done(
                accepted=False, reason="no admissible bridge", s_tilde=s_tilde, alignment=alignment
            )

        def bridged(**kw) -> TakeoverResult:  # every outcome from here on has its bridge
            return done(s_tilde=s_tilde, alignment=alignment, bridge=bridge, **kw)

        problem = ProgressProblem(
            path, cmd_h, s_tilde, bridge.s_join, bridge.t_b, self.opt_limits, st.realize
        )
        try:
            real = problem.solve()
        except ValueError as exc:  # ill-conditioned durations and the like: no takeover
            return bridged(accepted=False, reason=f"realization failed: {exc}")
        lim = self.check_limits
        report = check_feasibility(
            real.base, lim.base, yaw=real.yaw, arm=real.arm, arm_bounds=lim.arm, dt=st.check_dt
        )
        report = with_clearance(
            report,
            self.spheres,
            lim.scene,
            real.base,
            real.yaw,
            lim.clearance.margin,
            st.cull_distance,
        )
        report = with_envelope(
            report, lim.envelope, real.base, real.yaw, real.arm, st.cull_distance
        )
        if st.check_before_commit and not report.ok:
            return bridged(
                accepted=False,
                reason=f"dense check: {report.summary()}",
                feasibility=report,
                iterations=real.iterations,
            )
        knots = np.concatenate([[0.0], np.cumsum(real.durations)])
        traj = RealizedTrajectory(
            real.base,
            real.yaw,
            real.arm,
            t_h,
            knots,
            real.phases,
            path,
            grip_before=cmd_h.grip,
            first_waypoint=RealizedTrajectory.waypoints_passed(path, float(real.phases[0])),
        )
        return bridged(
            accepted=True,
            reason="committed",
            trajectory=traj,
            feasibility=report,
            unsafe=not report.ok,
            iterations=real.iterations,
        )


def post_hoc_phase(
    path: WholeBodyPath,
    measured: HandoffState,
    scales: DisagreementScales,
    prefer: float | None = None,
    tie: float = 0.02,
    step: float = 0.005,
) -> float:
    """s*_h of eq. 4: the measured state at t_h projected onto the whole path.

    Where the path stands still (hover, gripper closing) D is flat in s and its
    argmin is arbitrary; among the phases within ``tie`` of the minimum of D the
    one closest to ``prefer`` (the method-independent nominal phase s_nom) is
    taken, so a stationary stretch does not show up as a phase error.
    """
    grid = np.linspace(path.s0, path.s_end, int(np.ceil((path.s_end - path.s0) / step)) + 1)
    d = disagreement(path, measured, grid, scales)
    s_min, d_min = project(path, measured, scales, step=step)
    if prefer is None:
        return s_min
    near = grid[d <= d_min + tie]
    if near.size == 0:
        return s_min
    best = float(near[int(np.argmin(np.abs(near - prefer)))])
    return best if abs(best - prefer) < abs(s_min - prefer) else s_min
