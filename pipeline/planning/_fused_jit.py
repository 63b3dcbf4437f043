"""The compiled cost-and-gradient of a :class:`.optimize.Problem` in a few calls (issue 3).

:meth:`Problem.cost_and_grad` on the numpy path is ~80 numpy operations
and a dozen kernel calls, each microseconds of Python overhead on a few
hundred numbers.  Here the sequence is three compiled steps on work
buffers that :mod:`.fused` allocates once per problem:

* :func:`forward`: unpack x, tau_map, T^k and T^-k, then per trajectory
  the band LU of M(T), the solve, the normalised coefficients and the
  samples of the derivative orders the penalties use;
* the penalties: one kernel of :mod:`._penalty_jit` each (numpy
  ``evaluate`` on views of the same buffers for those without one);
* :func:`backward`: time, energy and the trapezoid integral with dC/dc
  and dC/dT, the adjoint M^-T of each trajectory and dC/dx.

The MINCO steps reuse the kernels of :mod:`._minco_jit` (same pivoting
and arithmetic as the staged fast path).  Keeping the penalties out of
:func:`forward` costs a microsecond per penalty and saves most of the
cold compile: numba inlines every callee into its caller and optimises
the result again at each level, and a penalty kernel compiles only when a
problem uses it.

Everything lives in flat arrays addressed by offsets: ``work`` (float64:
the scalars ``W_*``, constants, then scratch), ``ints`` (int64: the header
``H_*`` and index tables), ``pivots`` (int32, as the staged path's, so that
both share the compiled MINCO kernels) and ``tmeta`` (one row of ``T_*``
columns per trajectory).  Sampled derivatives and their gradients are
stored (order, dimension, piece, node), dimension major like the
coefficients (m, N, 2s); numpy penalties get transposed views (order,
piece, node, dimension), the layout of :func:`.sampling.sample_hat`.
Statuses (``_penalty_jit.ST_*``) report what the numpy path raises for, and
:mod:`.fused` raises the same errors.
"""

from __future__ import annotations

import math

from numba import njit

from pipeline.planning import jitswitch
from pipeline.planning._minco_jit import band_factor, band_solve, energy, powers, propagate
from pipeline.planning._penalty_jit import ST_NONFINITE_X, ST_OK, ST_SINGULAR, ST_WILD

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

# ints header
H_INFO, H_N, H_K, H_NPOW, H_TAU, H_T, H_DT, H_TP, H_VAL, H_WTS, H_GT = range(11)
H_ALPHA, H_W, H_T0, H_SIZE = 11, 12, 13, 14
# work[0:3]: time weight and the open box (MIN, MAX) of accepted durations
W_TW, W_MIN, W_MAX, W_SIZE = 0, 1, 2, 3
# tmeta columns: order, dimension, fixed rows, free waypoints (count, x offset, ints offset of
# their indices); work offsets of the buffers; ints offsets of pivots and tables; sampled and
# gradient orders (count, ints offset of the 0/1 mask)
T_S, T_M, T_NFIX, T_NFREE, T_XOFF, T_FREE = range(6)
T_FIX, T_AB, T_CHAT, T_GC, T_X, T_G, T_GFIX, T_GTE = range(6, 14)
T_FAC, T_Q, T_FROW, T_BASIS, T_ENDSEL, T_EW = range(14, 20)
T_PIV, T_ENDORD, T_FIXROWS, T_NORD, T_SMASK, T_NGORD, T_GMASK, T_NCOL = range(20, 28)


@njit(**_JIT)
def _v2(w, off, a, b):
    return w[off : off + a * b].reshape((a, b))


@njit(**_JIT)
def _v3(w, off, a, b, c):
    return w[off : off + a * b * c].reshape((a, b, c))


@njit(**_JIT)
def _v4(w, off, a, b, c, d):
    return w[off : off + a * b * c * d].reshape((a, b, c, d))


@njit(**_JIT)
def tau_map(tau, t, dt):
    """T(tau) into ``t`` and dT/dtau into ``dt`` (as :func:`.timemap.tau_map`)."""
    for i in range(tau.shape[0]):
        a = abs(tau[i])
        p = (0.5 * a + 1.0) * a + 1.0
        inv = 1.0 / p
        if tau[i] <= 0.0:
            t[i], dt[i] = inv, (a + 1.0) * (inv * inv)
        else:
            t[i], dt[i] = p, (a + 1.0) * 1.0


@njit(**_JIT)
def sample_order(chat, tinv, basis, order, out):
    """out[e, i, j] = T_i^-order sum_k chat[e, i, k] F[order, k] alpha_j^(k - order).

    ``basis`` (n_coef, K+1) is that order's block of ``alpha_basis``, transposed.
    """
    m, n_p, nc = chat.shape
    n_n = out.shape[2]
    for e in range(m):
        for i in range(n_p):
            row = out[e, i]
            row[:] = 0.0
            for k in range(order, nc):
                c = chat[e, i, k]
                for j in range(n_n):
                    row[j] += c * basis[k, j]
            sc = tinv[i, order]
            for j in range(n_n):
                row[j] *= sc


@njit(**_JIT)
def _samples(work, tm, n_p, n_n):
    """The sample and gradient buffers (n_orders, m, N, K+1) of one trajectory."""
    m = tm[T_M]
    x = _v4(work, tm[T_X], max(tm[T_NORD], 1), m, n_p, n_n)
    g = _v4(work, tm[T_G], max(tm[T_NGORD], 1), m, n_p, n_n)
    return x, g


@njit(**_JIT)
def forward(x, work, ints, pivots, tmeta):
    """Everything up to the penalties; returns a status (``_penalty_jit.ST_*``).

    Fills T, dT/dtau, the power tables, per trajectory the LU factors, the
    normalised coefficients and the samples, and zeroes the per-sample
    values (N, K+1) and the sample gradients the penalties add into.
    """
    for k in range(x.shape[0]):
        if not math.isfinite(x[k]):
            ints[H_INFO] = k
            return ST_NONFINITE_X
    n_p, n_n, n_pow = ints[H_N], ints[H_K] + 1, ints[H_NPOW]
    t, dt = work[ints[H_T] : ints[H_T] + n_p], work[ints[H_DT] : ints[H_DT] + n_p]
    tau = ints[H_TAU]
    if tau >= 0:
        tau_map(x[tau : tau + n_p], t, dt)
    else:
        t[:] = work[ints[H_T0] : ints[H_T0] + n_p]
    for i in range(n_p):
        if not (t[i] > work[W_MIN] and t[i] < work[W_MAX]):
            return ST_WILD
    pw = _v3(work, ints[H_TP], 2, n_p, n_pow)
    powers(t, pw)
    tp, tinv = pw[0], pw[1]
    _v2(work, ints[H_VAL], n_p, n_n)[:] = 0.0
    for r in range(tmeta.shape[0]):
        tm = tmeta[r]
        s, m, nfix = tm[T_S], tm[T_M], tm[T_NFIX]
        nc = 2 * s
        n = nc * n_p
        fixed = _v2(work, tm[T_FIX], nfix, m)
        xo = tm[T_XOFF]
        for q in range(tm[T_NFREE]):
            wp = ints[tm[T_FREE] + q]
            for e in range(m):
                fixed[s + wp, e] = x[xo + q * m + e]
        ab = _v2(work, tm[T_AB], n, 3 * nc + 1)
        piv = pivots[tm[T_PIV] : tm[T_PIV] + n]
        info = band_factor(tp, s, _v2(work, tm[T_FAC], nc, nc), ab, piv)
        if info != 0:
            ints[H_INFO] = info
            return ST_SINGULAR
        chat = _v3(work, tm[T_CHAT], m, n_p, nc)
        band_solve(ab, piv, ints[tm[T_FIXROWS] : tm[T_FIXROWS] + nfix], fixed, chat)
        for e in range(m):
            for i in range(n_p):
                for k in range(nc):
                    chat[e, i, k] *= tp[i, k]
        xs, gs = _samples(work, tm, n_p, n_n)
        basis = _v3(work, tm[T_BASIS], max(tm[T_NORD], 1), nc, n_n)
        for o in range(tm[T_NORD]):
            if ints[tm[T_SMASK] + o]:
                sample_order(chat, tinv, basis[o], o, xs[o])
        for d in range(tm[T_NGORD]):
            if ints[tm[T_GMASK] + d]:
                gs[d][:] = 0.0
    return ST_OK


@njit(**_JIT)
def backward(grad, work, ints, pivots, tmeta):
    """Cost (returned) and dC/dx into ``grad`` from the state :func:`forward` left.

    Time, energy (weighted) and the trapezoid integral of the values give
    the cost, dC/dc per trajectory and dC/dT with coefficients held; the
    adjoint of each trajectory then turns those into dC/d waypoints and the
    total dC/dT (kept in the H_GT buffer), chained through dT/dtau.
    """
    n_p, n_n, n_pow = ints[H_N], ints[H_K] + 1, ints[H_NPOW]
    t = work[ints[H_T] : ints[H_T] + n_p]
    pw = _v3(work, ints[H_TP], 2, n_p, n_pow)
    tp, tinv = pw[0], pw[1]
    values = _v2(work, ints[H_VAL], n_p, n_n)
    wts = _v3(work, ints[H_WTS], 2, n_p, n_n)
    g_t = work[ints[H_GT] : ints[H_GT] + n_p]
    alpha, w = work[ints[H_ALPHA] : ints[H_ALPHA] + n_n], work[ints[H_W] : ints[H_W] + n_n]
    tw = work[W_TW]
    cost, pen = 0.0, 0.0
    for i in range(n_p):
        cost += t[i]
        acc = 0.0
        for j in range(n_n):
            wt = t[i] * w[j]
            wts[0, i, j], wts[1, i, j] = wt, wt * alpha[j]
            pen += wt * values[i, j]
            acc += values[i, j] * w[j]
        g_t[i] = tw + acc
    cost *= tw
    for r in range(tmeta.shape[0]):
        tm = tmeta[r]
        s, m = tm[T_S], tm[T_M]
        nc = 2 * s
        chat, gc = _v3(work, tm[T_CHAT], m, n_p, nc), _v3(work, tm[T_GC], m, n_p, nc)
        gte = work[tm[T_GTE] : tm[T_GTE] + n_p]
        ew = work[tm[T_EW]]
        j_e = energy(
            chat, tp, tinv, _v2(work, tm[T_Q], s, s), work[tm[T_FROW] : tm[T_FROW] + s], gc, gte
        )
        cost += ew * j_e
        for i in range(n_p):
            g_t[i] += ew * gte[i]
        if ew != 1.0:
            for e in range(m):
                for i in range(n_p):
                    for k in range(nc):
                        gc[e, i, k] *= ew
        xs, gs = _samples(work, tm, n_p, n_n)
        basis = _v3(work, tm[T_BASIS], max(tm[T_NORD], 1), nc, n_n)
        for d in range(tm[T_NGORD]):
            if ints[tm[T_GMASK] + d]:
                _integrate_order(gs[d], xs[d + 1], wts, tp, tinv, basis[min(d, nc - 1)], d, g_t, gc)
    cost += pen
    for r in range(tmeta.shape[0]):
        tm = tmeta[r]
        s, m, nfix = tm[T_S], tm[T_M], tm[T_NFIX]
        nc = 2 * s
        n = nc * n_p
        g_fix = _v2(work, tm[T_GFIX], m, nfix)
        propagate(
            _v2(work, tm[T_AB], n, 3 * nc + 1),
            pivots[tm[T_PIV] : tm[T_PIV] + n],
            _v3(work, tm[T_CHAT], m, n_p, nc),
            tinv,
            _v3(work, tm[T_GC], m, n_p, nc),
            g_t,
            _v2(work, tm[T_ENDSEL], nc, nc),
            ints[tm[T_ENDORD] : tm[T_ENDORD] + nc],
            ints[tm[T_FIXROWS] : tm[T_FIXROWS] + nfix],
            g_fix,
            g_t,
        )
        xo = tm[T_XOFF]
        for q in range(tm[T_NFREE]):
            wp = ints[tm[T_FREE] + q]
            for e in range(m):
                grad[xo + q * m + e] = g_fix[e, s + wp]
    tau = ints[H_TAU]
    if tau >= 0:
        dt = work[ints[H_DT] : ints[H_DT] + n_p]
        for i in range(n_p):
            grad[tau + i] = g_t[i] * dt[i]
    return cost


@njit(**_JIT)
def _integrate_order(g, x_next, wts, tp, tinv, basis, d, g_t, gc):
    """Add the trapezoid chain rule of one gradient order d (``sampling.integrate``).

    dC/dT_i += sum_j,e g x^(d+1) T w_j alpha_j; for d < 2s also
    dC/dc_k += T^k sum_j (T w_j T^-d g) F[d, k] alpha_j^(k-d).
    """
    m, n_p, n_n = g.shape
    nc = gc.shape[2]
    for i in range(n_p):
        tot = 0.0
        for e in range(m):
            for j in range(n_n):
                tot += g[e, i, j] * x_next[e, i, j] * wts[1, i, j]
        g_t[i] += tot
    if d >= nc:
        return
    for e in range(m):
        for i in range(n_p):
            sc = tinv[i, d]
            ge = g[e, i]
            for k in range(d, nc):
                acc = 0.0
                for j in range(n_n):
                    acc += ge[j] * (wts[0, i, j] * sc) * basis[k, j]
                gc[e, i, k] += acc * tp[i, k]


# these call kernels of (and read constants from) other files, edits numba's cache would miss
jitswitch.stamp_caches([forward, backward], ("_minco_jit", "_penalty_jit", "_fused_jit"))
