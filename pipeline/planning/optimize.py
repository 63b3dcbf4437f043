"""L-BFGS driver and the multi-trajectory MINCO problem (GCOPTER's unconstrained form).

:class:`Problem` assembles the unconstrained cost GCOPTER minimises,

    C(q, tau) = rho sum_i T_i + sum_traj w_traj J_traj + sum_penalties w_p P_p,

for several named MINCO trajectories that share one set of durations
``T = T(tau)`` (:mod:`.timemap`), e.g. the base (s = 4, 3-D), the yaw
(s = 2, 1-D) and the arm (s = 2, 3-D) of the whole-body planner (paper,
Sec. V-C).  The variables are the free intermediate waypoints of every
trajectory and tau; the gradient is exact (energy and sampled penalties
chained through :func:`pipeline.planning.minco._propagate`).  With the numba
kernels on (:mod:`.jitswitch`), :meth:`Problem.cost_and_grad` runs the compiled
evaluation of :mod:`.fused` instead of the numpy code here, its reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from pipeline.planning import jitswitch
from pipeline.planning import minco as mc
from pipeline.planning.penalties import SampledPenalty
from pipeline.planning.poly import check_array, check_durations
from pipeline.planning.sampling import SampleGrid, integrate, power_tables, sample_hat, trapezoid
from pipeline.planning.timemap import duration_to_tau, tau_map

MIN_DURATION, MAX_DURATION = 1e-4, 1e4  # s; trial steps outside are rejected (infinite cost)
SEARCH_DURATIONS = (1e-3, 1e3)  # s; the box :meth:`Problem.solve` keeps the durations in


@dataclass(frozen=True)
class LbfgsOptions:
    """Stopping rule: relative cost decrease below ``rel_tol`` over ``past`` iterations."""

    rel_tol: float = 1e-5
    past: int = 3
    max_iter: int = 300
    memory: int = 16
    gtol: float = 1e-9

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rel_tol) and self.rel_tol > 0):
            raise ValueError(f"LbfgsOptions.rel_tol must be positive, got {self.rel_tol}")
        for name in ("past", "max_iter", "memory"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"LbfgsOptions.{name} must be >= 1")


@dataclass(frozen=True, eq=False)
class OptimizeReport:
    """What the driver did: final point and cost, iterations, evaluations, why it stopped."""

    x: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    converged: bool
    message: str


def lbfgs(fun: Callable, x0, options: LbfgsOptions = LbfgsOptions(), bounds=None) -> OptimizeReport:
    """Minimise ``fun(x) -> (cost, grad)`` with scipy's L-BFGS-B.

    Stops when ``(f_{k-past} - f_k) / max(|f_k|, 1e-12) < rel_tol`` (GCOPTER's
    ``past``/``delta`` criterion), at ``max_iter``, or on scipy's own tests;
    ``converged`` is true for the relative-decrease and the gradient tests
    only (not for a stalled line search).  ``bounds`` (a sequence of
    (low, high), None for unbounded) only keep trial steps sane: the
    problem's time variables are boxed to durations in [1 ms, 1000 s].
    """
    x0 = np.asarray(x0, dtype=float)
    if not np.all(np.isfinite(x0)):
        raise ValueError("initial guess contains NaN or inf")
    history: list[float] = []
    state = {"stopped": False}

    def callback(intermediate_result) -> None:
        history.append(float(intermediate_result.fun))
        if len(history) > options.past:
            f_old, f_new = history[-1 - options.past], history[-1]
            if (f_old - f_new) / max(abs(f_new), 1e-12) < options.rel_tol:
                state["stopped"] = True
                raise StopIteration

    opts = {
        "maxiter": options.max_iter,
        "maxcor": options.memory,
        "ftol": 0.0,
        "gtol": options.gtol,
    }
    res = minimize(
        fun, x0, jac=True, method="L-BFGS-B", callback=callback, options=opts, bounds=bounds
    )
    converged = bool(state["stopped"] or "PROJECTED GRADIENT" in str(res.message))
    message = "relative cost decrease below rel_tol" if state["stopped"] else str(res.message)
    return OptimizeReport(res.x, float(res.fun), int(res.nit), int(res.nfev), converged, message)


@dataclass(frozen=True, eq=False)
class TrajectorySpec:
    """One MINCO trajectory of a :class:`Problem`: order, boundary states, initial waypoints."""

    name: str
    s: int
    head: np.ndarray  # (s, m)
    tail: np.ndarray  # (s, m)
    waypoints: np.ndarray  # (N-1, m) initial guess
    energy_weight: float = 1.0
    fixed: tuple[int, ...] = ()  # indices of waypoints held at their initial value

    def __post_init__(self) -> None:
        mc.check_order(self.s)
        h = np.asarray(self.head, dtype=float)
        if h.ndim != 2 or h.shape[0] != self.s:
            raise ValueError(f"{self.name}: head must have shape ({self.s}, m), got {h.shape}")
        m = h.shape[1]
        object.__setattr__(self, "head", check_array(h, (self.s, m), f"{self.name}: head"))
        object.__setattr__(self, "tail", check_array(self.tail, (self.s, m), f"{self.name}: tail"))
        q = np.asarray(self.waypoints, dtype=float).reshape(-1, m)
        object.__setattr__(self, "waypoints", check_array(q, q.shape, f"{self.name}: waypoints"))
        w = self.energy_weight
        if not (math.isfinite(w) and w >= 0):
            raise ValueError(f"{self.name}: energy_weight must be finite and >= 0, got {w}")
        if any(not 0 <= i < q.shape[0] for i in self.fixed):
            raise ValueError(f"{self.name}: fixed waypoint indices {self.fixed} out of range")
        mask = np.ones(q.shape[0], dtype=bool)
        mask[list(self.fixed)] = False
        object.__setattr__(self, "_free", mask)

    @property
    def dim(self) -> int:
        return self.head.shape[1]

    @property
    def free(self) -> np.ndarray:
        """Boolean mask of the waypoints the optimiser moves."""
        return self._free

    @property
    def n_free(self) -> int:
        return int(self._free.sum())


@dataclass(frozen=True, eq=False)
class ProblemResult:
    """Optimised trajectories, durations, cost breakdown and worst sampled violations."""

    trajectories: dict[str, mc.Minco]
    durations: np.ndarray
    report: OptimizeReport
    costs: dict[str, float]
    violations: dict[str, float] = field(default_factory=dict)

    @property
    def worst_violation(self) -> float:
        return max(self.violations.values(), default=-math.inf)


class Problem:
    """Jointly optimise named MINCO trajectories with shared durations (see module doc)."""

    def __init__(
        self,
        specs: Sequence[TrajectorySpec],
        durations,
        penalties: Sequence[SampledPenalty] = (),
        time_weight: float = 1.0,
        n_intervals: int = 16,
        optimize_durations: bool = True,
    ) -> None:
        self.specs = {sp.name: sp for sp in specs}
        if len(self.specs) != len(specs) or not specs:
            raise ValueError("trajectory specs must be non-empty with unique names")
        self.durations0 = check_durations(durations)
        n = self.durations0.size
        for sp in specs:
            if sp.waypoints.shape[0] != n - 1:
                raise ValueError(
                    f"{sp.name}: {n} pieces need {n - 1} waypoints, got {sp.waypoints.shape[0]}"
                )
        if not (math.isfinite(time_weight) and time_weight >= 0):
            raise ValueError(f"time_weight must be finite and >= 0, got {time_weight}")
        SampleGrid(n_intervals)
        self.penalties = tuple(penalties)
        self.need: dict[str, int] = {}
        for p in self.penalties:
            for name, order in p.orders().items():
                if name not in self.specs:
                    raise ValueError(
                        f"{type(p).__name__} reads trajectory {name!r}, not in {list(self.specs)}"
                    )
                self.need[name] = max(self.need.get(name, 0), order)
        self.time_weight, self.n_intervals = float(time_weight), n_intervals
        self.optimize_durations = optimize_durations
        self.layouts = {sp.name: mc.layout(sp.s, n) for sp in specs}
        self._n_coef = {sp.name: 2 * sp.s for sp in specs}
        self._n_pow = max(*self._n_coef.values(), max(self.need.values(), default=0) + 2) + 1
        self._fused = None  # the FusedEvaluator, built on the first evaluation with kernels on

    @property
    def n_pieces(self) -> int:
        return self.durations0.size

    def initial_guess(self) -> np.ndarray:
        return self.pack({n: sp.waypoints for n, sp in self.specs.items()}, self.durations0)

    def pack(self, waypoints: Mapping[str, np.ndarray], durations) -> np.ndarray:
        """Flatten free waypoints (per spec, in order) and tau into one vector."""
        parts = [np.asarray(waypoints[n], float)[sp.free].ravel() for n, sp in self.specs.items()]
        if self.optimize_durations:
            parts.append(duration_to_tau(check_durations(durations, self.n_pieces)))
        return np.concatenate(parts)

    def unpack(self, x: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """(waypoints per trajectory, durations) of a variable vector."""
        waypoints, T, _ = self._unpack(np.asarray(x, dtype=float))
        return waypoints, T

    def _unpack(self, x: np.ndarray):
        """(waypoints, T, dT/dtau or None) of a variable vector."""
        out, k = {}, 0
        for n, sp in self.specs.items():
            size = sp.n_free * sp.dim
            if sp.fixed:
                q = sp.waypoints.copy()
                q[sp.free] = x[k : k + size].reshape(-1, sp.dim)
            else:
                q = x[k : k + size].reshape(-1, sp.dim)
            out[n], k = q, k + size
        if not self.optimize_durations:
            return out, self.durations0, None
        T, dT = tau_map(x[k:])
        return out, T, dT

    def _describe(self, idx: np.ndarray) -> str:
        """Name the variables at flat indices ``idx`` (first one only)."""
        k = int(idx[0])
        for n, sp in self.specs.items():
            size = sp.n_free * sp.dim
            if k < size:
                return f"free waypoint {k // sp.dim} of {n!r}"
            k -= size
        return f"time variable of piece {k}"

    def _forward(self, waypoints, T):
        """Solve every trajectory: ({name: (chat, lu, piv)}, T^k, T^-k tables)."""
        tp, tinv = power_tables(T, self._n_pow)
        sol = {}
        for n, sp in self.specs.items():
            tpn = tp[:, : 2 * sp.s]
            lu, piv = mc._factor(self.layouts[n], tpn)
            c = mc._solve(
                self.layouts[n], lu, piv, np.concatenate([sp.head, waypoints[n], sp.tail])
            )
            sol[n] = (c * tpn, lu, piv)
        return sol, tp, tinv

    def _penalty_terms(self, sol, T, tp, tinv, breakdown):
        """Sum of weighted penalties: (cost, dC/dc per trajectory, dC/dT)."""
        k = self.n_intervals
        samples = {n: sample_hat(sol[n][0], tinv, k, o + 2) for n, o in self.need.items()}
        values, grads = 0.0, {}
        for i, p in enumerate(self.penalties):
            v, gr = p.evaluate(samples)
            values = values + p.weight * v
            if breakdown is not None:
                wt = T[:, None] * trapezoid(k)[1]
                breakdown[f"penalty{i}:{type(p).__name__}"] = p.weight * float(np.vdot(wt, v))
            for n, by_order in gr.items():
                acc = grads.setdefault(n, {})
                for d, g in by_order.items():
                    acc[d] = acc[d] + p.weight * g if d in acc else p.weight * g
        return integrate(values, grads, samples, T, tp, tinv, k, self._n_coef), samples

    def _costs(self, sol, T, tp, tinv, breakdown: dict | None = None):
        """Total cost with dC/dc (m, N, 2s) per trajectory and partial dC/dT."""
        cost = self.time_weight * float(T.sum())
        g_t = np.full(T.size, self.time_weight)
        g_c = {}
        for n, sp in self.specs.items():
            j, gc, gt = mc._energy(sol[n][0], tp, tinv, sp.s)
            w = sp.energy_weight
            cost, g_c[n], g_t = cost + w * j, (gc if w == 1.0 else w * gc), g_t + w * gt
            if breakdown is not None:
                breakdown[f"energy:{n}"] = w * j
        if breakdown is not None:
            breakdown["time"] = self.time_weight * float(T.sum())
        if self.penalties:
            (c_p, gc_p, gt_p), _ = self._penalty_terms(sol, T, tp, tinv, breakdown)
            cost, g_t = cost + c_p, g_t + gt_p
            for n, g in gc_p.items():
                g_c[n] = g_c[n] + g
        return cost, g_c, g_t

    def cost_and_grad(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and exact gradient at the variable vector ``x`` (for :func:`lbfgs`).

        With the kernels on this is the compiled evaluation of :mod:`.fused`;
        the numpy code below is the reference it is tested against.
        """
        fused = self.fused_evaluator()
        if fused is not None:
            return fused(x)
        if not np.isfinite(x).all():
            raise ValueError(
                f"variables contain NaN or inf: {self._describe(np.flatnonzero(~np.isfinite(x)))}"
            )
        waypoints, T, dT = self._unpack(x)
        if not (np.all(T > MIN_DURATION) and np.all(T < MAX_DURATION)):  # False for NaN too
            return math.inf, np.zeros_like(x)  # a wild line-search step: make L-BFGS back off
        sol, tp, tinv = self._forward(waypoints, T)
        cost, g_c, g_t = self._costs(sol, T, tp, tinv)
        if not math.isfinite(cost):
            raise ValueError(f"cost is not finite ({cost}) at durations {T}")
        parts, g_total, n_wp = [], g_t, T.size - 1
        for n, sp in self.specs.items():
            chat, lu, piv = sol[n]
            g_fix, g_total = mc._propagate(self.layouts[n], lu, piv, chat, tinv, g_c[n], g_total)
            g_q = g_fix[:, sp.s : sp.s + n_wp].T
            parts.append((g_q[sp.free] if sp.fixed else g_q).ravel())
        if dT is not None:
            parts.append(g_total * dT)
        return cost, np.concatenate(parts)

    def __getstate__(self) -> dict:
        """Pickle and copy without the evaluator: its buffers and their views are rebuilt."""
        return {**self.__dict__, "_fused": None}

    def fused_evaluator(self):
        """The :class:`~.fused.FusedEvaluator` of this problem, or None on the numpy path."""
        if jitswitch.fused() is None:
            return None
        if self._fused is None:
            from pipeline.planning.fused import FusedEvaluator  # lazy: loads numba's kernels

            self._fused = FusedEvaluator(self, MIN_DURATION, MAX_DURATION)
        return self._fused

    def result_at(self, x: np.ndarray, report: OptimizeReport) -> ProblemResult:
        """Validated :class:`Minco` trajectories, cost breakdown and violations at ``x``."""
        waypoints, T = self.unpack(x)
        trajs = {
            n: mc.Minco.solve(sp.s, sp.head, sp.tail, waypoints[n], T)
            for n, sp in self.specs.items()
        }
        breakdown: dict[str, float] = {}
        sol, tp, tinv = self._forward(waypoints, T)
        self._costs(sol, T, tp, tinv, breakdown)
        samples = {
            n: sample_hat(sol[n][0], tinv, self.n_intervals, o + 2) for n, o in self.need.items()
        }
        viol = {
            f"penalty{i}:{type(p).__name__}": p.violation(samples)
            for i, p in enumerate(self.penalties)
        }
        return ProblemResult(trajs, T, report, breakdown, viol)

    def solve(self, options: LbfgsOptions = LbfgsOptions(), x0=None) -> ProblemResult:
        """Run :func:`lbfgs` from ``x0`` (default: the specs' waypoints and ``durations``)."""
        x0 = self.initial_guess() if x0 is None else np.asarray(x0, dtype=float)
        n_wp = x0.size - (self.n_pieces if self.optimize_durations else 0)
        lo, hi = duration_to_tau([SEARCH_DURATIONS[0], SEARCH_DURATIONS[1]])
        bounds = [(None, None)] * n_wp + [(float(lo), float(hi))] * (x0.size - n_wp)
        if self.optimize_durations:
            x0 = x0.copy()
            x0[n_wp:] = np.clip(x0[n_wp:], lo, hi)
        report = lbfgs(self.cost_and_grad, x0, options, bounds)
        return self.result_at(report.x, report)
