"""The fused, compiled Problem evaluation (pipeline.planning.fused) against the numpy path.

Every penalty kernel of ``_penalty_jit`` is compared with its numpy
``evaluate`` on random samples, and its gradient is finite-differenced
through :meth:`Problem.cost_and_grad` (waypoints and time variables); whole
problems (several trajectories, fixed waypoints or durations, energy
weights, penalties with and without a kernel) must agree with the numpy
path to 1e-10 relative and raise the same errors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.planning import jitswitch
from pipeline.planning import penalties as P
from pipeline.planning.bounds import ArmBounds
from pipeline.planning.fused import kernel_spec
from pipeline.planning.optimize import Problem, TrajectorySpec
from pipeline.planning.polytope import Polyhedron
from pipeline.planning.timemap import tau_map
from tests.planning.helpers import assert_grad_close, assert_matches_numpy, both_paths, central_diff
from tests.planning.test_optimize import _whole_body_problem

pytestmark = pytest.mark.skipif(not jitswitch.available(), reason="numba unavailable")

ARM = ArmBounds((-0.3, -0.2, -0.4), (0.3, 0.4, 0.2), (0.5, 0.6, 0.4))
HINGE = P.CubicHinge()


def _corridor(n: int, dim: int) -> P.CorridorPenalty:
    rng = np.random.default_rng(dim)
    eye = np.eye(dim)
    a = np.vstack([eye, -eye, rng.normal(size=(2, dim))])
    b = np.concatenate([np.full(2 * dim, 0.5), [0.2, 0.2]])
    polys = [Polyhedron.box([-0.3] * dim, [0.2] * dim), Polyhedron(a, b)]
    return P.CorridorPenalty(polys, [i % 2 for i in range(n)], margin=0.05, weight=10.0)


# (penalty factory taking the number of pieces, trajectory, dimension, order s)
PENALTIES = {
    "velocity": (lambda n: P.VelocityPenalty(0.3, weight=2.0), "base", 3, 3),
    "velocity-hinge-2d": (lambda n: P.VelocityPenalty(0.3, fn=HINGE), "base", 2, 2),
    "acceleration": (lambda n: P.AccelerationPenalty(0.5, weight=3.0), "base", 3, 4),
    "acceleration-hinge": (lambda n: P.AccelerationPenalty(0.5, fn=HINGE), "base", 3, 3),
    "thrust": (lambda n: P.ThrustPenalty(9.6, 10.0, weight=2.0), "base", 3, 4),
    "thrust-max-only": (lambda n: P.ThrustPenalty(None, 9.9, fn=HINGE), "base", 3, 3),
    "thrust-min-only": (lambda n: P.ThrustPenalty(9.7, None), "base", 3, 3),
    "tilt": (lambda n: P.TiltPenalty(0.03, weight=5.0), "base", 3, 4),
    "body-rate": (lambda n: P.BodyRatePenalty(0.1, weight=5.0), "base", 3, 4),
    "body-rate-hinge": (lambda n: P.BodyRatePenalty(0.1, fn=HINGE), "base", 3, 3),
    "yaw-rate": (lambda n: P.YawRatePenalty(0.2, weight=3.0), "yaw", 1, 2),
    "joint-limit": (lambda n: P.JointLimitPenalty(ARM, weight=4.0), "arm", 3, 2),
    "joint-rate": (lambda n: P.JointRatePenalty(ARM, weight=5.0, fn=HINGE), "arm", 3, 2),
    "corridor": (lambda n: _corridor(n, 3), "base", 3, 3),
    "corridor-2d": (lambda n: _corridor(n, 2), "base", 2, 2),
}


def _one_traj_problem(key: str, n: int = 3, seed: int = 0, **kw) -> Problem:
    make, traj, dim, s = PENALTIES[key]
    rng = np.random.default_rng(seed)
    head, tail = rng.normal(0.0, 0.6, (s, dim)), rng.normal(0.0, 0.6, (s, dim))
    head[0], tail[0] = 0.0, 0.3  # inside the corridor boxes
    q = rng.normal(0.0, 0.3, (n - 1, dim))
    spec = TrajectorySpec(traj, s, head, tail, q, energy_weight=0.7)
    return Problem(
        [spec], rng.uniform(0.5, 1.0, n), [make(n)], time_weight=2.0, n_intervals=5, **kw
    )


def test_every_planner_penalty_has_a_kernel():
    dims = {"base": 3, "yaw": 1, "arm": 3}
    for key, (make, traj, dim, _) in PENALTIES.items():
        assert kernel_spec(make(4), {**dims, traj: dim}, 4) is not None, key
    assert kernel_spec(_corridor(4, 3), dims, 5) is None  # assignment of another piece count


def test_penalties_without_a_kernel_stay_on_numpy():
    class Custom(P.VelocityPenalty):
        def evaluate(self, samples):
            v, g = super().evaluate(samples)
            return 2.0 * v, {n: {d: 2.0 * x for d, x in by.items()} for n, by in g.items()}

    class Halved(P.SmoothL1):
        pass

    dims = {"base": 3, "yaw": 1}
    assert kernel_spec(Custom(0.3), dims, 3) is None
    assert kernel_spec(P.VelocityPenalty(0.3, fn=Halved()), dims, 3) is None
    assert kernel_spec(P.TiltPenalty(0.1, traj="yaw"), dims, 3) is None  # 1-D: numpy raises
    assert kernel_spec(P.JointRatePenalty(ARM, traj="yaw"), dims, 3) is None
    # and such a problem still matches the numpy path, the custom penalty run in between
    prob = _one_traj_problem("velocity")
    prob = Problem(
        list(prob.specs.values()), prob.durations0, [Custom(0.3, weight=3.0), *prob.penalties]
    )
    x = prob.initial_guess()
    (c_j, g_j), (c_n, g_n) = both_paths(lambda: prob.cost_and_grad(x))
    with jitswitch.enabled(True):
        assert len(prob.fused_evaluator()._py) == 1
    assert_matches_numpy(c_j, c_n, "cost")
    assert_matches_numpy(g_j, g_n, "gradient")


@pytest.mark.parametrize("key", sorted(PENALTIES))
def test_penalty_kernels_match_their_numpy_evaluate(key):
    """Values and sample gradients of one kernel call against ``evaluate``, weighted."""
    from pipeline.planning import _penalty_jit as pk

    make, traj, dim, _ = PENALTIES[key]
    n, n_n = 4, 7
    pen = make(n)
    spec = kernel_spec(pen, {traj: dim}, n)
    rng = np.random.default_rng(len(key))
    x = rng.normal(0.0, 0.7, (5, dim, n, n_n))  # (order, dimension, piece, node)
    x[2] *= 2.0
    g0, v0 = rng.normal(size=(4, dim, n, n_n)), rng.normal(size=(n, n_n))
    g, v = g0.copy(), v0.copy()
    fn, mu = (0, pen.fn.mu) if isinstance(pen.fn, P.SmoothL1) else (1, 0.0)
    status = getattr(pk, spec.kernel)(x, g, v, float(pen.weight), fn, mu, *spec.args)
    assert not status
    val, grads = pen.evaluate({traj: x.transpose(0, 2, 3, 1)})
    assert np.any(val > 0), "choose samples that activate the penalty"
    assert_matches_numpy(v - v0, pen.weight * val, "values")
    want = np.zeros_like(g0)
    for d, gd in grads[traj].items():
        want[d] = pen.weight * np.moveaxis(gd, -1, 0)
    assert set(grads[traj]) == set(spec.writes)
    assert_matches_numpy(g - g0, want, "sample gradients")


@pytest.mark.parametrize("key", sorted(PENALTIES))
def test_fused_gradient_of_every_penalty_matches_finite_differences(key):
    prob = _one_traj_problem(key, seed=7)
    x = prob.initial_guess()
    with jitswitch.enabled(True):
        _, grad = prob.cost_and_grad(x)
        assert _penalty_part(prob, x) > 1e-3, "choose inputs that activate the penalty"
        fd = central_diff(lambda y: prob.cost_and_grad(y)[0], x)
    assert_grad_close(grad, fd, 2e-6, key)
    (c_j, g_j), (c_n, g_n) = both_paths(lambda: prob.cost_and_grad(x))
    assert_matches_numpy(c_j, c_n, "cost")
    assert_matches_numpy(g_j, g_n, "gradient")


def _penalty_part(prob: Problem, x) -> float:
    return sum(v for k, v in prob.result_at(x, None).costs.items() if k.startswith("penalty"))


@pytest.mark.parametrize("n", (1, 2, 6))
@pytest.mark.parametrize("durations", (True, False))
def test_whole_body_problem_matches_the_numpy_path(n, durations):
    rng = np.random.default_rng(10 + n)
    prob = _whole_body_problem(rng, n=n, optimize_durations=durations)
    x = prob.initial_guess() + rng.normal(0.0, 0.05, prob.initial_guess().shape)
    (c_j, g_j), (c_n, g_n) = both_paths(lambda: prob.cost_and_grad(x))
    assert_matches_numpy(c_j, c_n, "cost")
    assert_matches_numpy(g_j, g_n, "gradient")
    with jitswitch.enabled(True):
        ev = prob.fused_evaluator()
    assert [type(p).__name__ for p in ev._py] == ["CollisionPenalty"]  # the rest compiled
    np.testing.assert_allclose(ev.durations, prob.unpack(x)[1], rtol=1e-15)


def test_fixed_waypoints_energy_weights_and_no_penalties():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(4, 2))
    specs = [
        TrajectorySpec("a", 3, rng.normal(size=(3, 2)), rng.normal(size=(3, 2)), q, 0.3, (0, 2)),
        TrajectorySpec("b", 2, np.zeros((2, 1)), np.ones((2, 1)), q[:, :1], 2.5, (3,)),
    ]
    for pens in ((), (P.VelocityPenalty(0.4, "a", 3.0), P.AccelerationPenalty(0.5, "b"))):
        prob = Problem(specs, rng.uniform(0.5, 1.5, 5), pens, time_weight=0.5, n_intervals=4)
        x = prob.initial_guess() + rng.normal(0.0, 0.1, prob.initial_guess().size)
        (c_j, g_j), (c_n, g_n) = both_paths(lambda prob=prob, x=x: prob.cost_and_grad(x))
        assert_matches_numpy(c_j, c_n, "cost")
        assert_matches_numpy(g_j, g_n, "gradient")
        with jitswitch.enabled(True):
            fd = central_diff(lambda y, prob=prob: prob.cost_and_grad(y)[0], x)
        assert_grad_close(g_j, fd, 1e-6, "dC/dx")


@pytest.mark.parametrize("on", (True, False))
def test_errors_are_the_numpy_paths(on):
    prob = _whole_body_problem(np.random.default_rng(5))
    x = prob.initial_guess()
    with jitswitch.enabled(on):
        far = x.copy()
        far[-1] = -1e6
        cost, grad = prob.cost_and_grad(far)
        assert cost == math.inf and grad.shape == x.shape and not grad.any()
        bad = x.copy()
        bad[4] = np.nan
        with pytest.raises(ValueError, match="NaN or inf: free waypoint 1 of 'base'"):
            prob.cost_and_grad(bad)
        # x = -g t^2 / 2, a base that falls freely: the thrust direction (and tilt) is undefined
        specs = [TrajectorySpec("base", 2, np.zeros((2, 3)), [[0, 0, -4.905], [0, 0, -9.81]], [])]
        fall = Problem(specs, [1.0], [P.TiltPenalty(0.1)], optimize_durations=False)
        with pytest.raises(ValueError, match="free fall"):
            fall.cost_and_grad(fall.initial_guess())


def test_tau_map_kernel_matches_the_time_map():
    from pipeline.planning import _fused_jit as fk

    tau = np.concatenate([np.linspace(-30.0, 30.0, 101), [0.0, -0.0, 1e-300, -1e-300]])
    t, dt = np.empty_like(tau), np.empty_like(tau)
    fk.tau_map(tau, t, dt)
    ref_t, ref_dt = tau_map(tau)
    np.testing.assert_array_equal(t, ref_t)
    np.testing.assert_array_equal(dt, ref_dt)


def test_cache_stamps_follow_the_kernel_sources():
    """numba only watches a function's own file; the fused kernels also carry the others'."""
    from pipeline.planning import _fused_jit as fk

    for disp in (fk.forward, fk.backward):
        stamp = disp._cache._cache_file._source_stamp
        assert isinstance(stamp, tuple) and isinstance(stamp[-1], str) and len(stamp[-1]) == 64


def test_pickled_and_copied_problems_rebuild_their_buffers():
    """numpy views do not survive pickling: the evaluator is rebuilt, not restored."""
    import copy
    import pickle

    prob = _whole_body_problem(np.random.default_rng(0))
    x = prob.initial_guess()
    with jitswitch.enabled(True):
        want = prob.cost_and_grad(x)
        for other in (pickle.loads(pickle.dumps(prob)), copy.deepcopy(prob)):
            cost, grad = other.cost_and_grad(x)
            assert cost == want[0] and np.array_equal(grad, want[1])
