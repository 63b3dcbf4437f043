"""Sampled constraint penalties for MINCO (T-RO 2022's time integrals; the paper's J_feas).

Each penalty maps the sampled derivatives of one or more named
trajectories to per-sample costs ``f_ij`` and their gradients; the
trapezoid integral and the chain rule to (coefficients, durations) live in
:mod:`.sampling`, and :meth:`SampledPenalty.cost_and_grad` returns
``(cost, dC/dcoeffs per trajectory, dC/dT)`` so that the result composes
with :meth:`pipeline.planning.minco.Minco.propagate_grad`.

Violations follow GCOPTER: a limit ``|v| <= v_max`` is written on squares,
``g = |v|^2 - v_max^2``, and priced by a smooth penalty function of g.
Thrust and tilt come from differential flatness
(:mod:`pipeline.robot.flatness`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.planning.bounds import ArmBounds, BaseBounds
from pipeline.planning.poly import PolyTrajectory
from pipeline.planning.polytope import Polyhedron
from pipeline.planning.sampling import SampleGrid, integrate, power_tables, sample_hat
from pipeline.robot import flatness

Grads = dict[str, dict[int, np.ndarray]]


@dataclass(frozen=True)
class SmoothL1:
    """GCOPTER's smoothed L1: 0 below 0, cubic on [0, mu], then x - mu/2 (C2)."""

    mu: float = 1e-2

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mu) and self.mu > 0):
            raise ValueError(f"SmoothL1.mu must be positive and finite, got {self.mu}")

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if x.size == 0 or x.max() <= 0.0:  # the common case: every sample satisfies the limit
            z = np.zeros_like(x)
            return z, z
        mu = self.mu
        r = np.clip(x * (1.0 / mu), 0.0, 1.0)  # cubic part in r = x / mu, saturated at 1
        r2 = r * r
        df = r2 * (3.0 - 2.0 * r)  # = 1 on the linear part
        f = (mu * r2) * (r - 0.5 * r2) + np.maximum(x - mu, 0.0)
        return f, df


DEFAULT_FN = SmoothL1()


@dataclass(frozen=True)
class CubicHinge:
    """max(x, 0)^3: the penalty of the first GCOPTER release (C2, grows fast)."""

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xp = np.maximum(x, 0.0)
        return xp**3, 3.0 * xp**2


def check_weight(obj) -> None:
    w = obj.weight
    if not (isinstance(w, int | float) and math.isfinite(w) and w >= 0):
        raise ValueError(f"{type(obj).__name__}.weight must be finite and >= 0, got {w!r}")


@dataclass(frozen=True)
class PenaltyValue:
    """A penalty's cost with its gradients w.r.t. coefficients and durations."""

    cost: float
    grad_coeffs: dict[str, np.ndarray]  # trajectory name -> (N, n_coef, m)
    grad_durations: np.ndarray  # (N,)


class SampledPenalty:
    """Base of the sampled penalties: subclasses define ``orders`` and ``evaluate``.

    ``orders()`` maps each trajectory name the penalty reads to the highest
    derivative it uses; ``evaluate(samples)`` receives ``samples[name]`` of
    shape (n_orders, N, K+1, m) and returns unweighted per-sample costs
    (N, K+1) with their gradients ``{name: {order: (N, K+1, m)}}``.
    """

    weight: float

    def orders(self) -> dict[str, int]:
        raise NotImplementedError

    def evaluate(self, samples: Mapping[str, np.ndarray]) -> tuple[np.ndarray, Grads]:
        raise NotImplementedError

    def violation(self, samples: Mapping[str, np.ndarray]) -> float:
        """Worst violation over the samples in the limit's own unit (> 0: violated)."""
        raise NotImplementedError

    def cost_and_grad(self, trajs, n_intervals: int = 16) -> PenaltyValue:
        """Weighted trapezoid cost of ``trajs`` (a mapping name -> PolyTrajectory).

        A bare :class:`PolyTrajectory` is accepted for one-trajectory penalties.
        """
        need = self.orders()
        if isinstance(trajs, PolyTrajectory):
            if len(need) != 1:
                raise ValueError(f"{type(self).__name__} reads {sorted(need)}: pass a mapping")
            trajs = {next(iter(need)): trajs}
        missing = sorted(set(need) - set(trajs))
        if missing:
            raise ValueError(f"{type(self).__name__} needs trajectories {missing}")
        SampleGrid(n_intervals)
        durations = trajs[next(iter(need))].durations
        for name in need:
            if not np.array_equal(trajs[name].durations, durations):
                raise ValueError(f"trajectory {name!r} does not share the durations of the others")
        n_coef = {n: trajs[n].coeffs.shape[1] for n in need}
        tp, tinv = power_tables(durations, max(*n_coef.values(), max(need.values()) + 2))
        samples = {
            n: sample_hat(
                trajs[n].coeffs.transpose(2, 0, 1) * tp[:, : n_coef[n]], tinv, n_intervals, o + 2
            )
            for n, o in need.items()
        }
        values, grads = self.evaluate(samples)
        cost, g_c, g_t = integrate(values, grads, samples, durations, tp, tinv, n_intervals, n_coef)
        w = float(self.weight)
        g_c = {n: w * g.transpose(1, 2, 0) for n, g in g_c.items()}
        return PenaltyValue(w * cost, g_c, w * g_t)


@dataclass(frozen=True)
class _NormLimit(SampledPenalty):
    """|x^(order)|^2 <= limit^2 on one trajectory."""

    limit: float
    traj: str = "base"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN
    order = 1

    def __post_init__(self) -> None:
        check_weight(self)
        if not (
            isinstance(self.limit, int | float) and math.isfinite(self.limit) and self.limit > 0
        ):
            raise ValueError(f"{type(self).__name__}.limit must be positive, got {self.limit!r}")

    def orders(self) -> dict[str, int]:
        return {self.traj: self.order}

    def evaluate(self, samples):
        x = samples[self.traj][self.order]
        f, df = self.fn(np.einsum("...i,...i->...", x, x) - self.limit**2)
        return f, {self.traj: {self.order: 2.0 * df[..., None] * x}}

    def violation(self, samples) -> float:
        return float(np.max(np.linalg.norm(samples[self.traj][self.order], axis=-1)) - self.limit)


class VelocityPenalty(_NormLimit):
    """Speed limit |v| <= limit (m/s) on the base (GCOPTER's velocity penalty)."""


class AccelerationPenalty(_NormLimit):
    """Acceleration magnitude limit |a| <= limit (m/s^2)."""

    order = 2


@dataclass(frozen=True)
class YawRatePenalty(_NormLimit):
    """|psi_dot| <= limit (rad/s) on the 1-D yaw trajectory."""

    traj: str = "yaw"


@dataclass(frozen=True)
class ThrustPenalty(SampledPenalty):
    """thrust_min <= |acc + g e_z| <= thrust_max (m/s^2), via differential flatness."""

    thrust_min: float | None
    thrust_max: float | None
    traj: str = "base"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)
        BaseBounds(thrust_min=self.thrust_min, thrust_max=self.thrust_max)

    def orders(self) -> dict[str, int]:
        return {self.traj: 2}

    def evaluate(self, samples):
        s, z_b = flatness.thrust_accel_and_grad(samples[self.traj][2])
        f, ds = np.zeros_like(s), np.zeros_like(s)
        if self.thrust_max is not None:
            fh, dh = self.fn(s - self.thrust_max)
            f, ds = f + fh, ds + dh
        if self.thrust_min is not None:
            fl, dl = self.fn(self.thrust_min - s)
            f, ds = f + fl, ds - dl
        return f, {self.traj: {2: ds[..., None] * z_b}}

    def violation(self, samples) -> float:
        s = flatness.thrust_accel(samples[self.traj][2])
        hi = s - self.thrust_max if self.thrust_max is not None else np.full_like(s, -np.inf)
        lo = self.thrust_min - s if self.thrust_min is not None else np.full_like(s, -np.inf)
        return float(np.max(np.maximum(hi, lo)))


@dataclass(frozen=True)
class TiltPenalty(SampledPenalty):
    """Tilt of the thrust direction <= tilt_max (rad): cos(tilt) >= cos(tilt_max)."""

    tilt_max: float
    traj: str = "base"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)
        BaseBounds(tilt_max=self.tilt_max)

    def orders(self) -> dict[str, int]:
        return {self.traj: 2}

    def evaluate(self, samples):
        c, dc = flatness.cos_tilt_and_grad(samples[self.traj][2])
        f, df = self.fn(math.cos(self.tilt_max) - c)
        return f, {self.traj: {2: -df[..., None] * dc}}

    def violation(self, samples) -> float:
        return float(np.max(flatness.tilt_angle(samples[self.traj][2])) - self.tilt_max)


@dataclass(frozen=True)
class BodyRatePenalty(SampledPenalty):
    """Roll/pitch rate p^2 + q^2 <= rate_max^2 from acceleration and jerk."""

    rate_max: float
    traj: str = "base"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)
        BaseBounds(body_rate_max=self.rate_max)

    def orders(self) -> dict[str, int]:
        return {self.traj: 3}

    def evaluate(self, samples):
        x = samples[self.traj]
        w2, g_acc, g_jerk = flatness.tilt_rate_sq_and_grad(x[2], x[3])
        f, df = self.fn(w2 - self.rate_max**2)
        return f, {self.traj: {2: df[..., None] * g_acc, 3: df[..., None] * g_jerk}}

    def violation(self, samples) -> float:
        x = samples[self.traj]
        w2 = flatness.tilt_rate_sq_and_grad(x[2], x[3])[0]
        return float(np.sqrt(np.max(w2)) - self.rate_max)


@dataclass(frozen=True)
class JointLimitPenalty(SampledPenalty):
    """lower <= theta <= upper per joint (rad) on the arm trajectory."""

    bounds: ArmBounds
    traj: str = "arm"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)

    def orders(self) -> dict[str, int]:
        return {self.traj: 0}

    def evaluate(self, samples):
        th = samples[self.traj][0]
        fh, dh = self.fn(th - np.asarray(self.bounds.upper))
        fl, dl = self.fn(np.asarray(self.bounds.lower) - th)
        return np.sum(fh + fl, -1), {self.traj: {0: dh - dl}}

    def violation(self, samples) -> float:
        th = samples[self.traj][0]
        lo, hi = np.asarray(self.bounds.lower), np.asarray(self.bounds.upper)
        return float(np.max(np.maximum(th - hi, lo - th)))


@dataclass(frozen=True)
class JointRatePenalty(SampledPenalty):
    """|theta_dot_k| <= rate_k per joint (rad/s)."""

    bounds: ArmBounds
    traj: str = "arm"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)

    def orders(self) -> dict[str, int]:
        return {self.traj: 1}

    def evaluate(self, samples):
        rate = samples[self.traj][1]
        f, df = self.fn(rate * rate - np.asarray(self.bounds.rate) ** 2)
        return np.sum(f, -1), {self.traj: {1: 2.0 * df * rate}}

    def violation(self, samples) -> float:
        return float(np.max(np.abs(samples[self.traj][1]) - np.asarray(self.bounds.rate)))


@dataclass(frozen=True, eq=False)
class CorridorPenalty(SampledPenalty):
    """Keep piece i inside polyhedron ``assignment[i]``, ``margin`` m from every face.

    Each halfspace ``a.x <= b`` (unit ``a``) contributes ``fn(a.x - b + margin)``.
    """

    polyhedra: Sequence[Polyhedron]
    assignment: Sequence[int]
    margin: float = 0.0
    traj: str = "base"
    weight: float = 1.0
    fn: SmoothL1 | CubicHinge = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)
        if not math.isfinite(self.margin):
            raise ValueError(f"CorridorPenalty.margin must be finite, got {self.margin}")
        idx = np.asarray(self.assignment, dtype=int)
        if idx.ndim != 1 or np.any(idx < 0) or np.any(idx >= len(self.polyhedra)):
            raise ValueError(f"assignment must index the {len(self.polyhedra)} polyhedra")
        n_h = max(p.A.shape[0] for p in self.polyhedra)
        dim = self.polyhedra[0].dim
        a = np.zeros((len(self.polyhedra), n_h, dim))
        b = np.full((len(self.polyhedra), n_h), 1e6)  # padding rows never bind
        for k, p in enumerate(self.polyhedra):
            a[k, : p.A.shape[0]], b[k, : p.A.shape[0]] = p.A, p.b
        object.__setattr__(self, "_a", a[idx])
        object.__setattr__(self, "_b", b[idx] - self.margin)

    def orders(self) -> dict[str, int]:
        return {self.traj: 0}

    def evaluate(self, samples):
        x = samples[self.traj][0]
        if x.shape[0] != self._a.shape[0]:
            raise ValueError(
                f"corridor assignment covers {self._a.shape[0]} pieces, got {x.shape[0]}"
            )
        g = np.einsum("nhd,njd->njh", self._a, x) - self._b[:, None, :]
        f, df = self.fn(g)
        return np.sum(f, -1), {self.traj: {0: np.einsum("njh,nhd->njd", df, self._a)}}

    def violation(self, samples) -> float:
        """Worst distance outside the assigned polyhedron itself (the margin not included)."""
        g = np.einsum("nhd,njd->njh", self._a, samples[self.traj][0]) - self._b[:, None, :]
        return float(np.max(g) - self.margin)


def base_penalties(bounds: BaseBounds, weight: float = 1e4, base="base", yaw="yaw", fn=DEFAULT_FN):
    """The penalties implied by ``bounds`` (limits set to None are skipped)."""
    out: list[SampledPenalty] = [
        VelocityPenalty(bounds.v_max, base, weight, fn),
        AccelerationPenalty(bounds.a_max, base, weight, fn),
    ]
    if bounds.thrust_min is not None or bounds.thrust_max is not None:
        out.append(ThrustPenalty(bounds.thrust_min, bounds.thrust_max, base, weight, fn))
    if bounds.tilt_max is not None:
        out.append(TiltPenalty(bounds.tilt_max, base, weight, fn))
    if bounds.body_rate_max is not None:
        out.append(BodyRatePenalty(bounds.body_rate_max, base, weight, fn))
    if bounds.yaw_rate_max is not None and yaw is not None:
        out.append(YawRatePenalty(bounds.yaw_rate_max, yaw, weight, fn))
    return out


def arm_penalties(bounds: ArmBounds, weight: float = 1e4, arm="arm", fn=DEFAULT_FN):
    """Joint position and rate penalties for the arm trajectory ``arm``."""
    return [JointLimitPenalty(bounds, arm, weight, fn), JointRatePenalty(bounds, arm, weight, fn)]
