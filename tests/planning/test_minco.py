"""MINCO: optimality conditions, banded solve, evaluation and every gradient."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.planning import minco as mc
from pipeline.planning.penalties import AccelerationPenalty, VelocityPenalty
from pipeline.planning.poly import PolyTrajectory, deriv_basis
from tests.planning.helpers import (
    assert_grad_close,
    central_diff,
    random_minco,
    solve,
    valid_solve_args,
)

CASES = [(s, n, d) for s in (2, 3, 4) for n in (1, 2, 5) for d in (1, 3)]


def _dense_system(s, n, T):
    """The MINCO conditions written out densely, independently of the band layout."""
    nc = 2 * s
    rows = []
    basis = lambda t: deriv_basis(np.array(t), nc)  # noqa: E731  (d, k)

    def row(entries):
        r = np.zeros(nc * n)
        for piece, vec in entries:
            r[nc * piece : nc * (piece + 1)] += vec
        return r

    rows += [row([(0, basis(0.0)[j])]) for j in range(s)]
    for i in range(n - 1):
        rows.append(row([(i, basis(T[i])[0])]))
        rows += [row([(i, basis(T[i])[j]), (i + 1, -basis(0.0)[j])]) for j in range(2 * s - 1)]
    rows += [row([(n - 1, basis(T[-1])[j])]) for j in range(s)]
    return np.array(rows)


@pytest.mark.parametrize("s,n,dim", CASES)
def test_boundary_waypoints_and_continuity_hold(s, n, dim):
    rng = np.random.default_rng(10 * s + n + dim)
    head, tail, q, T = random_minco(rng, s, n, dim)
    traj = solve(s, head, tail, q, T).trajectory
    ends = traj.end_states(2 * s - 1)  # (N, 2s-1, m) at the end of each piece
    starts = np.stack([traj.coeffs[:, k] * math.factorial(k) for k in range(2 * s - 1)], 1)
    np.testing.assert_allclose(starts[0, :s], head, atol=1e-9)
    np.testing.assert_allclose(ends[-1, :s], tail, atol=1e-8)
    if n > 1:
        np.testing.assert_allclose(ends[:-1, 0], q, atol=1e-9)
        np.testing.assert_allclose(ends[:-1], starts[1:], atol=1e-8)


@pytest.mark.parametrize("s", (2, 3, 4))
def test_banded_solve_matches_dense_system(s):
    rng = np.random.default_rng(s)
    n, dim = 6, 2
    head, tail, q, T = random_minco(rng, s, n, dim)
    dense = _dense_system(s, n, T)
    rhs = np.zeros((2 * s * n, dim))
    rhs[:s] = head
    rhs[np.arange(n - 1) * (2 * s) + s] = q  # the dense system puts waypoint rows first per block
    rhs[-s:] = tail
    ref = np.linalg.solve(dense, rhs).reshape(n, 2 * s, dim)
    np.testing.assert_allclose(solve(s, head, tail, q, T).coeffs, ref, atol=1e-9)
    # the layout really is banded with 2s sub- and super-diagonals
    lay = mc.layout(s, n)
    nnz = np.argwhere(lay.template != 0)
    assert lay.template.shape == (2 * s * n, 6 * s + 1)
    assert np.all(nnz[:, 1] >= 2 * s)


def _hermite(states_a, states_b, T, s):
    """Coefficients of the degree 2s-1 polynomial with given derivative states at 0 and T."""
    nc = 2 * s
    A = np.vstack([deriv_basis(np.array(0.0), nc)[:s], deriv_basis(np.array(T), nc)[:s]])
    return np.linalg.solve(A, np.vstack([states_a, states_b]))


@pytest.mark.parametrize("s", (2, 3, 4))
def test_energy_is_minimal_among_interior_derivatives(s):
    rng = np.random.default_rng(40 + s)
    n, dim = 4, 3
    head, tail, q, T = random_minco(rng, s, n, dim)
    sol = solve(s, head, tail, q, T)
    states = np.concatenate([head[None], sol.trajectory.end_states(s)], 0)  # (N+1, s, m)
    base = sol.energy()

    def energy_with(delta):
        st = states.copy()
        st[1:-1, 1:] += delta  # interior derivatives 1..s-1; positions and ends fixed
        coeffs = np.stack([_hermite(st[i], st[i + 1], T[i], s) for i in range(n)])
        return mc.energy_and_grad(coeffs, T, s)[0]

    assert energy_with(np.zeros((n - 1, s - 1, dim))) == pytest.approx(base, rel=1e-9)
    for _ in range(5):
        d = rng.normal(size=(n - 1, s - 1, dim))
        rise_small, rise = energy_with(1e-3 * d) - base, energy_with(1e-1 * d) - base
        assert rise > 0 and rise_small > 0
        assert rise / rise_small == pytest.approx(1e4, rel=1e-3)  # quadratic: no first-order term


@pytest.mark.parametrize("s,n,dim", CASES)
def test_evaluation_matches_finite_differences(s, n, dim):
    rng = np.random.default_rng(7 * s + n + dim)
    traj = solve(s, *random_minco(rng, s, n, dim)).trajectory
    t = rng.uniform(0.0, traj.total_duration, 40)
    t = t[np.min(np.abs(t[:, None] - traj.breakpoints[None]), axis=1) > 1e-4]
    h = 1e-6
    for order in range(2 * s - 1):
        fd = (traj.evaluate(t + h, order) - traj.evaluate(t - h, order)) / (2 * h)
        np.testing.assert_allclose(traj.evaluate(t, order + 1), fd, rtol=1e-5, atol=1e-5)
    assert np.all(traj.evaluate(t, 2 * s) == 0.0)


@pytest.mark.parametrize("s,n,dim", CASES)
def test_energy_gradient(s, n, dim):
    rng = np.random.default_rng(3 * s + n + dim)
    sol = solve(s, *random_minco(rng, s, n, dim))
    c, T = sol.coeffs, sol.durations
    _, g_c, g_t = mc.energy_and_grad(c, T, s)
    assert_grad_close(g_c, central_diff(lambda x: mc.energy_and_grad(x, T, s)[0], c), 1e-6, "dJ/dc")
    assert_grad_close(g_t, central_diff(lambda x: mc.energy_and_grad(c, x, s)[0], T), 1e-6, "dJ/dT")


def _check_propagation(s, head, tail, q, T, cost_and_partials, rtol):
    sol = solve(s, head, tail, q, T)
    _, g_c, g_t = cost_and_partials(sol)
    g = sol.propagate_grad(g_c, g_t)
    total = lambda h, t, qq, TT: cost_and_partials(solve(s, h, t, qq, TT))[0]  # noqa: E731
    assert_grad_close(g.head, central_diff(lambda x: total(x, tail, q, T), head), rtol, "head")
    assert_grad_close(g.tail, central_diff(lambda x: total(head, x, q, T), tail), rtol, "tail")
    assert_grad_close(g.durations, central_diff(lambda x: total(head, tail, q, x), T), rtol, "T")
    if q.size:
        assert_grad_close(
            g.waypoints, central_diff(lambda x: total(head, tail, x, T), q), rtol, "q"
        )


@pytest.mark.parametrize("s,n,dim", CASES)
def test_propagation_of_a_linear_cost_on_coefficients(s, n, dim):
    rng = np.random.default_rng(100 + 10 * s + n + dim)
    head, tail, q, T = random_minco(rng, s, n, dim)
    W, w_t = rng.normal(size=(n, 2 * s, dim)), rng.normal(size=n)

    def cost(sol):
        return float(np.sum(W * sol.coeffs) + w_t @ sol.durations), W, w_t

    _check_propagation(s, head, tail, q, T, cost, 1e-6)


@pytest.mark.parametrize("s,n,dim", CASES)
def test_propagation_of_energy_plus_sampled_penalties(s, n, dim):
    rng = np.random.default_rng(200 + 10 * s + n + dim)
    head, tail, q, T = random_minco(rng, s, n, dim)
    pens = [VelocityPenalty(0.5, weight=3.0), AccelerationPenalty(1.0, weight=0.5)]

    def cost(sol):
        j, g_c, g_t = sol.energy_and_grad()
        for p in pens:
            v = p.cost_and_grad(sol.trajectory, 8)
            j, g_c, g_t = j + v.cost, g_c + v.grad_coeffs["base"], g_t + v.grad_durations
        return j, g_c, g_t

    assert cost(solve(s, head, tail, q, T))[0] > 0
    _check_propagation(s, head, tail, q, T, cost, 2e-6)


def test_single_piece_has_no_waypoints():
    sol = mc.Minco.solve(3, np.zeros((3, 2)), np.ones((3, 2)), np.zeros((0, 2)), [2.0])
    assert sol.waypoints.shape == (0, 2) and sol.n_pieces == 1


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"s": 5}, "order s must be one of"),
        ({"head": np.zeros((2, 3))}, "head must have shape"),
        ({"tail": np.zeros((3, 2))}, "tail must have shape"),
        ({"waypoints": np.zeros((3, 3))}, "waypoints must have shape"),
        ({"durations": [1.0, 0.0, 1.0]}, "duration of piece 1 is 0.0"),
        ({"durations": [1.0, 1.0, -2.0]}, "duration of piece 2"),
        ({"durations": [1.0, np.nan, 1.0]}, "duration of piece 1 is nan"),
        ({"waypoints": np.array([[0, 0, np.nan], [0, 0, 0]])}, "waypoints contains NaN"),
        ({"head": np.full((3, 3), np.inf)}, "head contains NaN or inf"),
        ({"tail": np.array([[np.nan] * 3] * 3)}, "tail contains NaN"),
    ],
)
def test_bad_inputs_name_the_problem(kwargs, match):
    args = valid_solve_args()
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        mc.Minco.solve(**args)


def test_gradient_inputs_are_checked():
    sol = solve(2, *random_minco(np.random.default_rng(0), 2, 3, 2))
    with pytest.raises(ValueError, match="grad_coeffs must have shape"):
        sol.propagate_grad(np.zeros((3, 4, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="grad_durations contains NaN"):
        sol.propagate_grad(np.zeros((3, 4, 2)), np.array([0.0, np.nan, 0.0]))


def test_evaluation_and_sampling_bounds():
    traj = solve(3, *random_minco(np.random.default_rng(1), 3, 3, 3)).trajectory
    with pytest.raises(ValueError, match="must lie in"):
        traj.evaluate([traj.total_duration + 0.1])
    with pytest.raises(ValueError, match="NaN"):
        traj.evaluate([np.nan])
    with pytest.raises(ValueError, match="dt must be positive"):
        traj.sample(0.0)
    t, (p,) = traj.sample(0.005)
    assert t[0] == 0.0 and t[-1] == pytest.approx(traj.total_duration)
    assert np.all(np.diff(t) <= 0.005 + 1e-12)
    np.testing.assert_allclose(p[-1], traj.end_states(1)[-1, 0], atol=1e-12)
    with pytest.raises(ValueError, match="durations"):
        PolyTrajectory(np.zeros((2, 4, 1)), [1.0, -1.0])
