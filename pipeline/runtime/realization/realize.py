"""Progress-parameterised MINCO realization of a VLA path suffix (paper, Sec. V-C, eq. 5-6).

The executable flat output ``z(t) = [p(t), psi(t), theta(t)]`` is one joint
MINCO problem (:class:`pipeline.planning.optimize.Problem`): base position
with s = 4, yaw and each arm joint with s = 2, all sharing the durations.
Its pieces are

    bridge (T_b)  |  M tracking intervals (T_1..T_M)  |  a final interval to rest,

with the head fixed to the active command state at the handoff and the tail
at rest at ``q(s_K)``.  The vertex phases are

    s_i = s_join + (s_K - s_join) rho sum_{j<=i} pi_j,  pi = softmax([eta, 0]),
    rho = sigmoid(eta_rho)                                              (eq. 5)

so ``s_join < s_1 < ... < s_M < s_K`` for any (eta, eta_rho).  Inside a
tracking interval the phase runs linearly in time from one vertex phase to
the next.  The objective (eq. 6) is

* J_smooth: MINCO control effort of each trajectory plus a time weight;
* J_cont (:class:`PathTracking`): the time integral of the cross-track error
  of the base (weighted above the along-track error, the tangent from
  ``p'(s)``), the yaw error and the joint errors against ``q(s(t))``;
* J_prog (:func:`progress_cost`): rate distortion ``(ds/dt - 1)^2``, rate
  variation between intervals, anti-stagnation below a minimum rate and a
  reach term ``(1 - rho)^2``;
* J_feas: the planner's sampled limit penalties (speed, acceleration, thrust,
  tilt, body rate, yaw rate, joint position and rate) and collision: the
  base body against the static scene and, where the limits carry the
  skill's :class:`~pipeline.runtime.realization.envelope.SkillEnvelope`, the whole
  body (links, gripper, held object) against the envelope's groups.

Every gradient is exact (finite-difference tests in
``tests/runtime/realization/test_realize.py``).  The bridge piece is not tracked: it only
establishes the continuous takeover, as the paper says.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.config.runtime_schema import RealizeConfig
from pipeline.expert.obstacles import GroupedCollisionPenalty
from pipeline.planning import jitswitch
from pipeline.planning import minco as mc
from pipeline.planning.bounds import ArmBounds, BaseBounds, ClearanceBounds
from pipeline.planning.collision import CollisionPenalty, sphere_centers
from pipeline.planning.optimize import (
    SEARCH_DURATIONS,
    LbfgsOptions,
    Problem,
    TrajectorySpec,
    lbfgs,
)
from pipeline.planning.penalties import SampledPenalty, arm_penalties, base_penalties
from pipeline.planning.sampling import trapezoid
from pipeline.planning.sdf import SceneGeometry
from pipeline.planning.timemap import duration_to_tau, tau_map
from pipeline.robot.params import UAMParams
from pipeline.runtime.realization.clearance import BodySpheres, group_clearance, obstacle_subset
from pipeline.runtime.realization.envelope import SkillEnvelope
from pipeline.runtime.realization.path import ARM, POS, YAW, WholeBodyPath
from pipeline.runtime.realization.trajectory import CommandState


@dataclass(frozen=True, eq=False)
class Limits:
    """The runtime's limits for J_feas and the dense check; collision optional."""

    base: BaseBounds
    arm: ArmBounds
    params: UAMParams  # collision spheres: the ones MPAR checks (e.g. the body's)
    scene: SceneGeometry | None = None
    clearance: ClearanceBounds = field(default_factory=lambda: ClearanceBounds(0.03))
    envelope: SkillEnvelope | None = None  # whole-body groups of the skill (arm kinematics)

    @functools.cached_property
    def spheres(self):
        """The :class:`~pipeline.runtime.realization.clearance.BodySpheres` of ``params``."""
        return BodySpheres(self.params)


def _reference_samples(path, head: CommandState, s_join: float, n: int = 24):
    """(pos, yaw, theta) of the head and ``n`` phases of the path suffix from ``s_join``."""
    q = path.evaluate(np.linspace(s_join, path.s_end, n), 0)
    return (
        np.concatenate([head.pos[None], q[:, POS]]),
        np.concatenate([[head.yaw], q[:, 3]]),
        np.concatenate([head.theta[None], q[:, ARM]]),
    )


def _near_groups(path, head: CommandState, s_join: float, envelope, within: float):
    """The envelope's groups cut to the obstacles the reference comes within ``within`` m of
    (their margin added); groups with none that close are left out (see _near_obstacles)."""
    pos, yaw, theta = _reference_samples(path, head, s_join)
    centres = sphere_centers(envelope.params, pos, np.zeros_like(pos), yaw, theta)
    radii = np.array([sp.radius for sp in envelope.params.collision_spheres])
    out = []
    for g in envelope.groups:
        keep = np.flatnonzero(group_clearance(g, centres, radii)[1] < g.margin + within)
        if keep.size:
            out.append(replace(g, scene=obstacle_subset(g.scene, keep)))
    return tuple(out)


def clear_pose(envelope, pos, yaw: float, theta, iters: int = 8, tol: float = 1e-4):
    """The base position ``pos`` moved (arm and yaw kept) until the hover pose keeps every
    envelope margin: each step moves it along the outward normal of the worst
    violation by its depth.  Returns ``pos`` itself where nothing is violated."""
    pos = np.asarray(pos, float)
    theta = np.asarray(theta, float)
    for _ in range(iters):
        centres = sphere_centers(envelope.params, pos, np.zeros(3), yaw, theta)
        worst, normal = tol, None
        for g in envelope.groups:
            d, grad = g.scene.signed_distance_and_grad(centres[list(g.spheres)])
            radii = np.array([envelope.params.collision_spheres[i].radius for i in g.spheres])
            deficit = g.margin + radii[:, None] - d  # (S, O)
            k = np.unravel_index(int(np.argmax(deficit)), deficit.shape)
            if deficit[k] > worst:
                worst, normal = float(deficit[k]), grad[k]
        if normal is None:
            return pos
        pos = pos + (worst + tol) * normal / max(float(np.linalg.norm(normal)), 1e-9)
    return pos


def _near_obstacles(path, head: CommandState, s_join: float, limits: Limits, within: float):
    """The obstacles the head or the path suffix comes within ``within`` m of (clearance).

    The collision term is a hinge, zero (with a zero gradient) wherever the clearance
    exceeds the margin; pricing it only for the obstacles the reference comes close to
    keeps each evaluation cheap (its cost grows with the obstacle count), and the dense
    check before commitment still tests every sample against every obstacle.  None when
    no obstacle is that close.
    """
    scene = limits.scene
    if scene is None or not scene.n_obstacles:
        return None
    pos, yaw, _ = _reference_samples(path, head, s_join)
    per_o = limits.spheres.clearance(scene, pos, np.zeros_like(pos), yaw).min(axis=(0, 1))
    keep = np.flatnonzero(per_o < limits.clearance.margin + within)
    if not keep.size:
        return None
    return obstacle_subset(scene, keep)


class PathTracking(SampledPenalty):
    """J_cont on trajectories base/yaw/arm against ``path`` at the current vertex phases.

    Before each evaluation :meth:`set_phases` gives the phase of every piece
    boundary (``phases``, N + 1) and the current durations; after it,
    ``grad_phases`` holds dJ/dphases (the trapezoid weights and durations
    included).  Pieces where ``tracked`` is False (the bridge) cost nothing.
    """

    def __init__(self, path: WholeBodyPath, w: RealizeConfig, tracked: np.ndarray, k_int: int):
        self.path, self.weight = path, 1.0
        self.w_ct, self.w_at = float(w.cross_track), float(w.along_track)
        self.w_yaw, self.w_arm = float(w.yaw), float(w.joint)
        self.tracked = np.asarray(tracked, bool)
        self.alpha, self.wts = trapezoid(k_int)
        self.phases = self.durations = self.grad_phases = None

    def orders(self) -> dict[str, int]:
        return {"base": 0, "yaw": 0, "arm": 0}

    def set_phases(self, phases: np.ndarray, durations: np.ndarray) -> None:
        self.phases, self.durations = np.asarray(phases, float), np.asarray(durations, float)

    def _terms(self, samples):
        a = self.alpha[None, :]
        s = self.phases[:-1, None] + a * np.diff(self.phases)[:, None]  # (N, K+1)
        q, dq, ddq = (self.path.evaluate(s, d) for d in (0, 1, 2))
        z = np.concatenate([samples["base"][0], samples["yaw"][0], samples["arm"][0]], axis=-1)
        e = z - q
        mask = self.tracked[:, None, None]
        return s, dq, ddq, np.where(mask, e, 0.0)

    def evaluate(self, samples):
        if jitswitch.kernels() is not None:
            return self._evaluate_jit(samples)
        _, dq, ddq, e = self._terms(samples)
        ep, dp, ddp = e[..., POS], dq[..., POS], ddq[..., POS]
        eps2 = 1e-4
        n = np.sqrt((dp * dp).sum(-1) + eps2)[..., None]
        tan = dp / n
        proj = (tan * ep).sum(-1, keepdims=True)
        dw = self.w_ct - self.w_at
        f = self.w_ct * (ep * ep).sum(-1) - dw * proj[..., 0] ** 2
        f += self.w_yaw * e[..., YAW][..., 0] ** 2 + self.w_arm * (e[..., ARM] ** 2).sum(-1)
        g_p = 2 * self.w_ct * ep - 2 * dw * proj * tan
        g_yaw = 2 * self.w_yaw * e[..., YAW]
        g_arm = 2 * self.w_arm * e[..., ARM]
        # d f / d s at each node: e moves by -q'(s), the tangent by its phase derivative
        dtan = ddp / n - dp * ((dp * ddp).sum(-1, keepdims=True) / n**3)
        df_ds = -(g_p * dp).sum(-1) - 2 * dw * proj[..., 0] * (ep * dtan).sum(-1)
        df_ds -= (g_yaw * dq[..., YAW]).sum(-1) + (g_arm * dq[..., ARM]).sum(-1)
        df_ds = np.where(self.tracked[:, None], df_ds, 0.0)
        wt = self.durations[:, None] * self.wts[None, :] * df_ds  # (N, K+1)
        g = np.zeros(self.phases.size)
        g[:-1] += (wt * (1.0 - self.alpha)[None, :]).sum(1)
        g[1:] += (wt * self.alpha[None, :]).sum(1)
        self.grad_phases = g
        return f, {"base": {0: g_p}, "yaw": {0: g_yaw}, "arm": {0: g_arm}}

    def _evaluate_jit(self, samples):
        from pipeline.runtime.realization._tracking_jit import track_eval  # lazy: loads numba

        base, yaw, arm = samples["base"][0], samples["yaw"][0], samples["arm"][0]
        f = np.empty(base.shape[:2])
        g_p, g_yaw, g_arm = np.empty_like(base), np.empty_like(yaw), np.empty_like(arm)
        self.grad_phases = np.empty(self.phases.size)
        track_eval(
            self.phases,
            self.durations,
            self.tracked,
            self.alpha,
            self.wts,
            self.path.s,
            self.path._c,
            np.ascontiguousarray(base),
            np.ascontiguousarray(yaw),
            np.ascontiguousarray(arm),
            self.w_ct,
            self.w_at,
            self.w_yaw,
            self.w_arm,
            f,
            g_p,
            g_yaw,
            g_arm,
            self.grad_phases,
        )
        return f, {"base": {0: g_p}, "yaw": {0: g_yaw}, "arm": {0: g_arm}}

    def violation(self, samples) -> float:
        _, _, _, e = self._terms(samples)
        return float(np.max(np.linalg.norm(e[..., POS], axis=-1)))


def vertex_phases(eta: np.ndarray, eta_rho: float, s_join: float, s_end: float):
    """(phases s_1..s_M, c = cumsum(pi), pi, rho) of eq. 5."""
    z = np.concatenate([np.asarray(eta, float), [0.0]])
    z = np.exp(z - z.max())
    pi = z / z.sum()
    rho = 1.0 / (1.0 + math.exp(-float(eta_rho)))
    c = np.cumsum(pi)
    return s_join + (s_end - s_join) * rho * c, c, pi, rho


def vertex_phases_grad(g_phi: np.ndarray, c, pi, rho, s_join, s_end):
    """Chain dJ/ds_i (M,) to (dJ/deta (M-1,), dJ/deta_rho) through eq. 5."""
    span = s_end - s_join
    g_rho = float(span * (g_phi * c).sum())
    # dc_i/dz_k = [k <= i] pi_k - c_i pi_k
    m = pi.size
    lower = np.tril(np.ones((m, m)))  # lower[i, k] = [k <= i]
    dc = lower * pi[None, :] - c[:, None] * pi[None, :]
    g_z = span * rho * (g_phi @ dc)
    return g_z[:-1], g_rho * rho * (1.0 - rho)


def progress_cost(phi_all: np.ndarray, T: np.ndarray, rho: float, w: RealizeConfig):
    """J_prog on the tracking intervals: (cost, dJ/dphi_all, dJ/dT, dJ/drho).

    ``phi_all`` = [s_join, s_1, .., s_M] and ``T`` their M interval durations.
    """
    d = np.diff(phi_all)
    r = d / T
    cost = w.rate * float(((r - 1.0) ** 2).sum())
    g_r = 2 * w.rate * (r - 1.0)
    if r.size > 1:
        dr = np.diff(r)
        cost += w.rate_variation * float((dr**2).sum())
        g_r[1:] += 2 * w.rate_variation * dr
        g_r[:-1] -= 2 * w.rate_variation * dr
    short = np.maximum(w.min_rate - r, 0.0)
    cost += w.stagnation * float((short**2).sum())
    g_r -= 2 * w.stagnation * short
    cost += w.reach * (1.0 - rho) ** 2
    g_rho = -2 * w.reach * (1.0 - rho)
    g_d = g_r / T
    g_T = -g_r * d / T**2
    g_phi = np.zeros(phi_all.size)
    g_phi[1:] += g_d
    g_phi[:-1] -= g_d
    return cost, g_phi, g_T, g_rho


@dataclass(frozen=True, eq=False)
class Realization:
    """The optimised trajectories with their durations and vertex phases."""

    base: object  # PolyTrajectory
    yaw: object
    arm: object
    durations: np.ndarray  # (M + 2,)
    phases: np.ndarray  # piece-boundary phases [s_start, s_join, s_1..s_M, s_K]
    cost: float
    iterations: int
    converged: bool


class ProgressProblem:
    """The realization problem of one takeover (module doc); :meth:`solve` runs L-BFGS."""

    def __init__(
        self,
        path: WholeBodyPath,
        head: CommandState,
        s_start: float,
        s_join: float,
        t_bridge: float,
        limits: Limits,
        weights: RealizeConfig,
    ) -> None:
        m = weights.intervals
        if not path.s0 - 1e-9 <= s_join < path.s_end:
            raise ValueError(f"s_join {s_join:.3f} outside the path [{path.s0}, {path.s_end}]")
        self.path, self.w, self.m = path, weights, m
        self.s_start, self.s_join, self.s_end = float(s_start), float(s_join), path.s_end
        self.eta_rho0 = 2.0
        phi, *_ = vertex_phases(np.zeros(m - 1), self.eta_rho0, s_join, self.s_end)
        wp = path.evaluate(np.concatenate([[s_join], phi]), 0)  # (M + 1, 7)
        tail_q = path.evaluate(np.array([self.s_end]), 0)[0]
        # the rest at the end is fixed: its joints inside the (tightened) limits, its pose
        # clear of the envelope, or no penalty could make the realization feasible there
        tail_q[ARM] = np.clip(tail_q[ARM], limits.arm.lower, limits.arm.upper)
        if limits.envelope is not None:
            tail_q[POS] = clear_pose(limits.envelope, tail_q[POS], tail_q[YAW][0], tail_q[ARM])
        T0 = np.concatenate(
            [
                [t_bridge],
                np.diff(np.concatenate([[s_join], phi])),
                [self.s_end - phi[-1] + weights.final_rest],
            ]
        )

        def rest(x, s):
            out = np.zeros((s, x.size))
            out[0] = x
            return out

        specs = [
            TrajectorySpec(
                "base",
                4,
                np.stack([head.pos, head.vel, head.acc, head.jerk]),
                rest(tail_q[POS], 4),
                wp[:, POS],
                weights.energy,
            ),
            TrajectorySpec(
                "yaw",
                2,
                np.array([[head.yaw], [head.yaw_rate]]),
                rest(tail_q[YAW], 2),
                wp[:, YAW],
                weights.energy,
            ),
            TrajectorySpec(
                "arm",
                2,
                np.stack([head.theta, head.theta_dot]),
                rest(tail_q[ARM], 2),
                wp[:, ARM],
                weights.energy,
            ),
        ]
        tracked = np.ones(m + 2, bool)
        tracked[0] = False
        self.tracking = PathTracking(path, weights, tracked, weights.n_intervals)
        pens: list[SampledPenalty] = [self.tracking]
        pens += base_penalties(limits.base, weights.limits)
        pens += arm_penalties(limits.arm, weights.limits)
        near = _near_obstacles(path, head, s_join, limits, weights.activation)
        self.collision_active = near is not None
        if near is not None:
            pens.append(
                CollisionPenalty(near, limits.params, limits.clearance, weight=weights.collision)
            )
        groups = ()
        if limits.envelope is not None:
            groups = _near_groups(path, head, s_join, limits.envelope, weights.activation)
        if groups:
            pens.append(
                GroupedCollisionPenalty(groups, limits.envelope.params, weight=weights.collision)
            )
        self.collision_active = self.collision_active or bool(groups)
        self.problem = Problem(specs, T0, pens, weights.time, weights.n_intervals)
        self.x0 = np.concatenate([self.problem.initial_guess(), np.zeros(m - 1), [self.eta_rho0]])

    def _split(self, x: np.ndarray):
        n_ext = self.m
        return x[:-n_ext], x[-n_ext:-1], float(x[-1])

    def phases(self, x: np.ndarray) -> np.ndarray:
        """Piece-boundary phases [s_join, s_join, s_1..s_M, s_K] (bridge: constant s_join)."""
        _, eta, eta_rho = self._split(x)
        phi, *_ = vertex_phases(eta, eta_rho, self.s_join, self.s_end)
        return np.concatenate([[self.s_join, self.s_join], phi, [self.s_end]])

    def cost_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        xp, eta, eta_rho = self._split(x)
        m, n = self.m, self.problem.n_pieces
        phi, c, pi, rho = vertex_phases(eta, eta_rho, self.s_join, self.s_end)
        T, dT = tau_map(xp[-n:])
        self.tracking.set_phases(np.concatenate([[self.s_join, self.s_join], phi, [self.s_end]]), T)
        cost, g = self.problem.cost_and_grad(xp)
        if not math.isfinite(cost):
            return cost, np.zeros_like(x)
        g_track = self.tracking.grad_phases[2 : 2 + m]
        out = np.empty(x.size)
        out[: g.size] = g
        if jitswitch.kernels() is not None:
            # lazy: loads numba
            from pipeline.runtime.realization._tracking_jit import progress_eval

            w = self.w
            g_T, g_eta = np.empty(m), np.empty(m - 1)
            c_p, g_eta_rho = progress_eval(
                eta,
                eta_rho,
                self.s_join,
                self.s_end,
                T[1 : m + 1],
                g_track,
                w.rate,
                w.rate_variation,
                w.stagnation,
                w.min_rate,
                w.reach,
                g_T,
                g_eta,
            )
        else:
            phi_all = np.concatenate([[self.s_join], phi])
            c_p, g_phi_all, g_T, g_rho = progress_cost(phi_all, T[1 : m + 1], rho, self.w)
            g_eta, g_eta_rho = vertex_phases_grad(
                g_track + g_phi_all[1:], c, pi, rho, self.s_join, self.s_end
            )
            g_eta_rho += g_rho * rho * (1.0 - rho)
        out[g.size - n + 1 : g.size - n + 1 + m] += g_T * dT[1 : m + 1]
        out[g.size : g.size + m - 1] = g_eta
        out[-1] = g_eta_rho
        return cost + c_p, out

    def solve(self) -> Realization:
        n_var = self.x0.size
        n = self.problem.n_pieces
        lo, hi = duration_to_tau([SEARCH_DURATIONS[0], SEARCH_DURATIONS[1]])
        bounds = [(None, None)] * n_var
        start = n_var - self.m - n
        for i in range(start, start + n):
            bounds[i] = (float(lo), float(hi))
        for i in range(n_var - self.m, n_var):
            bounds[i] = (-8.0, 8.0)
        opts = LbfgsOptions(rel_tol=self.w.rel_tol, max_iter=self.w.max_iter, memory=10)
        report = lbfgs(self.cost_and_grad, self.x0, opts, bounds)
        xp, _, _ = self._split(report.x)
        waypoints, T = self.problem.unpack(xp)
        tr = {
            n: mc.Minco.solve(sp.s, sp.head, sp.tail, waypoints[n], T).trajectory
            for n, sp in self.problem.specs.items()
        }
        phases = self.phases(report.x)
        phases[0] = self.s_start
        return Realization(
            tr["base"],
            tr["yaw"],
            tr["arm"],
            T,
            phases,
            float(report.cost),
            report.iterations,
            report.converged,
        )

    def breakdown(self, x: np.ndarray) -> dict[str, float]:
        """Cost of each term at ``x`` (diagnostics; the numpy reference path)."""
        xp, _, _ = self._split(x)
        n = self.problem.n_pieces
        self.tracking.set_phases(self.phases(x), tau_map(xp[-n:])[0])
        costs: dict[str, float] = {}
        waypoints, T, _ = self.problem._unpack(xp)
        sol, tp, tinv = self.problem._forward(waypoints, T)
        self.problem._costs(sol, T, tp, tinv, costs)
        return costs
