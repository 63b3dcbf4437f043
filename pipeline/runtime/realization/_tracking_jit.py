"""Compiled twin of :meth:`pipeline.runtime.realization.realize.PathTracking.evaluate` (numba).

The realization evaluates J_cont at every L-BFGS step; in numpy its dozens
of small array operations cost about 0.5 ms per evaluation, here a few
microseconds.  The numpy code in :mod:`.realize` stays the reference
(``UAM_NO_JIT=1``), and ``tests/runtime/realization/test_realize.py`` checks that both
give the same values and gradients.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def _spline(knots, coef, s, out0, out1, out2):
    """q, q', q'' (7,) of the cubic spline at phase s (clipped to the knots)."""
    n = knots.size
    if s < knots[0]:
        s = knots[0]
    if s > knots[n - 1]:
        s = knots[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:  # the interval i with knots[i] <= s < knots[i + 1]
        mid = (lo + hi) // 2
        if knots[mid] <= s:
            lo = mid
        else:
            hi = mid
    u = s - knots[lo]
    for d in range(7):
        c0, c1, c2, c3 = coef[lo, 0, d], coef[lo, 1, d], coef[lo, 2, d], coef[lo, 3, d]
        out0[d] = c0 + u * (c1 + u * (c2 + u * c3))
        out1[d] = c1 + u * (2.0 * c2 + 3.0 * u * c3)
        out2[d] = 2.0 * c2 + 6.0 * u * c3


@njit(cache=True, fastmath=False)
def track_eval(
    phases,
    durations,
    tracked,
    alpha,
    wts,
    knots,
    coef,
    base,
    yaw,
    arm,
    w_ct,
    w_at,
    w_yaw,
    w_arm,
    f,
    g_p,
    g_yaw,
    g_arm,
    g_phases,
):
    """Fill f (N, K+1), the sample gradients and dJ/dphases (N+1) (see PathTracking)."""
    n_p, n_k = f.shape
    q = np.empty(7)
    dq = np.empty(7)
    ddq = np.empty(7)
    dw = w_ct - w_at
    for i in range(n_p + 1):
        g_phases[i] = 0.0
    for i in range(n_p):
        for j in range(n_k):
            f[i, j] = 0.0
            for d in range(3):
                g_p[i, j, d] = 0.0
                g_arm[i, j, d] = 0.0
            g_yaw[i, j, 0] = 0.0
        if not tracked[i]:
            continue
        a, b = phases[i], phases[i + 1]
        for j in range(n_k):
            s = a + alpha[j] * (b - a)
            _spline(knots, coef, s, q, dq, ddq)
            ep0, ep1, ep2 = base[i, j, 0] - q[0], base[i, j, 1] - q[1], base[i, j, 2] - q[2]
            nn = math.sqrt(dq[0] * dq[0] + dq[1] * dq[1] + dq[2] * dq[2] + 1e-4)
            t0, t1, t2 = dq[0] / nn, dq[1] / nn, dq[2] / nn
            proj = t0 * ep0 + t1 * ep1 + t2 * ep2
            e_yaw = yaw[i, j, 0] - q[3]
            val = w_ct * (ep0 * ep0 + ep1 * ep1 + ep2 * ep2) - dw * proj * proj
            val += w_yaw * e_yaw * e_yaw
            gp0 = 2.0 * w_ct * ep0 - 2.0 * dw * proj * t0
            gp1 = 2.0 * w_ct * ep1 - 2.0 * dw * proj * t1
            gp2 = 2.0 * w_ct * ep2 - 2.0 * dw * proj * t2
            g_p[i, j, 0], g_p[i, j, 1], g_p[i, j, 2] = gp0, gp1, gp2
            g_yaw[i, j, 0] = 2.0 * w_yaw * e_yaw
            dpp = dq[0] * ddq[0] + dq[1] * ddq[1] + dq[2] * ddq[2]
            n3 = nn * nn * nn
            e_dtan = (
                ep0 * (ddq[0] / nn - dq[0] * dpp / n3)
                + ep1 * (ddq[1] / nn - dq[1] * dpp / n3)
                + ep2 * (ddq[2] / nn - dq[2] * dpp / n3)
            )
            df = -(gp0 * dq[0] + gp1 * dq[1] + gp2 * dq[2]) - 2.0 * dw * proj * e_dtan
            df -= g_yaw[i, j, 0] * dq[3]
            for d in range(3):
                e_a = arm[i, j, d] - q[4 + d]
                val += w_arm * e_a * e_a
                g_arm[i, j, d] = 2.0 * w_arm * e_a
                df -= g_arm[i, j, d] * dq[4 + d]
            f[i, j] = val
            wt = durations[i] * wts[j] * df
            g_phases[i] += wt * (1.0 - alpha[j])
            g_phases[i + 1] += wt * alpha[j]


@njit(cache=True, fastmath=False)
def progress_eval(
    eta,
    eta_rho,
    s_join,
    s_end,
    T,
    g_phi_extra,
    w_rate,
    w_var,
    w_stag,
    min_rate,
    w_reach,
    g_T,
    g_eta,
):
    """J_prog with the vertex phases of eq. 5 (see realize.progress_cost); returns
    (cost, dJ/deta_rho) and fills dJ/dT (M,) and dJ/deta (M-1,).  ``g_phi_extra`` (M,) is
    a gradient on s_1..s_M from other terms (J_cont), chained through eq. 5 as well."""
    m = T.size
    z = np.empty(m)
    zmax = 0.0
    for i in range(m - 1):
        z[i] = eta[i]
        if eta[i] > zmax:
            zmax = eta[i]
    z[m - 1] = 0.0
    tot = 0.0
    for i in range(m):
        z[i] = math.exp(z[i] - zmax)
        tot += z[i]
    rho = 1.0 / (1.0 + math.exp(-eta_rho))
    span = s_end - s_join
    pi = z / tot
    c = np.cumsum(pi)
    phi = np.empty(m + 1)
    phi[0] = s_join
    for i in range(m):
        phi[i + 1] = s_join + span * rho * c[i]
    r = np.empty(m)
    g_r = np.empty(m)
    cost = 0.0
    for i in range(m):
        r[i] = (phi[i + 1] - phi[i]) / T[i]
        cost += w_rate * (r[i] - 1.0) ** 2
        g_r[i] = 2.0 * w_rate * (r[i] - 1.0)
        short = min_rate - r[i]
        if short > 0.0:
            cost += w_stag * short * short
            g_r[i] -= 2.0 * w_stag * short
    for i in range(m - 1):
        dr = r[i + 1] - r[i]
        cost += w_var * dr * dr
        g_r[i + 1] += 2.0 * w_var * dr
        g_r[i] -= 2.0 * w_var * dr
    cost += w_reach * (1.0 - rho) ** 2
    g_rho = -2.0 * w_reach * (1.0 - rho)
    g_phi = np.zeros(m)  # on s_1..s_M
    for i in range(m):
        g_d = g_r[i] / T[i]
        g_T[i] = -g_r[i] * (phi[i + 1] - phi[i]) / (T[i] * T[i])
        g_phi[i] += g_d + g_phi_extra[i]
        if i > 0:
            g_phi[i - 1] -= g_d
    for i in range(m):
        g_rho += span * g_phi[i] * c[i]
    gz = np.zeros(m)
    for k in range(m):
        acc = 0.0
        for i in range(m):
            lower = 1.0 if k <= i else 0.0
            acc += g_phi[i] * (lower * pi[k] - c[i] * pi[k])
        gz[k] = span * rho * acc
    for k in range(m - 1):
        g_eta[k] = gz[k]
    return cost, g_rho * rho * (1.0 - rho)
