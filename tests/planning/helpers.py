"""Finite differences, MINCO inputs and the jit/numpy switch shared by the planning tests."""

from __future__ import annotations

import numpy as np

from pipeline.planning import jitswitch
from pipeline.planning.minco import Minco
from pipeline.planning.poly import PolyTrajectory


def central_diff(fun, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central-difference gradient of the scalar ``fun`` at ``x`` (any shape)."""
    x = np.asarray(x, dtype=float)
    out = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        xp, xm = x.copy(), x.copy()
        xp[idx] += h
        xm[idx] -= h
        out[idx] = (fun(xp) - fun(xm)) / (2 * h)
    return out


def assert_grad_close(analytic, numeric, rtol: float = 1e-6, what: str = "") -> None:
    """Relative to the largest entry (gradients mix large and tiny components)."""
    analytic, numeric = np.asarray(analytic), np.asarray(numeric)
    scale = max(1.0, float(np.max(np.abs(numeric), initial=0.0)))
    err = float(np.max(np.abs(analytic - numeric), initial=0.0)) / scale
    assert err < rtol, f"{what}: relative gradient error {err:.2e} (scale {scale:.3g})"


def random_minco(rng: np.random.Generator, s: int, n: int, dim: int, scale: float = 1.0):
    """(head, tail, waypoints, durations) of a well-conditioned random problem."""
    head = rng.normal(0.0, scale, (s, dim))
    tail = rng.normal(0.0, scale, (s, dim))
    q = rng.normal(0.0, scale, (n - 1, dim))
    T = rng.uniform(0.6, 1.6, n)
    return head, tail, q, T


def solve(s, head, tail, q, T) -> Minco:
    return Minco.solve(s, head, tail, q, T)


def assert_matches_numpy(a, b, what: str, tol: float = 1e-10) -> None:
    """The fast path's ``a`` equals the numpy path's ``b`` to ``tol``, relative to ``b``."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} vs {b.shape}"
    scale = max(float(np.max(np.abs(b), initial=0.0)), 1e-300)
    err = float(np.max(np.abs(a - b), initial=0.0)) / scale
    assert err < tol, f"{what}: the fast path differs from numpy by {err:.2e} (relative)"


def both_paths(fn):
    """fn() with the kernels on, then on the numpy path: (fast, ref)."""
    with jitswitch.enabled(True):
        fast = fn()
    with jitswitch.enabled(False):
        ref = fn()
    return fast, ref


def valid_solve_args() -> dict:
    """Keyword arguments of a valid ``Minco.solve`` (s=3, three unit pieces in 3-D)."""
    return {
        "s": 3,
        "head": np.zeros((3, 3)),
        "tail": np.ones((3, 3)),
        "waypoints": np.zeros((2, 3)),
        "durations": [1.0, 1.0, 1.0],
    }


def whole_body_trajs(rng, n: int = 2, s: int = 3, spread: float = 0.2) -> dict:
    """Random base, yaw and arm trajectories of ``n`` shared pieces (the collision tests')."""
    T = rng.uniform(0.7, 1.2, n)
    return {
        "base": PolyTrajectory(rng.normal(0.0, spread, (n, 2 * s, 3)), T),
        "yaw": PolyTrajectory(rng.normal(0.0, 0.8, (n, 2 * s, 1)), T),
        "arm": PolyTrajectory(rng.normal(0.0, 0.5, (n, 2 * s, 3)), T),
    }
