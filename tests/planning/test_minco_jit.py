"""The numba kernels of the MINCO hot path against the numpy reference path (issue 3).

Every fast-path function runs twice, kernels on and off (``jitswitch.enabled``),
on random problems for s = 2, 3, 4, dimensions 1-4 and N = 1, 2, 10, 100,
with well-scaled and with ill-scaled durations; the results must agree to
1e-10 relative to each array's largest entry.  Gradients through the
kernels are finite-differenced, bad inputs must raise the same errors, and
the pivoted band LU must stay as accurate as LAPACK's where no pivoting
would not (durations spread over the optimiser's [1e-3, 1e3] box).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from pipeline.planning import jitswitch
from pipeline.planning import minco as mc
from pipeline.planning.optimize import Problem, TrajectorySpec
from pipeline.planning.penalties import AccelerationPenalty, VelocityPenalty
from pipeline.planning.poly import PolyTrajectory
from pipeline.planning.sampling import power_tables, sample_hat
from tests.planning.helpers import (
    assert_grad_close,
    assert_matches_numpy,
    both_paths,
    central_diff,
    valid_solve_args,
)
from tests.planning.test_optimize import _whole_body_problem

pytestmark = pytest.mark.skipif(not jitswitch.available(), reason="numba unavailable")

# Relative agreement per duration range.  Over [0.05, 20] the MINCO system's condition
# number reaches 1e11-1e15, and rounding differences (T^k by multiplication instead of pow,
# other summation orders) grow to a few 1e-10; both paths are then equally far from the
# exact solution (test_pivoting_keeps_extreme_durations_as_accurate_as_lapack).
DURATIONS = {"unit": ((0.6, 1.6), 1e-10), "ill": ((0.05, 20.0), 2e-9)}


def _problem(rng, s: int, n: int, dim: int, lo: float, hi: float):
    head, tail = rng.normal(size=(s, dim)), rng.normal(size=(s, dim))
    q = rng.normal(size=(n - 1, dim))
    return head, tail, q, np.exp(rng.uniform(np.log(lo), np.log(hi), n))


def _evaluate(s, head, tail, q, T):
    """Everything one MINCO evaluation computes, through the public and fast-path functions."""
    sol = mc.Minco.solve(s, head, tail, q, T)
    j, g_c, g_t = sol.energy_and_grad()
    pens = [VelocityPenalty(0.5, weight=3.0), AccelerationPenalty(1.0, weight=0.5)]
    for p in pens:
        v = p.cost_and_grad(sol.trajectory, 8)
        j, g_c, g_t = j + v.cost, g_c + v.grad_coeffs["base"], g_t + v.grad_durations
    g = sol.propagate_grad(g_c, g_t)
    tp, tinv = power_tables(sol.durations, 2 * s + 2)
    x = sample_hat(sol.coeffs.transpose(2, 0, 1) * tp[:, : 2 * s], tinv, 5, 2 * s + 1)
    return {
        "coeffs": sol.coeffs,
        "cost": j,
        "grad_c": g_c,
        "grad_t partial": g_t,
        "dC/dq": g.waypoints,
        "dC/dT": g.durations,
        "dC/dhead": g.head,
        "dC/dtail": g.tail,
        "T^k": tp,
        "T^-k": tinv,
        "samples": x,
    }


@pytest.mark.parametrize("scale", sorted(DURATIONS))
@pytest.mark.parametrize("n", (1, 2, 10, 100))
@pytest.mark.parametrize("dim", (1, 2, 3, 4))
@pytest.mark.parametrize("s", (2, 3, 4))
def test_kernels_match_the_numpy_path(s, dim, n, scale):
    rng = np.random.default_rng(1000 * s + 100 * dim + n)
    (lo, hi), tol = DURATIONS[scale]
    args = _problem(rng, s, n, dim, lo, hi)
    fast, ref = both_paths(lambda: _evaluate(s, *args))
    for key in ref:
        assert_matches_numpy(fast[key], ref[key], key, tol)


@pytest.mark.parametrize("s", (2, 3, 4))
def test_factors_and_pivots_are_lapacks(s):
    """Same pivots as dgbtrf; factors from either path work with either solve."""
    rng = np.random.default_rng(s)
    head, tail, q, T = _problem(rng, s, 12, 3, 0.05, 20.0)
    lay = mc.layout(s, T.size)
    tp, _ = power_tables(T, 2 * s)
    fixed = np.concatenate([head, q, tail])
    (lu_j, piv_j), (lu_n, piv_n) = both_paths(lambda: mc._factor(lay, tp))
    assert np.any(piv_n != np.arange(piv_n.size))  # LAPACK does pivot on this system
    np.testing.assert_array_equal(piv_j, piv_n)
    assert lu_j.shape == lu_n.shape
    assert_matches_numpy(lu_j, lu_n, "LU factors", 1e-12)
    for lu, piv in ((lu_j, piv_j), (lu_n, piv_n)):
        a, b = both_paths(lambda lu=lu, piv=piv: mc._solve(lay, lu, piv, fixed))
        assert_matches_numpy(a, b, "solve with swapped factors", 1e-9)


@pytest.mark.parametrize("s", (2, 3, 4))
def test_band_matrix_kernel_matches_the_layout_template(s):
    from pipeline.planning import _minco_jit as kern
    from pipeline.planning.poly import deriv_factors

    for n in (1, 2, 5):
        lay = mc.layout(s, n)
        tp, _ = power_tables(np.random.default_rng(n).uniform(0.5, 2.0, n), 2 * s)
        ref = lay.template.copy()
        ref.reshape(-1)[lay.var_flat] = lay.var_fac * tp.reshape(-1)[lay.var_pow]
        ab, last = np.empty_like(ref), np.empty(ref.shape[0], np.intp)
        kern.band_matrix(np.ascontiguousarray(tp), s, deriv_factors(2 * s), ab, last)
        np.testing.assert_array_equal(ab, ref)
        dense = _dense(ref, s)  # last_col is each row's last nonzero column
        np.testing.assert_array_equal(last, [np.flatnonzero(r).max() for r in dense])


def _dense(ab: np.ndarray, s: int, dtype=float) -> np.ndarray:
    """The n x n matrix of LAPACK band storage with kl = ku = 2s (C view, A[i, j] at [j, ...])."""
    n = ab.shape[0]
    a = np.zeros((n, n), dtype=dtype)
    for col in range(n):
        for row in range(max(0, col - 2 * s), min(n, col + 2 * s + 1)):
            a[row, col] = ab[col, 4 * s + row - col]
    return a


def _dense_reference(s, head, tail, q, T) -> np.ndarray:
    """Coefficients (N, 2s, m) by Gaussian elimination with partial pivoting in long double."""
    lay = mc.layout(s, T.size)
    tp, _ = power_tables(T, 2 * s)
    ab = lay.template.copy()
    ab.reshape(-1)[lay.var_flat] = lay.var_fac * tp.reshape(-1)[lay.var_pow]
    n = ab.shape[0]
    a = _dense(ab, s, np.longdouble)
    b = np.zeros((n, head.shape[1]), dtype=np.longdouble)
    b[lay.fixed_rows] = np.concatenate([head, q, tail])
    for k in range(n):
        p = k + int(np.argmax(np.abs(a[k:, k])))
        a[[k, p]], b[[k, p]] = a[[p, k]], b[[p, k]]
        f = a[k + 1 :, k] / a[k, k]
        a[k + 1 :, k:] -= f[:, None] * a[k, k:]
        b[k + 1 :] -= f[:, None] * b[k]
    x = np.zeros_like(b)
    for k in range(n - 1, -1, -1):
        x[k] = (b[k] - a[k, k + 1 :] @ x[k + 1 :]) / a[k, k]
    return x.astype(float).reshape(T.size, 2 * s, -1)


@pytest.mark.parametrize("s", (2, 3, 4))
def test_pivoting_keeps_extreme_durations_as_accurate_as_lapack(s):
    """Durations over [1e-3, 1e3]: a no-pivot band LU loses up to every digit here."""
    rng = np.random.default_rng(70 + s)
    head, tail, q, T = _problem(rng, s, 10, 3, 1e-3, 1e3)
    ref = _dense_reference(s, head, tail, q, T)
    tp, _ = power_tables(T, 2 * s)
    scale = lambda c: c * tp[:, :, None]  # noqa: E731  normalised coefficients c_k T^k
    fast, numpy_ = both_paths(lambda: mc.Minco.solve(s, head, tail, q, T).coeffs)
    err_ref = np.max(np.abs(scale(numpy_) - scale(ref))) / np.max(np.abs(scale(ref)))
    err_jit = np.max(np.abs(scale(fast) - scale(ref))) / np.max(np.abs(scale(ref)))
    assert err_ref < 1e-5 and err_jit < 1e-5
    assert err_jit < 10 * err_ref + 1e-14


def test_whole_body_problem_matches_the_numpy_path():
    """Base s=4 3-D, yaw s=2 1-D, arm s=2 3-D and every penalty: cost and exact gradient."""
    rng = np.random.default_rng(5)
    prob = _whole_body_problem(rng, n=6)
    x = prob.initial_guess() + rng.normal(0.0, 0.05, prob.initial_guess().shape)
    (c_j, g_j), (c_n, g_n) = both_paths(lambda: prob.cost_and_grad(x))
    assert_matches_numpy(c_j, c_n, "cost")
    assert_matches_numpy(g_j, g_n, "gradient")


@pytest.mark.parametrize("s", (2, 3, 4))
def test_problem_gradient_through_the_kernels_matches_finite_differences(s):
    rng = np.random.default_rng(90 + s)
    n, dim = 4, 2
    head, tail, q, T = _problem(rng, s, n, dim, 0.6, 1.6)
    specs = [TrajectorySpec("base", s, head, tail, q, energy_weight=0.5)]
    pens = [VelocityPenalty(0.3, weight=20.0), AccelerationPenalty(0.5, weight=5.0)]
    prob = Problem(specs, T, pens, time_weight=2.0, n_intervals=7)
    x = prob.initial_guess()
    with jitswitch.enabled(True):
        cost, grad = prob.cost_and_grad(x)
        assert cost > 0
        assert_grad_close(grad, central_diff(lambda v: prob.cost_and_grad(v)[0], x), 1e-6, "x")


@pytest.mark.parametrize("s", (2, 3, 4))
def test_energy_gradient_through_the_kernels_matches_finite_differences(s):
    rng = np.random.default_rng(30 + s)
    sol = mc.Minco.solve(s, *_problem(rng, s, 3, 2, 0.6, 1.6))
    c, T = sol.coeffs, sol.durations
    with jitswitch.enabled(True):
        _, g_c, g_t = mc.energy_and_grad(c, T, s)
        fd_c = central_diff(lambda v: mc.energy_and_grad(v, T, s)[0], c)
        fd_t = central_diff(lambda v: mc.energy_and_grad(c, v, s)[0], T)
    assert_grad_close(g_c, fd_c, 1e-6, "dJ/dc")
    assert_grad_close(g_t, fd_t, 1e-6, "dJ/dT")


BAD_INPUTS = [
    ({"durations": [1.0, 0.0, 1.0]}, "duration of piece 1 is 0.0"),
    ({"durations": [1.0, 1.0, -2.0]}, "duration of piece 2"),
    ({"durations": [1.0, np.nan, 1.0]}, "duration of piece 1 is nan"),
    ({"durations": [1.0, np.inf, 1.0]}, "duration of piece 1 is inf"),
    ({"waypoints": np.array([[0, 0, np.nan], [0, 0, 0]])}, "waypoints contains NaN"),
    ({"head": np.full((3, 3), np.inf)}, "head contains NaN or inf"),
    ({"tail": np.array([[np.nan] * 3] * 3)}, "tail contains NaN"),
    ({"waypoints": np.zeros((3, 3))}, "waypoints must have shape"),
    ({"s": 5}, "order s must be one of"),
]


@pytest.mark.parametrize("on", (True, False))
@pytest.mark.parametrize("kwargs,match", BAD_INPUTS)
def test_bad_inputs_raise_the_same_errors_on_both_paths(on, kwargs, match):
    args = valid_solve_args()
    with jitswitch.enabled(on), pytest.raises(ValueError, match=match):
        mc.Minco.solve(**{**args, **kwargs})


@pytest.mark.parametrize("on", (True, False))
def test_bad_arrays_for_the_fast_path_raise(on):
    with jitswitch.enabled(on):
        with pytest.raises(ValueError, match="durations must be positive"):
            PolyTrajectory(np.zeros((2, 4, 1)), [1.0, -1.0])
        sol = mc.Minco.solve(2, np.zeros((2, 1)), np.ones((2, 1)), np.zeros((1, 1)), [1.0, 1.0])
        with pytest.raises(ValueError, match="grad_durations contains NaN"):
            sol.propagate_grad(np.zeros((2, 4, 1)), [np.nan, 0.0])
        lay, tp = mc.layout(3, 2), np.ones((2, 3))  # too few powers: an error, never a bad read
        with pytest.raises(ValueError if on else IndexError):
            mc._factor(lay, tp)


def test_environment_variable_forces_the_numpy_path():
    code = "from pipeline.planning import jitswitch; print(jitswitch.is_enabled())"
    env = {**os.environ, jitswitch.ENV_VAR: "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


def test_switch_restores_the_previous_setting():
    before = jitswitch.is_enabled()
    with jitswitch.enabled(False):
        assert not jitswitch.is_enabled()
        with jitswitch.enabled(True):
            assert jitswitch.is_enabled() == (jitswitch.kernels() is not None)
        assert not jitswitch.is_enabled()
    assert jitswitch.is_enabled() == before


def test_integrate_without_gradients_and_with_a_broadcast_gradient():
    """Edge cases of the dispatch: no gradient terms; a gradient numpy has to broadcast."""
    from pipeline.planning.sampling import integrate

    rng = np.random.default_rng(3)
    T = rng.uniform(0.5, 1.5, 4)
    tp, tinv = power_tables(T, 8)
    x, values = rng.normal(size=(3, 4, 6, 2)), rng.normal(size=(4, 6))
    for grads in ({}, {"base": {1: rng.normal(size=(4, 6, 1))}}):  # (..., 1): numpy broadcasts
        n_coef = {"base": 6} if grads else {}
        a, b = both_paths(
            lambda g=grads, nc=n_coef: integrate(values, g, {"base": x}, T, tp, tinv, 5, nc)
        )
        assert_matches_numpy(a[0], b[0], "cost")
        assert_matches_numpy(a[2], b[2], "dC/dT")
        assert a[1].keys() == b[1].keys() == grads.keys()
        for name in grads:
            assert_matches_numpy(a[1][name], b[1][name], "dC/dc")
