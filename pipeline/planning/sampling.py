"""Trapezoid sampling of piecewise polynomials and the exact chain rule back to (c, T).

A sampled cost ``C = sum_i T_i sum_j w_j f(x_i(alpha_j T_i))`` with
``alpha_j = j / K`` and trapezoid weights ``w = [1/2, 1, ..., 1, 1/2] / K``
is the discretised time-integral penalty of T-RO 2022.  Because the
sample times scale with the duration, its partial derivative with respect
to ``T_i`` (coefficients held) is

    dC/dT_i = sum_j w_j f_ij + sum_j w_j T_i alpha_j sum_d (df/dx^(d)) . x^(d+1),

so sampling always includes one derivative order more than the cost reads.

Sampling uses *normalised* coefficients ``chat_k = c_k T^k`` (layout
``(m, N, n_coef)``): the d-th derivative at node j is
``x_d = T^-d sum_k F[d, k] alpha_j^(k-d) chat_k``, one matmul with a
constant table for all pieces, orders and nodes; likewise
``dC/dc_k = T^k sum_d sum_j (T w_j T^-d df/dx_d) F[d, k] alpha_j^(k-d)``.

:func:`power_tables`, :func:`sample_hat` and :func:`integrate` run the
numba kernels of :mod:`._minco_jit` unless :mod:`.jitswitch` switches them off;
the numpy code below each dispatch is the reference.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from pipeline.planning import jitswitch
from pipeline.planning.poly import _shift_index, deriv_factors


@dataclass(frozen=True, eq=False)
class SampleGrid:
    """The K + 1 trapezoid nodes per piece, in normalised time ``alpha = t / T_i``."""

    n_intervals: int

    def __post_init__(self) -> None:
        if not (isinstance(self.n_intervals, int) and self.n_intervals >= 1):
            raise ValueError(f"n_intervals (K) must be an integer >= 1, got {self.n_intervals!r}")

    @property
    def alpha(self) -> np.ndarray:
        return np.linspace(0.0, 1.0, self.n_intervals + 1)

    @property
    def weights(self) -> np.ndarray:
        w = np.full(self.n_intervals + 1, 1.0 / self.n_intervals)
        w[[0, -1]] *= 0.5
        return w


@lru_cache(maxsize=64)
def trapezoid(k_int: int) -> tuple[np.ndarray, np.ndarray]:
    """(alpha, weights) of :class:`SampleGrid` ``k_int``, cached and read-only."""
    grid = SampleGrid(k_int)
    alpha, w = grid.alpha, grid.weights
    alpha.setflags(write=False)
    w.setflags(write=False)
    return alpha, w


@lru_cache(maxsize=64)
def alpha_basis(k_int: int, n_coef: int, n_orders: int) -> np.ndarray:
    """(n_orders * (K+1), n_coef) table F[d, k] alpha_j^(k-d), rows ordered (d, j); read-only.

    Orders at or above ``n_coef`` (identically zero derivatives) give zero rows.
    """
    size = max(n_coef, n_orders)
    fac = deriv_factors(size)[:n_orders, :n_coef]
    shift = _shift_index(size)[:n_orders, :n_coef]
    alpha = np.linspace(0.0, 1.0, k_int + 1)
    out = (fac[:, None, :] * alpha[None, :, None] ** shift[:, None, :]).reshape(-1, n_coef)
    out.setflags(write=False)
    return out


def power_tables(durations: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(T^k, T^-k) for k = 0..n-1, each (N, n).

    The kernel multiplies up the powers where numpy calls ``pow``: the
    two agree to a few ulp.
    """
    k = jitswitch.kernels()
    if k is not None and durations.ndim == 1:
        out = np.empty((2, durations.shape[0], n))
        k.powers(np.ascontiguousarray(durations, dtype=np.float64), out)
        return out[0], out[1]
    tp = durations[:, None] ** np.arange(float(n))
    return tp, 1.0 / tp


def sample_hat(chat: np.ndarray, tinv: np.ndarray, k_int: int, n_orders: int) -> np.ndarray:
    """(n_orders, N, K+1, m): derivatives 0..n_orders-1 at the trapezoid nodes.

    Read-only use: the numpy path returns a transposed view, the kernel a
    C-contiguous array.

    ``chat`` (m, N, n_coef) are normalised coefficients and ``tinv``
    (N, >= n_orders) the inverse powers T^-d of the durations.
    """
    m, n, n_coef = chat.shape
    k = jitswitch.kernels()
    if k is not None:
        if tinv.shape[0] != n or tinv.shape[1] < n_orders:
            raise ValueError(f"tinv must be ({n}, >= {n_orders}), got {tinv.shape}")
        out = np.empty((n_orders, n, k_int + 1, m))
        c = np.ascontiguousarray
        k.sample(c(chat), c(tinv), _alpha_basis_t(k_int, n_coef, n_orders), out)
        return out
    xhat = (chat @ alpha_basis(k_int, n_coef, n_orders).T).reshape(m, n, n_orders, k_int + 1)
    return (xhat * tinv[:, :n_orders, None]).transpose(2, 1, 3, 0)


@lru_cache(maxsize=64)
def _alpha_basis_t(k_int: int, n_coef: int, n_orders: int) -> np.ndarray:
    """C-contiguous transpose of :func:`alpha_basis`, (n_coef, n_orders (K+1)), read-only."""
    out = np.ascontiguousarray(alpha_basis(k_int, n_coef, n_orders).T)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=256)
def _order_basis(k_int: int, n_coef: int, order: int) -> np.ndarray:
    """(K+1, n_coef) rows of :func:`alpha_basis` for one derivative order."""
    out = alpha_basis(k_int, n_coef, order + 1)[order * (k_int + 1) :]
    out.setflags(write=False)
    return out


def integrate(
    values: np.ndarray,
    grads: Mapping[str, Mapping[int, np.ndarray]],
    samples: Mapping[str, np.ndarray],
    durations: np.ndarray,
    tp: np.ndarray,
    tinv: np.ndarray,
    k_int: int,
    n_coef: Mapping[str, int],
) -> tuple[float, dict[str, np.ndarray], np.ndarray]:
    """Trapezoid integral of per-sample costs with (dC/dc per trajectory, dC/dT).

    ``values`` (N, K+1) are f_ij; ``grads[name][d]`` (N, K+1, m) is df/dx_d
    for trajectory ``name`` (``n_coef[name]`` coefficients per piece),
    sampled by :func:`sample_hat` into ``samples[name]`` with at least
    d + 2 orders.  ``tp``/``tinv`` hold T^k / T^-k with enough columns.
    Returns the cost, dC/dc (m, N, n_coef) per trajectory of ``grads`` and
    dC/dT with the coefficients held.
    """
    k = jitswitch.kernels()
    if k is not None:
        out = _integrate_jit(k, values, grads, samples, durations, tp, tinv, k_int, n_coef)
        if out is not None:
            return out
    alpha, w = trapezoid(k_int)
    wt = durations[:, None] * w  # (N, K+1)
    wta = wt * alpha
    cost = float(np.vdot(wt, values))
    grad_t = values @ w
    grad_c = {}
    for name, by_order in grads.items():
        x, nc = samples[name], n_coef[name]
        acc = None
        for d, g in by_order.items():
            grad_t = grad_t + np.einsum("njm,njm,nj->n", g, x[d + 1], wta)
            if d >= nc:
                continue
            term = (g * (wt * tinv[:, d : d + 1])[..., None]).transpose(2, 0, 1) @ _order_basis(
                k_int, nc, d
            )
            acc = term if acc is None else acc + term
        grad_c[name] = (0.0 if acc is None else acc) * tp[:, :nc]
    return cost, grad_c, grad_t


def _integrate_jit(k, values, grads, samples, durations, tp, tinv, k_int, n_coef):
    """:func:`integrate` through the kernels; None for shapes only numpy broadcasting handles.

    The kernels do no bounds checks, so every shape they rely on is checked
    here; a None sends the call to the numpy code (partial results are ours).
    """
    n, n_nodes = durations.shape[0], k_int + 1
    c = np.ascontiguousarray
    vals = c(values, dtype=np.float64)
    if vals.shape != (n, n_nodes) or durations.ndim != 1 or tp.shape[0] != n:
        return None
    if tinv.shape[0] != n or tp.shape[1] < max((n_coef[name] for name in grads), default=0):
        return None
    alpha, w = trapezoid(k_int)
    wts, grad_t = np.empty((2, n, n_nodes)), np.empty(n)
    cost = k.integrate_base(vals, c(durations, dtype=np.float64), alpha, w, wts, grad_t)
    ti, tpc = c(tinv), c(tp)
    grad_c = {}
    for name, by_order in grads.items():
        x, nc = samples[name], n_coef[name]
        shape = (n, n_nodes, x.shape[-1])
        acc = np.zeros((shape[2], n, nc))
        for d, g in by_order.items():
            g, x_next = c(g, dtype=np.float64), c(x[d + 1])
            if g.shape != shape or x_next.shape != shape or (d < nc and ti.shape[1] <= d):
                return None
            basis = _order_basis(k_int, nc, min(d, nc - 1))  # unused when d >= nc
            k.integrate_term(g, x_next, wts, ti, basis, d, d < nc, grad_t, acc)
        k.scale_by_powers(acc, tpc)
        grad_c[name] = acc
    return cost, grad_c, grad_t
