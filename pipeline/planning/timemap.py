"""Smooth bijection between unconstrained reals tau and positive durations T.

GCOPTER (T-RO 2022) optimises durations through the diffeomorphism

    T(tau) = tau^2 / 2 + tau + 1          for tau > 0,
    T(tau) = 2 / (tau^2 - 2 tau + 2)       for tau <= 0,

which is C1 at tau = 0 (T = 1, dT/dtau = 1), grows quadratically (not
exponentially, so the cost stays well scaled) and tends to 0 only as
tau -> -inf, so no bound constraint is needed on the durations.  With
P(a) = a^2 / 2 + a + 1 and a = |tau| the two branches are T = P(a) and
T = 1 / P(a), which :func:`tau_map` uses to get T and dT/dtau in a few
vector operations (the fused evaluation of :mod:`.fused` has a compiled
twin, ``_fused_jit.tau_map``, tested to give the same bits).
"""

from __future__ import annotations

import numpy as np


def tau_map(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T(tau), dT/dtau) for a float array, unchecked (the optimiser's fast path)."""
    a = np.abs(tau)
    p = (0.5 * a + 1.0) * a + 1.0
    inv = 1.0 / p
    neg = tau <= 0.0
    return np.where(neg, inv, p), (a + 1.0) * np.where(neg, inv * inv, 1.0)


def tau_to_duration(tau) -> np.ndarray:
    """Durations T(tau) > 0 (elementwise)."""
    tau = np.asarray(tau, dtype=float)
    if not np.all(np.isfinite(tau)):
        raise ValueError("time variables tau contain NaN or inf")
    return tau_map(tau)[0]


def duration_grad(tau) -> np.ndarray:
    """dT/dtau (elementwise), for the chain rule dC/dtau = dC/dT * dT/dtau."""
    return tau_map(np.asarray(tau, dtype=float))[1]


def duration_to_tau(durations) -> np.ndarray:
    """The inverse map tau(T) for T > 0; ValueError naming a non-positive piece."""
    T = np.asarray(durations, dtype=float)
    bad = np.flatnonzero(~(np.isfinite(T) & (T > 0)))
    if bad.size:
        raise ValueError(f"duration of piece {int(bad[0])} is {T.flat[bad[0]]}; must be positive")
    big = np.maximum(T, 1.0)
    small = np.minimum(T, 1.0)
    return np.where(T > 1.0, np.sqrt(2.0 * big - 1.0) - 1.0, 1.0 - np.sqrt(2.0 / small - 1.0))
