"""MINCO: minimum-control-effort piecewise polynomials (Wang et al., T-RO 2022).

For an order ``s`` in {2, 3, 4} (cubic, quintic, septic pieces of degree
``2s - 1``), fixed start and end states (position and ``s - 1``
derivatives), ``N - 1`` intermediate waypoints ``q`` and durations ``T``, the
trajectory that minimises the control effort ``J = int ||p^(s)||^2 dt`` is
unique and its coefficients solve ``M(T) c = b(q, head, tail)`` (the
optimality conditions of T-RO 2022's multi-stage control effort
minimisation: continuity up to derivative 2s - 2): ``s`` head rows, ``2s``
rows per interior waypoint (continuity of derivatives ``s .. 2s-2``, the
waypoint, continuity of ``0 .. s-1``) and ``s`` tail rows.  With that row order ``M`` is banded with
``2s`` sub- and super-diagonals, so one LAPACK banded LU (``dgbtrf``) costs
O(N) and is reused, transposed, for the adjoint (T-RO 2022's gradient
propagation, GCOPTER's ``propagateGrad``): for any cost ``C(c, T)``

    lambda = M^-T dC/dc,   dC/dq = lambda[waypoint rows],
    dC/dT_i = dC/dT_i|partial - sum_rows(i) lambda_r . p_i^(j_r + 1)(T_i),

because differentiating the row "``p_i^(j)(T_i)``" with respect to ``T_i``
gives ``p_i^(j+1)(T_i)``.  The private ``_``-functions are the allocation-lean
fast path the optimiser calls; :class:`Minco` is the validated public face.
Each of them runs the numba kernels of :mod:`._minco_jit` (a port of the
same LAPACK banded routines, with the same pivoting) unless :mod:`.jitswitch`
switches them off; the numpy code below each dispatch is the reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.linalg import lapack

from pipeline.planning import jitswitch
from pipeline.planning.poly import PolyTrajectory, check_array, check_durations, deriv_factors
from pipeline.planning.sampling import power_tables

ORDERS = (2, 3, 4)


@dataclass(frozen=True, eq=False)
class _Layout:
    """Index tables of the banded system for one (s, N); built once and cached.

    Internally coefficients are stored dimension-major, ``(m, N, 2s)``, which
    is the memory order LAPACK's column-major right-hand sides already have.
    """

    s: int
    n_pieces: int
    template: np.ndarray  # (n, ldab): transposed band storage with the constant entries
    var_flat: np.ndarray  # flat positions of the T-dependent entries in ``template``
    var_pow: np.ndarray  # flat positions in the (N, 2s) table of powers of T
    var_fac: np.ndarray  # their factorial factors
    fixed_rows: np.ndarray  # rows of head (s), waypoints (N-1), tail (s), in that order
    end_sel: np.ndarray  # (2s, 2s): column r is F[j_r + 1, :] for end-row slot r
    end_order: np.ndarray  # (2s,) derivative order j_r + 1 of each end-row slot

    @property
    def band(self) -> int:
        return 2 * self.s


def _end_rows_of_piece(s: int, i: int, last: bool) -> list[tuple[int, int, int | None]]:
    """(row, derivative j, continuity column or None) of the rows evaluating piece i at T_i.

    Rows come out in increasing order: the end rows of all pieces are rows
    s .. 2sN-1, 2s per piece (s for the last), the layout ``_propagate`` uses.
    """
    n_c = 2 * s
    if last:
        return [(n_c * i + s + j, j, None) for j in range(s)]
    r0 = n_c * i + s
    out = [(r0 + j - s, j, n_c * (i + 1) + j) for j in range(s, 2 * s - 1)]
    out.append((r0 + s - 1, 0, None))  # the waypoint row
    out += [(r0 + s + j, j, n_c * (i + 1) + j) for j in range(s)]
    return out


@lru_cache(maxsize=128)
def layout(s: int, n_pieces: int) -> _Layout:
    """The banded structure of M for order ``s`` and ``n_pieces`` pieces (see module doc)."""
    n_c, n = 2 * s, 2 * s * n_pieces
    kl = ku = n_c
    ldab = 2 * kl + ku + 1
    fac = deriv_factors(n_c)
    tmpl = np.zeros((n, ldab))

    def put(row: int, col: int) -> int:
        return col * ldab + kl + ku + row - col

    for j in range(s):  # head rows: p_0^(j)(0) = head_j
        tmpl.flat[put(j, j)] = fac[j, j]
    var_flat, var_pow, var_fac, wps = [], [], [], []
    for i in range(n_pieces):
        last = i == n_pieces - 1
        for r, (row, j, col_next) in enumerate(_end_rows_of_piece(s, i, last)):
            assert row == n_c * i + s + r  # contiguous end rows (see _end_rows_of_piece)
            for k in range(j, n_c):
                var_flat.append(put(row, n_c * i + k))
                var_pow.append(n_c * i + k - j)
                var_fac.append(fac[j, k])
            if col_next is not None:
                tmpl.flat[put(row, col_next)] = -fac[j, j]
        if not last:
            wps.append(n_c * i + 2 * s - 1)
    # derivative order j + 1 per end-row slot of an interior block; the tail's
    # rows (orders 1..s) are moved to slots s..2s-1 of the last block by _propagate
    end_order = np.array([*range(s + 1, 2 * s), 1, *range(1, s + 1)], dtype=np.intp)
    end_sel = np.ascontiguousarray(fac[end_order].T)
    fixed = [*range(s), *wps, *(n - s + j for j in range(s))]
    as_i = lambda v: np.array(v, dtype=np.intp)  # noqa: E731
    return _Layout(
        s,
        n_pieces,
        tmpl,
        as_i(var_flat),
        as_i(var_pow),
        np.array(var_fac),
        as_i(fixed),
        end_sel,
        end_order,
    )


# The kernels do no bounds checks: the JIT branches below check every shape they rely on.


def _bad_table(t: np.ndarray, n_pieces: int, n_cols: int) -> bool:
    return t.ndim != 2 or t.shape[0] != n_pieces or t.shape[1] < n_cols


def _table_error(n_pieces: int, n_cols: int, *tables: np.ndarray) -> ValueError:
    got = [t.shape for t in tables]
    return ValueError(f"power tables must be ({n_pieces}, >= {n_cols}), got {got}")


def _singular(info: int) -> ValueError:
    return ValueError(f"MINCO system is singular (pivot {info}); check the durations")


def _band(lay: _Layout, lu: np.ndarray, piv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (n, ldab) C view of LAPACK-layout factors and int32 pivots, shapes checked."""
    n = 2 * lay.s * lay.n_pieces
    if lu.shape != (3 * lay.band + 1, n) or piv.shape != (n,):
        raise ValueError(f"LU factors {lu.shape} / pivots {piv.shape} do not fit this layout")
    return np.ascontiguousarray(lu.T), np.ascontiguousarray(piv, dtype=np.int32)


def _factor(lay: _Layout, tp: np.ndarray):
    """LU factors of M(T) from the powers ``tp`` (N, >= 2s) of the durations.

    Both paths return LAPACK's band storage ((ldab, n), column-major) and
    0-based int32 pivots, so factors from either work with either solve.
    """
    k = jitswitch.kernels()
    if k is not None:
        if _bad_table(tp, lay.n_pieces, 2 * lay.s):
            raise _table_error(lay.n_pieces, 2 * lay.s, tp)
        n = 2 * lay.s * lay.n_pieces
        ab, piv = np.empty((n, 3 * lay.band + 1)), np.empty(n, np.int32)
        fac = _kernel_tables(lay.s)[0]
        info = k.band_factor(np.ascontiguousarray(tp), lay.s, fac, ab, piv)
        if info != 0:
            raise _singular(info)
        return ab.T, piv
    tp = tp[:, : 2 * lay.s]
    ab = lay.template.copy()
    ab.reshape(-1)[lay.var_flat] = lay.var_fac * tp.reshape(-1)[lay.var_pow]
    lu, piv, info = lapack.dgbtrf(ab.T, lay.band, lay.band, overwrite_ab=1)
    if info != 0:
        raise _singular(info)
    return lu, piv


def _solve(lay: _Layout, lu, piv, fixed: np.ndarray) -> np.ndarray:
    """Coefficients (m, N, 2s) for ``fixed`` = [head; waypoints; tail] stacked, (2s + N - 1, m)."""
    m = fixed.shape[1]
    if fixed.shape[0] != lay.fixed_rows.size:
        raise ValueError(f"fixed rows must be ({lay.fixed_rows.size}, m), got {fixed.shape}")
    k = jitswitch.kernels()
    if k is not None:
        ab, piv = _band(lay, lu, piv)
        out = np.empty((m, lay.n_pieces, 2 * lay.s))
        k.band_solve(ab, piv, lay.fixed_rows, np.ascontiguousarray(fixed, dtype=float), out)
        return out
    bt = np.zeros((m, 2 * lay.s * lay.n_pieces))
    bt[:, lay.fixed_rows] = fixed.T
    x, _ = lapack.dgbtrs(lu, lay.band, lay.band, bt.T, piv)
    return x.T.reshape(m, lay.n_pieces, 2 * lay.s)


def _propagate(lay: _Layout, lu, piv, chat, tinv, grad_c, grad_t):
    """Adjoint of the banded system (module doc): (dC/d fixed rows (m, 2s+N-1), dC/dT).

    ``chat`` are the normalised coefficients c_k T^k (m, N, 2s), ``grad_c``
    (m, N, 2s) the cost gradient w.r.t. the raw coefficients, C-contiguous.
    The end rows of piece i hold p_i^(j+1)(T_i) = T^-(j+1) (F[j+1] . chat_i);
    the tail's s rows are placed in the slots s..2s-1 of the last block,
    whose derivative orders (1..s) match those of the interior blocks, so
    one selection table serves every piece.
    """
    s, n_c, m = lay.s, 2 * lay.s, chat.shape[0]
    k = jitswitch.kernels()
    if k is not None:
        n_p = lay.n_pieces
        if chat.shape != (m, n_p, n_c) or grad_c.shape != chat.shape:
            raise ValueError(f"chat and grad_c must both be (m, {n_p}, {n_c})")
        if _bad_table(tinv, n_p, n_c):
            raise _table_error(n_p, n_c, tinv)
        if np.shape(grad_t) != (n_p,):  # as numpy would broadcast it, or raise
            grad_t = np.broadcast_to(grad_t, (n_p,))
        ab, piv = _band(lay, lu, piv)
        g_fix, g_t = np.empty((m, lay.fixed_rows.size)), np.empty(n_p)
        c = np.ascontiguousarray
        k.propagate(
            ab,
            piv,
            c(chat),
            c(tinv),
            c(grad_c),
            c(grad_t, dtype=float),
            lay.end_sel,
            lay.end_order,
            lay.fixed_rows,
            g_fix,
            g_t,
        )
        return g_fix, g_t
    lam, _ = lapack.dgbtrs(lu, lay.band, lay.band, grad_c.reshape(m, -1).T, piv, trans=1)
    lt = lam.T  # (m, n)
    pad = np.zeros((m, lt.shape[1]))
    pad[:, :-n_c] = lt[:, s:-s]
    pad[:, -s:] = lt[:, -s:]
    ends = chat @ lay.end_sel  # (m, N, 2s): F[j_r + 1] . chat per slot r
    dots = np.einsum("mir,mir,ir->i", pad.reshape(chat.shape), ends, tinv[:, lay.end_order])
    return lt[:, lay.fixed_rows], grad_t - dots


@lru_cache(maxsize=8)
def _fac_row(s: int) -> np.ndarray:
    """F[s, s:] of :func:`deriv_factors` (2s), the s-th derivative factors of t^s..t^(2s-1)."""
    return deriv_factors(2 * s)[s, s:]


@lru_cache(maxsize=8)
def _energy_table(s: int) -> np.ndarray:
    """Q[k, l] = int_0^1 (d^s a^k)(d^s a^l) da for k, l in s..2s-1."""
    a = deriv_factors(2 * s)[s, s:]
    k = np.arange(s, 2 * s)
    return np.outer(a, a) / (k[:, None] + k[None, :] - 2 * s + 1)


@lru_cache(maxsize=8)
def _kernel_tables(s: int) -> tuple[np.ndarray, np.ndarray]:
    """Writable copies of ``deriv_factors(2s)`` and :func:`_fac_row` for the kernels.

    numba compiles once per argument type, and read-only arrays are a type
    of their own; the fused evaluation (:mod:`.fused`) passes views of its
    writable work buffer, so with these both paths share the compiled code.
    """
    return np.array(deriv_factors(2 * s)), np.array(_fac_row(s))


def _energy(chat: np.ndarray, tp: np.ndarray, tinv: np.ndarray, s: int):
    """J = sum_i int_0^T_i ||p_i^(s)||^2 dt (the MINCO control effort) and its gradient.

    With normalised coefficients chat_k = c_k T^k, J_i = T_i^(1-2s) chat^T Q
    chat, dJ/dc_k = T^k dJ/dchat_k and dJ/dT_i|c = ||p_i^(s)(T_i)||^2.
    ``tp``/``tinv`` need at least 2s columns.  Returns (J, dJ/dc
    (m, N, 2s), dJ/dT (N,)).
    """
    k = jitswitch.kernels()
    if k is not None:
        if chat.ndim != 3 or chat.shape[2] != 2 * s:
            raise ValueError(f"chat must be (m, N, {2 * s}), got {chat.shape}")
        n_p = chat.shape[1]
        if _bad_table(tp, n_p, 2 * s) or _bad_table(tinv, n_p, 2 * s):
            raise _table_error(n_p, 2 * s, tp, tinv)
        grad, g_t = np.empty(chat.shape), np.empty(chat.shape[1])
        c = np.ascontiguousarray
        j = k.energy(c(chat), c(tp), c(tinv), _energy_table(s), _kernel_tables(s)[1], grad, g_t)
        return j, grad, g_t
    hi = chat[..., s:]
    t2 = (hi @ _energy_table(s)) * (2.0 * tinv[:, 2 * s - 1])[:, None]
    grad = np.zeros(chat.shape)
    grad[..., s:] = t2 * tp[:, s : 2 * s]
    end = (hi @ _fac_row(s)) * tinv[:, s]  # p^(s)(T), (m, N)
    return 0.5 * float(np.vdot(t2, hi)), grad, (end * end).sum(0)


def energy_and_grad(coeffs, durations, s: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Control effort of any piecewise polynomial of degree 2s - 1, (N, 2s, m) coefficients.

    Returns (J, dJ/dcoeffs (N, 2s, m), dJ/dT (N,) with the coefficients
    held), not only at the MINCO optimum, so it can be finite-differenced.
    """
    s = check_order(s)
    c = np.asarray(coeffs, dtype=float)
    if c.ndim != 3 or c.shape[1] != 2 * s:
        raise ValueError(f"coeffs must have shape (N, {2 * s}, m) for s = {s}, got {c.shape}")
    T = check_durations(durations, c.shape[0])
    tp, tinv = power_tables(T, 2 * s + 1)
    j, g_c, g_t = _energy(c.transpose(2, 0, 1) * tp[:, : 2 * s], tp, tinv, s)
    return j, g_c.transpose(1, 2, 0), g_t


def check_order(s: int) -> int:
    if s not in ORDERS:
        raise ValueError(f"MINCO order s must be one of {ORDERS}, got {s!r}")
    return int(s)


@dataclass(frozen=True, eq=False)
class MincoGrad:
    """Gradient of a cost propagated through MINCO to its free parameters."""

    waypoints: np.ndarray  # (N-1, m)
    durations: np.ndarray  # (N,)
    head: np.ndarray  # (s, m)
    tail: np.ndarray  # (s, m)


@dataclass(frozen=True, eq=False)
class Minco:
    """A solved MINCO trajectory with its factorised system, ready for gradients.

    Build it with :meth:`Minco.solve`; ``coeffs`` follow :mod:`.poly`.
    """

    s: int
    head: np.ndarray  # (s, m): position, velocity, ... at t = 0
    tail: np.ndarray  # (s, m): the same at the end
    waypoints: np.ndarray  # (N-1, m)
    durations: np.ndarray  # (N,)
    coeffs: np.ndarray  # (N, 2s, m)
    _lu: np.ndarray = field(repr=False)
    _piv: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        n, m = self.durations.size, self.head.shape[1]
        if self.coeffs.shape != (n, 2 * self.s, m) or self.waypoints.shape != (n - 1, m):
            raise ValueError("Minco fields are inconsistent; build it with Minco.solve")

    @classmethod
    def solve(cls, s: int, head, tail, waypoints, durations) -> Minco:
        """Validate the inputs and solve the banded system M(T) c = b in O(N).

        Raises ValueError naming the argument (and piece) for wrong shapes,
        NaN/inf entries or non-positive durations.
        """
        s = check_order(s)
        T = check_durations(durations)
        n = T.size
        h = np.asarray(head, dtype=float)
        if h.ndim != 2 or h.shape[0] != s:
            raise ValueError(f"head must have shape ({s}, m) for s = {s}, got {h.shape}")
        m = h.shape[1]
        h = check_array(h, (s, m), "head")
        t = check_array(tail, (s, m), "tail")
        q = np.asarray(waypoints, dtype=float)
        q = check_array(np.zeros((0, m)) if n == 1 and q.size == 0 else q, (n - 1, m), "waypoints")
        lay = layout(s, n)
        tp, _ = power_tables(T, 2 * s)
        lu, piv = _factor(lay, tp)
        c = _solve(lay, lu, piv, np.concatenate([h, q, t])).transpose(1, 2, 0)
        if not np.all(np.isfinite(c)):
            raise ValueError(
                "MINCO produced non-finite coefficients; durations are ill-conditioned"
            )
        return cls(s, h, t, q, T, c, lu, piv)

    @property
    def dim(self) -> int:
        return self.head.shape[1]

    @property
    def n_pieces(self) -> int:
        return self.durations.size

    @property
    def trajectory(self) -> PolyTrajectory:
        return PolyTrajectory(self.coeffs, self.durations)

    def energy(self) -> float:
        """Control effort J = int ||p^(s)||^2 dt, the quantity MINCO minimises."""
        return self.energy_and_grad()[0]

    def energy_and_grad(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(J, dJ/dcoeffs (N, 2s, m), dJ/dT partial (N,)), coefficients held fixed."""
        return energy_and_grad(self.coeffs, self.durations, self.s)

    def propagate_grad(self, grad_coeffs, grad_durations) -> MincoGrad:
        """Chain a cost's (dC/dcoeffs, partial dC/dT) through c = M(T)^-1 b.

        This is GCOPTER's ``propagateGrad`` (see the module doc): the
        returned gradients are total derivatives with respect to the
        waypoints, the durations and the boundary states.
        """
        gc = check_array(grad_coeffs, self.coeffs.shape, "grad_coeffs")
        gt = check_array(grad_durations, self.durations.shape, "grad_durations")
        lay = layout(self.s, self.n_pieces)
        tp, tinv = power_tables(self.durations, 2 * self.s)
        chat = self.coeffs.transpose(2, 0, 1) * tp
        g_fix, g_t = _propagate(
            lay, self._lu, self._piv, chat, tinv, gc.transpose(2, 0, 1).copy(), gt
        )
        s, n = self.s, self.n_pieces
        return MincoGrad(g_fix[:, s : s + n - 1].T, g_t, g_fix[:, :s].T, g_fix[:, s + n - 1 :].T)
