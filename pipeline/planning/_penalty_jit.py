"""numba kernels of the sampled penalties of :mod:`.penalties` (issue 3), for :mod:`.fused`.

Each kernel is the compiled twin of one ``evaluate`` in :mod:`.penalties`
(and of the flatness value/gradient pair it calls in
:mod:`pipeline.robot.flatness`), with the same hand-written gradient, in
the layout of :mod:`._fused_jit`: the sampled derivatives of a trajectory
are ``x[order, e, i, j]`` (order, dimension, piece, node).  A kernel *adds*
``w f`` to the per-sample values ``v`` (N, K+1) and ``w df/dx_d`` to
``g[d]`` (the layout of ``x``), the weighted sums the numpy path forms
before :func:`.sampling.integrate`; ``fn``/``mu`` select the penalty
function (:func:`penalty_fn`).  The flatness kernels return a status
(``ST_*``) for the inputs the numpy path raises on (free fall,
non-finite samples), checked before anything is added.
"""

from __future__ import annotations

import math

from numba import njit

from pipeline.planning import penalties as pn

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

# penalty functions (``fn``) and the statuses of the fused evaluation (also :mod:`._fused_jit`)
SMOOTH_L1, CUBIC_HINGE = 0, 1
ST_OK, ST_NONFINITE_X, ST_WILD, ST_SINGULAR, ST_FREE_FALL, ST_BAD_ACC, ST_BAD_JERK = range(7)
MIN_THRUST = 1e-6  # as flatness._MIN_THRUST: below it the attitude is undefined


def fn_code(fn) -> tuple[int, float] | None:
    """(``fn``, ``mu``) of :func:`penalty_fn` for a penalty function, None for another kind."""
    if type(fn) is pn.SmoothL1:
        return SMOOTH_L1, float(fn.mu)
    if type(fn) is pn.CubicHinge:
        return CUBIC_HINGE, 0.0
    return None


@njit(**_JIT)
def penalty_fn(kind, mu, x):
    """(f, df/dx) of :class:`.penalties.SmoothL1` (``kind`` 0) or :class:`.CubicHinge` (1)."""
    if x != x:  # NaN: let it reach the cost (numpy's clip and maximum propagate it too)
        return x, x
    if kind == SMOOTH_L1:
        if x <= 0.0:
            return 0.0, 0.0
        r = min(x * (1.0 / mu), 1.0)
        r2 = r * r
        return (mu * r2) * (r - 0.5 * r2) + max(x - mu, 0.0), r2 * (3.0 - 2.0 * r)
    xp = max(x, 0.0)
    return xp**3, 3.0 * xp**2


@njit(**_JIT)
def norm_limit(x, g, v, w, fn, mu, order, limit):
    """|x^(order)|^2 <= limit^2 (:class:`.penalties._NormLimit`)."""
    _, m, n_p, n_n = x.shape
    lim2 = limit**2
    for i in range(n_p):
        for j in range(n_n):
            sq = 0.0
            for e in range(m):
                sq += x[order, e, i, j] * x[order, e, i, j]
            f, df = penalty_fn(fn, mu, sq - lim2)
            v[i, j] += w * f
            if df != 0.0:
                for e in range(m):
                    g[order, e, i, j] += w * ((2.0 * df) * x[order, e, i, j])


@njit(**_JIT)
def joint_limit(x, g, v, w, fn, mu, lower, upper):
    """lower <= theta <= upper per component (:class:`.penalties.JointLimitPenalty`)."""
    _, m, n_p, n_n = x.shape
    for i in range(n_p):
        for j in range(n_n):
            tot = 0.0
            for e in range(m):
                th = x[0, e, i, j]
                fh, dh = penalty_fn(fn, mu, th - upper[e])
                fl, dl = penalty_fn(fn, mu, lower[e] - th)
                tot += fh + fl
                g[0, e, i, j] += w * (dh - dl)
            v[i, j] += w * tot


@njit(**_JIT)
def joint_rate(x, g, v, w, fn, mu, rate):
    """|theta_dot_k| <= rate_k (:class:`.penalties.JointRatePenalty`)."""
    _, m, n_p, n_n = x.shape
    for i in range(n_p):
        for j in range(n_n):
            tot = 0.0
            for e in range(m):
                r = x[1, e, i, j]
                f, df = penalty_fn(fn, mu, r * r - rate[e] ** 2)
                tot += f
                g[1, e, i, j] += w * ((2.0 * df) * r)
            v[i, j] += w * tot


@njit(**_JIT)
def _thrust(x, i, j, gravity):
    """(|t|, t / |t|) with t = acc + g e_z at sample (i, j) (``flatness._unit_thrust``)."""
    t0, t1, t2 = x[2, 0, i, j], x[2, 1, i, j], x[2, 2, i, j] + gravity
    s = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    return s, t0 / s, t1 / s, t2 / s


@njit(**_JIT)
def _check_acc(x, gravity):
    """The status flatness._unit_thrust would raise for the accelerations ``x[2]``."""
    _, _, n_p, n_n = x.shape
    for i in range(n_p):
        for j in range(n_n):
            for e in range(3):
                if not math.isfinite(x[2, e, i, j]):
                    return ST_BAD_ACC
    for i in range(n_p):
        for j in range(n_n):
            if _thrust(x, i, j, gravity)[0] < MIN_THRUST:
                return ST_FREE_FALL
    return ST_OK


@njit(**_JIT)
def thrust(x, g, v, w, fn, mu, gravity, has_min, lo, has_max, hi):
    """lo <= |acc + g e_z| <= hi (:class:`.penalties.ThrustPenalty`); d|t|/d acc = t / |t|."""
    status = _check_acc(x, gravity)
    if status != ST_OK:
        return status
    _, _, n_p, n_n = x.shape
    for i in range(n_p):
        for j in range(n_n):
            s, z0, z1, z2 = _thrust(x, i, j, gravity)
            f, ds = 0.0, 0.0
            if has_max:
                fh, dh = penalty_fn(fn, mu, s - hi)
                f, ds = f + fh, ds + dh
            if has_min:
                fl, dl = penalty_fn(fn, mu, lo - s)
                f, ds = f + fl, ds - dl
            v[i, j] += w * f
            g[2, 0, i, j] += w * (ds * z0)
            g[2, 1, i, j] += w * (ds * z1)
            g[2, 2, i, j] += w * (ds * z2)
    return ST_OK


@njit(**_JIT)
def tilt(x, g, v, w, fn, mu, gravity, cos_max):
    """cos(tilt) = b3 . e_z >= cos(tilt_max) (:class:`.penalties.TiltPenalty`).

    d cos / d acc = (e_z - b3 cos) / |t| (``flatness.cos_tilt_and_grad``).
    """
    status = _check_acc(x, gravity)
    if status != ST_OK:
        return status
    _, _, n_p, n_n = x.shape
    for i in range(n_p):
        for j in range(n_n):
            s, z0, z1, z2 = _thrust(x, i, j, gravity)
            c = z2
            f, df = penalty_fn(fn, mu, cos_max - c)
            v[i, j] += w * f
            g[2, 0, i, j] += w * (-df * ((0.0 - z0 * c) / s))
            g[2, 1, i, j] += w * (-df * ((0.0 - z1 * c) / s))
            g[2, 2, i, j] += w * (-df * ((1.0 - z2 * c) / s))
    return ST_OK


@njit(**_JIT)
def body_rate(x, g, v, w, fn, mu, gravity, rate_max):
    """p^2 + q^2 = |d b3/dt|^2 <= rate_max^2 (:class:`.penalties.BodyRatePenalty`).

    With w = (I - b3 b3^T) jerk / |t| (``flatness.tilt_rate_sq_and_grad``):
    d/d jerk = 2 w / |t|, d/d acc = -2 ((b3 . jerk) w + |t| |w|^2 b3) / |t|^2.
    """
    status = _check_acc(x, gravity)
    if status != ST_OK:
        return status
    _, _, n_p, n_n = x.shape
    for i in range(n_p):
        for j in range(n_n):
            for e in range(3):
                if not math.isfinite(x[3, e, i, j]):
                    return ST_BAD_JERK
    r2max = rate_max**2
    for i in range(n_p):
        for j in range(n_n):
            s, z0, z1, z2 = _thrust(x, i, j, gravity)
            j0, j1, j2 = x[3, 0, i, j], x[3, 1, i, j], x[3, 2, i, j]
            zj = z0 * j0 + z1 * j1 + z2 * j2
            w0, w1, w2_ = (j0 - z0 * zj) / s, (j1 - z1 * zj) / s, (j2 - z2 * zj) / s
            w2 = w0 * w0 + w1 * w1 + w2_ * w2_
            f, df = penalty_fn(fn, mu, w2 - r2max)
            v[i, j] += w * f
            if df == 0.0:
                continue
            sw2, ss = s * w2, s * s
            g[2, 0, i, j] += w * (df * (-2.0 * (zj * w0 + sw2 * z0) / ss))
            g[2, 1, i, j] += w * (df * (-2.0 * (zj * w1 + sw2 * z1) / ss))
            g[2, 2, i, j] += w * (df * (-2.0 * (zj * w2_ + sw2 * z2) / ss))
            g[3, 0, i, j] += w * (df * (2.0 * w0 / s))
            g[3, 1, i, j] += w * (df * (2.0 * w1 / s))
            g[3, 2, i, j] += w * (df * (2.0 * w2_ / s))
    return ST_OK


@njit(**_JIT)
def corridor(x, g, v, w, fn, mu, a, b):
    """a_h . x - b_h <= 0 per halfspace of piece i (:class:`.penalties.CorridorPenalty`).

    ``a`` (N, n_h, m) and ``b`` (N, n_h) are the assigned, padded faces with
    the margin already in ``b``.
    """
    _, m, n_p, n_n = x.shape
    n_h = a.shape[1]
    for i in range(n_p):
        for j in range(n_n):
            tot = 0.0
            for h in range(n_h):
                d = -b[i, h]
                for e in range(m):
                    d += a[i, h, e] * x[0, e, i, j]
                f, df = penalty_fn(fn, mu, d)
                tot += f
                if df != 0.0:
                    for e in range(m):
                        g[0, e, i, j] += w * (df * a[i, h, e])
            v[i, j] += w * tot
