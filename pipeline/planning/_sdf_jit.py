"""numba kernels of the scene's signed distance (:mod:`.sdf`, issue 20); :mod:`._clearance_jit`
prices it for the whole-body clearance penalty.

The compiled twin of ``sdf._box_sdf``: per point
and box, the local coordinates ``q = R^T (x - c)``, ``d = |q| - h``, the distance
``|max(d, 0)| + min(max_k d_k, 0)`` and its gradient (the outward normal of the
nearest feature, the first largest ``d_k``'s axis inside, numpy's ``argmax`` rule),
rotated back by ``R``; planes are ``n . x - offset`` with gradient ``n``.  The sums
run in numpy's order (over the three coordinates, left to right), so the kernels give
numpy's numbers to rounding; the tests compare both.  Nothing here allocates: the
callers pass the outputs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pipeline.planning import jitswitch

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@njit(**_JIT)
def _box(x0, x1, x2, c, r, h, b, grad, out):
    """Distance of point (x0, x1, x2) to box ``b``; its gradient into ``out`` if ``grad``."""
    e0, e1, e2 = x0 - c[b, 0], x1 - c[b, 1], x2 - c[b, 2]
    q0 = r[b, 0, 0] * e0 + r[b, 1, 0] * e1 + r[b, 2, 0] * e2
    q1 = r[b, 0, 1] * e0 + r[b, 1, 1] * e1 + r[b, 2, 1] * e2
    q2 = r[b, 0, 2] * e0 + r[b, 1, 2] * e1 + r[b, 2, 2] * e2
    d0, d1, d2 = abs(q0) - h[b, 0], abs(q1) - h[b, 1], abs(q2) - h[b, 2]
    p0, p1, p2 = max(d0, 0.0), max(d1, 0.0), max(d2, 0.0)
    outside = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    k = 0 if d0 >= d1 and d0 >= d2 else (1 if d1 >= d2 else 2)
    dmax = d0 if k == 0 else (d1 if k == 1 else d2)
    if not grad:
        return outside + min(dmax, 0.0)
    if outside > 0.0:
        g0, g1, g2 = p0 / outside, p1 / outside, p2 / outside
    else:
        g0, g1, g2 = 1.0 if k == 0 else 0.0, 1.0 if k == 1 else 0.0, 1.0 if k == 2 else 0.0
    g0 = g0 if q0 >= 0.0 else -g0
    g1 = g1 if q1 >= 0.0 else -g1
    g2 = g2 if q2 >= 0.0 else -g2
    for i in range(3):
        out[i] = r[b, i, 0] * g0 + r[b, i, 1] * g1 + r[b, i, 2] * g2
    return outside + min(dmax, 0.0)


@njit(**_JIT)
def _plane(x0, x1, x2, n, o, j):
    """Distance of point (x0, x1, x2) above plane ``j``; its gradient is ``n[j]``."""
    return x0 * n[j, 0] + x1 * n[j, 1] + x2 * n[j, 2] - o[j]


@njit(**_JIT)
def signed_distance(x, c, r, h, n, o, dist, grad):
    """Distances ``dist`` (P, B + L) of points ``x`` (P, 3) to B boxes then L planes, and
    their gradients ``grad`` (P, B + L, 3)."""
    n_b = c.shape[0]
    for p in range(x.shape[0]):
        x0, x1, x2 = x[p, 0], x[p, 1], x[p, 2]
        for b in range(n_b):
            dist[p, b] = _box(x0, x1, x2, c, r, h, b, True, grad[p, b])
        for j in range(n.shape[0]):
            dist[p, n_b + j] = _plane(x0, x1, x2, n, o, j)
            for i in range(3):
                grad[p, n_b + j, i] = n[j, i]


@njit(**_JIT)
def distances(x, c, r, h, n, o, dist):
    """:func:`signed_distance` without the gradients."""
    n_b, unused = c.shape[0], np.empty(3)
    for p in range(x.shape[0]):
        x0, x1, x2 = x[p, 0], x[p, 1], x[p, 2]
        for b in range(n_b):
            dist[p, b] = _box(x0, x1, x2, c, r, h, b, False, unused)
        for j in range(n.shape[0]):
            dist[p, n_b + j] = _plane(x0, x1, x2, n, o, j)


jitswitch.stamp_caches([signed_distance, distances], ("_sdf_jit",))
