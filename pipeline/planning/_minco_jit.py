"""numba kernels for the MINCO hot path (issue 3); the numpy code stays the reference.

One MINCO cost-and-gradient evaluation is ~80 small numpy operations and
three LAPACK calls, each microseconds of call overhead on a few hundred
numbers.  These kernels do the same arithmetic in compiled loops, generic
in the order ``s`` and the dimension ``m``:

* :func:`band_factor` and the solves port LAPACK's ``dgbtf2`` (banded LU
  with partial pivoting inside the band) and ``dgbtrs`` (plain and
  transposed) onto the same band storage, so the factors are
  interchangeable with ``scipy.linalg.lapack``'s and the pivots are the
  same.  Pivoting is needed: LAPACK swaps rows of the MINCO system even
  for unit durations.  Against a long-double solve, a no-pivot band LU
  (GCOPTER's) had relative errors up to 1e-10 for durations in [0.05, 20]
  (pivoted: 1e-12) and of order 1 for s = 4 over [1e-3, 1e3], the
  optimiser's box (pivoted: 1e-7, which ``tests/planning/test_minco_jit.py``
  checks).  Exact zeros
  of the MINCO structure are skipped, which never changes a result
  (a - 0 * f == a) and leaves 15% of dgbtf2's multiply-adds (s = 3);
* :func:`energy`, :func:`sample`, :func:`integrate_base`/:func:`integrate_term`,
  :func:`propagate` and :func:`powers` mirror ``minco._energy``,
  ``sampling.sample_hat``/``integrate``, ``minco._propagate`` and
  ``sampling.power_tables`` (see those for the maths).  The two dense
  products (sampling, the coefficient gradient) call BLAS through
  ``np.dot`` as the numpy path does: faster than loops over rows this short.

Kernels write into output arrays the caller allocates (returning arrays
from numba costs more than allocating them in numpy) and do no bounds
checks: the dispatching wrappers in :mod:`.minco` and :mod:`.sampling`
pass C-contiguous float64 arrays of consistent shapes.  ``fastmath`` stays
off, so results are deterministic and differ from numpy's only in
rounding.  Compiled code is cached in ``__pycache__`` (``cache=True``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# error_model="numpy": a division by zero gives inf as in numpy (and skips Python's checks)
_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@njit(**_JIT)
def powers(durations, out):
    """Fill ``out`` (2, N, n) with T^k and T^-k, k = 0..n-1, by repeated multiplication."""
    for i in range(durations.shape[0]):
        v = 1.0
        for k in range(out.shape[2]):
            out[0, i, k] = v
            out[1, i, k] = 1.0 / v
            v *= durations[i]


@njit(**_JIT)
def band_matrix(tp, s, fac, ab, last_col):
    """Fill ``ab`` with M(T) in LAPACK band storage and ``last_col`` per row.

    ``tp`` (N, >= 2s) holds T^k, ``fac`` is ``deriv_factors(2s)``.  ``ab``
    is (n, 3 kl + 1) with kl = ku = 2s and A[i, j] at [j, kl + ku + i - j]
    (the C view of LAPACK's column-major storage); the rows follow
    ``minco._end_rows_of_piece`` (head, 2s end rows per piece, s for the
    last).  ``last_col[i]`` is the last structurally nonzero column of row i.
    """
    n_p = tp.shape[0]
    nc = 2 * s
    kv = 2 * nc
    ab[:] = 0.0
    for j in range(s):  # head rows: p_0^(j)(0) = head_j
        ab[j, kv] = fac[j, j]
        last_col[j] = j
    for i in range(n_p):
        last = i == n_p - 1
        base = nc * i
        for slot in range(s if last else nc):
            row = base + s + slot
            if last:
                j, nxt = slot, -1
            elif slot < s - 1:  # continuity of derivative s + slot
                j, nxt = s + slot, nc * (i + 1) + s + slot
            elif slot == s - 1:  # the waypoint
                j, nxt = 0, -1
            else:  # continuity of derivative slot - s
                j, nxt = slot - s, nc * (i + 1) + slot - s
            for k in range(j, nc):
                col = base + k
                ab[col, kv + row - col] = fac[j, k] * tp[i, k - j]
            last_col[row] = base + nc - 1
            if nxt >= 0:
                ab[nxt, kv + row - nxt] = -fac[j, j]
                last_col[row] = nxt


@njit(**_JIT)
def band_factor(tp, s, fac, ab2, piv):
    """LU-factor M(T) into ``ab2`` and ``piv`` (0-based) as LAPACK ``dgbtf2`` does; -> info.

    info is 0, or the 1-based column of the first exactly zero pivot.
    ``dgbtf2`` updates every column up to the widest fill the pivots could
    cause; here each row carries its last structurally nonzero column and
    only nonzero multipliers and row entries are used, which skips exact
    zeros only, so the factors and pivots are LAPACK's.
    """
    n, ldab = ab2.shape
    last_col = np.empty(n, np.intp)
    band_matrix(tp, s, fac, ab2, last_col)
    kl = 2 * s
    kv = 2 * kl
    s1 = ldab - 1  # flat storage: A[i, c] at c * s1 + kv + i
    ab = ab2.reshape(-1)
    rows = np.empty(kl + 1, np.intp)  # the nonzero multipliers of the current column
    info = 0
    for j in range(n):
        km = min(kl, n - 1 - j)
        dj = j * ldab + kv  # A[j, j]
        jp = 0
        best = abs(ab[dj])
        for r in range(1, km + 1):  # idamax: the first entry of largest magnitude
            v = abs(ab[dj + r])
            if v > best:
                best = v
                jp = r
        piv[j] = j + jp
        if ab[dj + jp] == 0.0:
            if info == 0:
                info = j + 1
            continue
        if jp != 0:  # swap rows j and j + jp over the columns either one occupies
            p0 = dj
            for _ in range(j, max(last_col[j], last_col[j + jp]) + 1):
                tmp = ab[p0]
                ab[p0] = ab[p0 + jp]
                ab[p0 + jp] = tmp
                p0 += s1
            tmp_c = last_col[j]
            last_col[j] = last_col[j + jp]
            last_col[j + jp] = tmp_c
        rp = 1.0 / ab[dj]
        nnz = 0
        for r in range(1, km + 1):
            if ab[dj + r] != 0.0:
                ab[dj + r] *= rp
                rows[nnz] = r
                nnz += 1
        if nnz == 0:
            continue
        end = last_col[j]
        p0 = dj + s1
        for _ in range(j + 1, end + 1):  # rank-one update of the trailing band
            f = ab[p0]
            if f != 0.0:
                for t in range(nnz):
                    r = rows[t]
                    ab[p0 + r] -= ab[dj + r] * f
            p0 += s1
        for t in range(nnz):
            r = rows[t]
            if last_col[j + r] < end:
                last_col[j + r] = end
    return info


@njit(**_JIT)
def _swap_rows(b, j, p):
    """Swap rows ``j`` and ``p`` of ``b`` in place (LAPACK's row interchange; none if equal)."""
    if p != j:
        for d in range(b.shape[1]):
            tmp = b[p, d]
            b[p, d] = b[j, d]
            b[j, d] = tmp


@njit(**_JIT)
def _lu_solve(ab, piv, b):
    """Overwrite ``b`` (n, m) with A^-1 b for :func:`band_factor`'s factors (``dgbtrs`` 'N')."""
    n, m = b.shape
    kv = 2 * (ab.shape[1] - 1) // 3
    kl = kv // 2
    for j in range(n - 1):
        _swap_rows(b, j, piv[j])
        for r in range(1, min(kl, n - 1 - j) + 1):
            lv = ab[j, kv + r]
            if lv != 0.0:
                for d in range(m):
                    b[j + r, d] -= lv * b[j, d]
    for j in range(n - 1, -1, -1):
        diag = ab[j, kv]
        for d in range(m):
            b[j, d] = b[j, d] / diag
        for i in range(j - 1, max(0, j - kv) - 1, -1):
            uv = ab[j, kv + i - j]
            if uv != 0.0:
                for d in range(m):
                    b[i, d] -= b[j, d] * uv


@njit(**_JIT)
def _lu_solve_t(ab, piv, b):
    """Overwrite ``b`` (n, m) with A^-T b for :func:`band_factor`'s factors (``dgbtrs`` 'T')."""
    n, m = b.shape
    kv = 2 * (ab.shape[1] - 1) // 3
    kl = kv // 2
    acc = np.empty(m)
    for j in range(n):
        for i in range(max(0, j - kv), j):
            uv = ab[j, kv + i - j]
            if uv != 0.0:
                for d in range(m):
                    b[j, d] -= uv * b[i, d]
        diag = ab[j, kv]
        for d in range(m):
            b[j, d] = b[j, d] / diag
    for j in range(n - 2, -1, -1):
        acc[:] = 0.0
        for r in range(1, min(kl, n - 1 - j) + 1):
            lv = ab[j, kv + r]
            if lv != 0.0:
                for d in range(m):
                    acc[d] += b[j + r, d] * lv
        for d in range(m):
            b[j, d] -= acc[d]
        _swap_rows(b, j, piv[j])


@njit(**_JIT)
def band_solve(ab, piv, fixed_rows, fixed, out):
    """Fill ``out`` (m, N, 2s) with M^-1 b, b zero but ``fixed`` (n_fixed, m) at ``fixed_rows``."""
    n = ab.shape[0]
    m = fixed.shape[1]
    b = np.zeros((n, m))
    for t in range(fixed_rows.shape[0]):
        for d in range(m):
            b[fixed_rows[t], d] = fixed[t, d]
    _lu_solve(ab, piv, b)
    flat = out.reshape(m, n)
    for i in range(n):
        for d in range(m):
            flat[d, i] = b[i, d]


@njit(**_JIT)
def propagate(ab, piv, chat, tinv, grad_c, grad_t, end_sel, end_order, fixed_rows, g_fix, g_t):
    """Adjoint lambda = M^-T dC/dc into ``g_fix`` (its fixed rows) and dC/dT into ``g_t``.

    dC/dT_i = grad_t_i - sum_rows lambda_r . p_i^(j_r + 1)(T_i) (``minco._propagate``):
    end-row slot r of interior piece i is row 2s i + s + r, the tail rows
    sit in slots s..2s-1 of the last piece; ``end_sel[k, r]`` =
    F[end_order[r], k] is zero for k < end_order[r].
    """
    m, n_p, nc = chat.shape
    s = nc // 2
    n = nc * n_p
    lam = np.empty((n, m))
    for d in range(m):
        for i in range(n_p):
            for k in range(nc):
                lam[nc * i + k, d] = grad_c[d, i, k]
    _lu_solve_t(ab, piv, lam)
    for t in range(fixed_rows.shape[0]):
        for d in range(m):
            g_fix[d, t] = lam[fixed_rows[t], d]
    for i in range(n_p):
        last = i == n_p - 1
        acc = 0.0
        for d in range(m):
            for r in range(s if last else 0, nc):
                row = nc * i + r + (0 if last else s)
                e = 0.0
                for k in range(end_order[r], nc):
                    e += chat[d, i, k] * end_sel[k, r]
                acc += lam[row, d] * e * tinv[i, end_order[r]]
        g_t[i] = grad_t[i] - acc


@njit(**_JIT)
def energy(chat, tp, tinv, table, fac_s, grad, g_t):
    """Control effort J (returned) with dJ/dc into ``grad`` and dJ/dT into ``g_t``.

    As ``minco._energy``: ``table`` is its Q (s, s), ``fac_s`` = F[s, s:].
    """
    m, n_p, nc = chat.shape
    s = nc // 2
    grad[:] = 0.0
    g_t[:] = 0.0
    total = 0.0
    for d in range(m):
        for i in range(n_p):
            sc = 2.0 * tinv[i, 2 * s - 1]
            end = 0.0
            for col in range(s):
                acc = 0.0
                for k in range(s):
                    acc += chat[d, i, s + k] * table[k, col]
                t2 = acc * sc
                grad[d, i, s + col] = t2 * tp[i, s + col]
                total += t2 * chat[d, i, s + col]
                end += chat[d, i, s + col] * fac_s[col]
            end *= tinv[i, s]
            g_t[i] += end * end
    return 0.5 * total


@njit(**_JIT)
def sample(chat, tinv, basis_t, out):
    """Fill ``out`` (n_orders, N, K+1, m) with derivatives at the nodes (``sample_hat``).

    ``basis_t`` is ``alpha_basis`` transposed, (n_coef, n_orders (K+1)): one
    BLAS product as on the numpy path (faster than loops over such short
    rows), then the T^-d scaling into the output layout.
    """
    m, n_p, nc = chat.shape
    n_orders, _, n_nodes, _ = out.shape
    x = np.dot(chat.reshape(m * n_p, nc), basis_t)  # rows (d, i), columns (order, node)
    for d in range(m):
        for i in range(n_p):
            row = d * n_p + i
            for o in range(n_orders):
                sc = tinv[i, o]
                for j in range(n_nodes):
                    out[o, i, j, d] = x[row, o * n_nodes + j] * sc


@njit(**_JIT)
def integrate_base(values, durations, alpha, w, wts, g_t):
    """Trapezoid cost (returned), T w and T w alpha into ``wts`` (2, N, K+1), values @ w."""
    n_p, n_nodes = values.shape
    cost = 0.0
    for i in range(n_p):
        acc = 0.0
        for j in range(n_nodes):
            wt = durations[i] * w[j]
            wts[0, i, j] = wt
            wts[1, i, j] = wt * alpha[j]
            cost += wt * values[i, j]
            acc += values[i, j] * w[j]
        g_t[i] = acc
    return cost


@njit(**_JIT)
def integrate_term(g, x_next, wts, tinv, basis, d, with_coeffs, grad_t, acc):
    """Add one df/dx_d term to dC/dT (``grad_t``, N) and, if ``with_coeffs``, to ``acc``.

    ``acc`` (m, N, n_coef) collects sum_j T w_j T^-d df/dx_d F[d, k] alpha_j^(k-d),
    one BLAS product with ``basis``, the (K+1, n_coef) block of order d.
    """
    n_p, n_nodes, m = g.shape
    nc = acc.shape[2]
    for i in range(n_p):
        tot = 0.0
        for j in range(n_nodes):
            for e in range(m):
                tot += g[i, j, e] * x_next[i, j, e] * wts[1, i, j]
        grad_t[i] += tot
    if not with_coeffs:
        return
    gw = np.empty((m * n_p, n_nodes))  # rows (e, i)
    for i in range(n_p):
        sc = tinv[i, d]
        for j in range(n_nodes):
            wj = wts[0, i, j] * sc
            for e in range(m):
                gw[e * n_p + i, j] = g[i, j, e] * wj
    term = np.dot(gw, basis)
    flat = acc.reshape(m * n_p, nc)
    for r in range(m * n_p):
        for k in range(d, nc):  # basis[:, k] is zero for k < d
            flat[r, k] += term[r, k]


@njit(**_JIT)
def scale_by_powers(acc, tp):
    """acc[e, i, k] *= T_i^k in place (dC/dchat -> dC/dc)."""
    m, n_p, nc = acc.shape
    for e in range(m):
        for i in range(n_p):
            for k in range(nc):
                acc[e, i, k] *= tp[i, k]
