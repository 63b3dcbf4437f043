"""The fused, compiled cost-and-gradient of a :class:`.optimize.Problem` (issue 3).

:class:`FusedEvaluator` lays out, once per problem, the work buffers and
tables of :mod:`._fused_jit` and evaluates the problem in a few compiled
calls: the MINCO forward step, one kernel per penalty, the integration and
adjoint step (penalties without a kernel run their numpy ``evaluate`` on
views of the buffers before the last).  :meth:`Problem.cost_and_grad` uses
it whenever the kernels are on (:mod:`.jitswitch`); its numpy code stays the
reference that the tests compare against.  :func:`kernel_spec` says which
penalties of :mod:`.penalties` have a kernel (:mod:`._penalty_jit`):
exactly those classes whose ``evaluate`` is not overridden, with a
:class:`~.penalties.SmoothL1` or :class:`~.penalties.CubicHinge` function
and shapes the kernel handles.  This module imports numba.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline.constants import GRAVITY
from pipeline.planning import _fused_jit as fk
from pipeline.planning import _penalty_jit
from pipeline.planning import minco as mc
from pipeline.planning import penalties as pn
from pipeline.planning._penalty_jit import (
    ST_BAD_ACC,
    ST_FREE_FALL,
    ST_NONFINITE_X,
    ST_OK,
    ST_SINGULAR,
    ST_WILD,
    fn_code,
)
from pipeline.planning.poly import deriv_factors
from pipeline.planning.sampling import alpha_basis, trapezoid


@dataclass(frozen=True, eq=False)
class KernelSpec:
    """A penalty as a call of a :mod:`._penalty_jit` kernel, with the orders it reads and writes.

    The kernel is called as ``kernel(x, g, v, weight, fn, mu, *args)``.
    """

    kernel: str
    traj: str
    reads: tuple[int, ...]
    writes: tuple[int, ...]
    args: tuple


def _own(p, cls) -> bool:
    return isinstance(p, cls) and type(p).evaluate is cls.evaluate


def _floats(*v) -> np.ndarray:
    return np.ascontiguousarray(np.concatenate([np.ravel(a) for a in v]), dtype=float)


def kernel_spec(p, dims: Mapping[str, int], n_pieces: int) -> KernelSpec | None:
    """The compiled form of penalty ``p``, or None where only its numpy ``evaluate`` applies."""
    if fn_code(getattr(p, "fn", None)) is None:
        return None
    traj = getattr(p, "traj", None)
    m = dims.get(traj)
    if m is None:
        return None
    if _own(p, pn._NormLimit):
        o = int(p.order)
        return KernelSpec("norm_limit", traj, (o,), (o,), (o, float(p.limit)))
    if _own(p, pn.JointLimitPenalty) and len(p.bounds.lower) == len(p.bounds.upper) == m:
        args = (_floats(p.bounds.lower), _floats(p.bounds.upper))
        return KernelSpec("joint_limit", traj, (0,), (0,), args)
    if _own(p, pn.JointRatePenalty) and len(p.bounds.rate) == m:
        return KernelSpec("joint_rate", traj, (1,), (1,), (_floats(p.bounds.rate),))
    if _own(p, pn.CorridorPenalty) and p._a.shape[:1] + p._a.shape[2:] == (n_pieces, m):
        args = (np.ascontiguousarray(p._a, float), np.ascontiguousarray(p._b, float))
        return KernelSpec("corridor", traj, (0,), (0,), args)
    if m != 3:  # the flatness penalties need 3-D accelerations
        return None
    if _own(p, pn.ThrustPenalty):
        lo, hi = p.thrust_min, p.thrust_max
        args = (GRAVITY, lo is not None, float(lo or 0.0), hi is not None, float(hi or 0.0))
        return KernelSpec("thrust", traj, (2,), (2,), args)
    if _own(p, pn.TiltPenalty):
        return KernelSpec("tilt", traj, (2,), (2,), (GRAVITY, math.cos(p.tilt_max)))
    if _own(p, pn.BodyRatePenalty):
        return KernelSpec("body_rate", traj, (2, 3), (2, 3), (GRAVITY, float(p.rate_max)))
    return None


class _Arena:
    """Offsets into one flat array; ``take`` reserves a block and optionally fills it."""

    def __init__(self, start: int, dtype) -> None:
        self.size, self.dtype, self._fills = start, dtype, []

    def take(self, size: int, fill=None) -> int:
        off, self.size = self.size, self.size + int(size)
        if fill is not None:
            self._fills.append((off, np.asarray(fill, dtype=self.dtype).ravel()))
        return off

    def build(self) -> np.ndarray:
        out = np.zeros(max(self.size, 1), dtype=self.dtype)
        for off, vals in self._fills:
            out[off : off + vals.size] = vals
        return out


def _orders_used(problem, progs) -> tuple[dict[str, set], dict[str, set]]:
    """Per trajectory: the sampled orders and the gradient orders the penalties touch.

    A kernel reads its orders and needs d + 1 for each gradient order d
    (the dC/dT term of :func:`.sampling.integrate`); numpy penalties get
    every sampled order and may write any.
    """
    reads = {n: set() for n in problem.specs}
    writes = {n: set() for n in problem.specs}
    for p, ks in progs:
        if ks is None:
            for name in p.orders():
                reads[name] |= set(range(problem.need[name] + 2))
                writes[name] |= set(range(problem.need[name] + 1))
        else:
            reads[ks.traj] |= {*ks.reads, *(d + 1 for d in ks.writes)}
            writes[ks.traj] |= set(ks.writes)
    return reads, writes


class FusedEvaluator:
    """The buffers of one problem; calling it is :meth:`Problem.cost_and_grad` with kernels on.

    ``min_duration``/``max_duration`` bound the accepted durations (open
    interval): outside, the step gets an infinite cost and a zero gradient.
    After a call, :attr:`durations` and :attr:`duration_grad` (the total
    dC/dT) are views of the work buffers.  Not re-entrant: one evaluation
    at a time per problem (L-BFGS makes them one after the other).
    """

    def __init__(self, problem, min_duration: float, max_duration: float) -> None:
        self._problem, self.status = problem, ST_OK
        dims = {n: sp.dim for n, sp in problem.specs.items()}
        progs = [(p, kernel_spec(p, dims, problem.n_pieces)) for p in problem.penalties]
        self._py = [p for p, ks in progs if ks is None]
        work, ints = _Arena(fk.W_SIZE, float), _Arena(fk.H_SIZE, np.int64)
        pivots = _Arena(0, np.int32)
        head = self._layout_header(problem, work)
        reads, writes = _orders_used(problem, progs)
        self.tmeta, x_off = np.zeros((len(problem.specs), fk.T_NCOL), np.int64), 0
        for row, name in zip(self.tmeta, problem.specs, strict=True):
            self._layout_trajectory(
                problem, name, row, (work, ints, pivots), reads[name], writes[name]
            )
            row[fk.T_XOFF] = x_off
            x_off += int(row[fk.T_NFREE] * row[fk.T_M])
        head[fk.H_TAU] = x_off if problem.optimize_durations else -1
        self.n_x = x_off + (problem.n_pieces if problem.optimize_durations else 0)
        self.work, self.ints, self.pivots = work.build(), ints.build(), pivots.build()
        self.work[[fk.W_TW, fk.W_MIN, fk.W_MAX]] = problem.time_weight, min_duration, max_duration
        self.ints[: fk.H_SIZE] = head
        self._views(problem.n_pieces, problem.n_intervals + 1)
        self._calls = []  # (kernel, args) per compiled penalty, in the problem's order
        for p, ks in progs:
            if ks is not None:
                fn, mu = fn_code(p.fn)
                xs, gs = self._buffers[ks.traj]
                args = (xs, gs, self._values, float(p.weight), fn, mu, *ks.args)
                self._calls.append((getattr(_penalty_jit, ks.kernel), args))

    @staticmethod
    def _layout_header(problem, work: _Arena) -> np.ndarray:
        """The ints header: sizes and the shared buffers (T, powers, values, weights, dC/dT)."""
        n_p, k_int, n_pow = problem.n_pieces, problem.n_intervals, problem._n_pow
        n_n = k_int + 1
        alpha, w = trapezoid(k_int)
        head = np.zeros(fk.H_SIZE, np.int64)
        head[[fk.H_N, fk.H_K, fk.H_NPOW]] = n_p, k_int, n_pow
        sizes = {
            fk.H_T: n_p,
            fk.H_DT: n_p,
            fk.H_TP: 2 * n_p * n_pow,
            fk.H_VAL: n_p * n_n,
            fk.H_WTS: 2 * n_p * n_n,
            fk.H_GT: n_p,
        }
        for key, size in sizes.items():
            head[key] = work.take(size)
        head[fk.H_ALPHA], head[fk.H_W] = work.take(n_n, alpha), work.take(n_n, w)
        head[fk.H_T0] = work.take(n_p, problem.durations0)
        return head

    @staticmethod
    def _layout_trajectory(problem, name, row, arenas, reads, writes) -> None:
        """Fill one ``tmeta`` row: sizes, buffers, constant tables and order masks."""
        work, ints, pivots = arenas
        sp, lay = problem.specs[name], problem.layouts[name]
        s, m, n_p, n_n = sp.s, sp.dim, problem.n_pieces, problem.n_intervals + 1
        nc = 2 * s
        n_ord = problem.need[name] + 2 if name in problem.need else 0
        n_ord1, n_gord1 = max(n_ord, 1), max(n_ord - 1, 1)  # buffers are never empty
        free = np.flatnonzero(sp.free)
        n_fix = lay.fixed_rows.size
        row[[fk.T_S, fk.T_M, fk.T_NFIX, fk.T_NFREE]] = s, m, n_fix, free.size
        row[[fk.T_NORD, fk.T_NGORD]] = n_ord, max(n_ord - 1, 0)
        fixed = np.concatenate([sp.head, sp.waypoints, sp.tail])  # free rows set per call
        basis = alpha_basis(problem.n_intervals, nc, n_ord1).reshape(-1, n_n, nc)
        blocks = {
            fk.T_FIX: (fixed.size, fixed),
            fk.T_AB: (nc * n_p * (3 * nc + 1), None),
            fk.T_CHAT: (m * n_p * nc, None),
            fk.T_GC: (m * n_p * nc, None),
            fk.T_X: (n_ord1 * m * n_p * n_n, None),
            fk.T_G: (n_gord1 * m * n_p * n_n, None),
            fk.T_GFIX: (m * n_fix, None),
            fk.T_GTE: (n_p, None),
            fk.T_FAC: (nc * nc, deriv_factors(nc)),
            fk.T_Q: (s * s, mc._energy_table(s)),
            fk.T_FROW: (s, mc._fac_row(s)),
            fk.T_BASIS: (basis.size, basis.transpose(0, 2, 1)),  # (order, coefficient, node)
            fk.T_ENDSEL: (nc * nc, lay.end_sel),
            fk.T_EW: (1, [sp.energy_weight]),
        }
        for key, (size, fill) in blocks.items():
            row[key] = work.take(size, fill)
        tables = {
            fk.T_FREE: (free.size, free),
            fk.T_ENDORD: (nc, lay.end_order),
            fk.T_FIXROWS: (n_fix, lay.fixed_rows),
            fk.T_SMASK: (n_ord1, [o in reads for o in range(n_ord1)]),
            fk.T_GMASK: (n_gord1, [d in writes for d in range(n_gord1)]),
        }
        for key, (size, fill) in tables.items():
            row[key] = ints.take(size, fill)
        row[fk.T_PIV] = pivots.take(nc * n_p)

    def _views(self, n_p: int, n_n: int) -> None:
        """numpy views for the numpy penalties and for callers: samples, gradients, T, dC/dT."""
        wk, h = self.work, self.ints
        self.durations = wk[h[fk.H_T] : h[fk.H_T] + n_p]
        self.duration_grad = wk[h[fk.H_GT] : h[fk.H_GT] + n_p]  # total dC/dT after a call
        self._values = wk[h[fk.H_VAL] : h[fk.H_VAL] + n_p * n_n].reshape(n_p, n_n)
        self._samples, self._grads, self._buffers = {}, {}, {}
        for row, (name, sp) in zip(self.tmeta, self._problem.specs.items(), strict=True):
            n_ord = int(row[fk.T_NORD])
            if n_ord == 0:
                continue
            size = n_ord * sp.dim * n_p * n_n
            xs = wk[row[fk.T_X] : row[fk.T_X] + size].reshape(n_ord, sp.dim, n_p, n_n)
            gs = wk[row[fk.T_G] : row[fk.T_G] + size - sp.dim * n_p * n_n]
            gs = gs.reshape(n_ord - 1, sp.dim, n_p, n_n)
            self._buffers[name] = (xs, gs)
            self._samples[name] = xs.transpose(0, 2, 3, 1)
            self._grads[name] = gs.transpose(0, 2, 3, 1)

    def raw(self, x: np.ndarray, grad: np.ndarray) -> float:
        """The bare compiled evaluation of a C-contiguous ``x`` into ``grad``: the cost.

        NaN for a failed step (status in :attr:`status`); what
        :meth:`__call__` runs between its checks.
        """
        status = fk.forward(x, self.work, self.ints, self.pivots, self.tmeta)
        for kernel, args in self._calls:
            if status != ST_OK:
                break
            status = kernel(*args) or ST_OK
        if status == ST_OK and self._py:
            self._numpy_penalties()
        self.status = status
        if status != ST_OK:
            return math.nan
        return fk.backward(grad, self.work, self.ints, self.pivots, self.tmeta)

    def __call__(self, x) -> tuple[float, np.ndarray]:
        """Cost and gradient at ``x`` exactly as :meth:`Problem.cost_and_grad` (same errors)."""
        x = np.ascontiguousarray(x, dtype=float)
        if x.shape != (self.n_x,):
            raise ValueError(f"variable vector must have shape ({self.n_x},), got {x.shape}")
        grad = np.empty(self.n_x)
        cost = self.raw(x, grad)
        if self.status != ST_OK:
            return self._failed(self.status, x)
        if not math.isfinite(cost):
            raise ValueError(f"cost is not finite ({cost}) at durations {self.durations.copy()}")
        return cost, grad

    def _numpy_penalties(self) -> None:
        """Add the penalties without a kernel, weighted, into the values and sample gradients."""
        for p in self._py:
            v, grads = p.evaluate(self._samples)
            self._values += p.weight * v
            for name, by_order in grads.items():
                for d, g in by_order.items():
                    self._grads[name][d] += p.weight * g

    def _failed(self, status: int, x: np.ndarray):
        info = int(self.ints[fk.H_INFO])
        if status == ST_WILD:
            return math.inf, np.zeros_like(x)
        if status == ST_NONFINITE_X:
            raise ValueError(f"variables contain NaN or inf: {self._problem._describe([info])}")
        if status == ST_SINGULAR:
            raise mc._singular(info)
        if status == ST_FREE_FALL:
            raise ValueError("acceleration is free fall (|acc + g e_z| ~ 0): attitude undefined")
        raise ValueError(f"{'acc' if status == ST_BAD_ACC else 'jerk'} contains NaN or inf")
