"""Progress-parameterised MINCO realization (eq. 5-6): exact gradients, monotone phases."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.config.errors import ConfigError
from pipeline.planning import jitswitch
from pipeline.runtime.realization import realize as R
from tests.runtime.support import (
    limits,
    make_path,
    runtime_config,
    state_on,
    table_below,
    wall_beside,
)


def _problem(scene=None, jitter: float = 0.0, envelope=None, path=None, **w):
    path = make_path() if path is None else path
    head = state_on(path, 0.55, rate=0.9)
    head = dataclasses.replace(head, pos=head.pos + np.array([0.02, -0.01, 0.005]))
    weights = dataclasses.replace(runtime_config().realize, **w)
    lim = dataclasses.replace(limits(scene), envelope=envelope)
    return R.ProgressProblem(path, head, 0.55, 0.8, 0.25, lim, weights)


def _fd(fun, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (fun(x + e) - fun(x - e)) / (2 * h)
    return g


@pytest.mark.parametrize("jit", [True, False])
@pytest.mark.parametrize("scene", ["none", "wall", "table"])
def test_cost_gradient_matches_finite_differences(jit, scene):
    with jitswitch.enabled(jit):
        wall = wall_beside(make_path(), 0.05) if scene == "wall" else None
        # the table cuts 1 cm into the gripper's path: the whole-body term is active
        env = table_below(make_path(), -0.01) if scene == "table" else None
        pp = _problem(wall, envelope=env)
        assert pp.collision_active == (scene != "none")
        rng = np.random.default_rng(3)
        x = pp.x0 + 0.03 * rng.standard_normal(pp.x0.size)
        cost, g = pp.cost_and_grad(x)
        num = _fd(lambda y: pp.cost_and_grad(y)[0], x)
    assert np.isfinite(cost)
    np.testing.assert_allclose(g, num, rtol=2e-4, atol=2e-4 * max(1.0, np.abs(num).max()))


def test_compiled_tracking_term_equals_the_numpy_reference():
    out = {}
    for jit in (True, False):
        with jitswitch.enabled(jit):
            pp = _problem()
            x = pp.x0 + 0.05 * np.random.default_rng(4).standard_normal(pp.x0.size)
            out[jit] = pp.cost_and_grad(x)
    assert out[True][0] == pytest.approx(out[False][0], rel=1e-11)
    np.testing.assert_allclose(out[True][1], out[False][1], rtol=1e-9, atol=1e-9)


def test_vertex_phases_are_strictly_monotone_for_any_parameters():
    rng = np.random.default_rng(5)
    for _ in range(200):
        eta, eta_rho = 3 * rng.standard_normal(4), 3 * rng.standard_normal()
        phi, *_ = R.vertex_phases(eta, eta_rho, 0.8, 2.5)
        full = np.concatenate([[0.8], phi, [2.5]])
        assert np.all(np.diff(full) > 0)


def test_phase_and_progress_gradients_match_finite_differences():
    rng = np.random.default_rng(6)
    eta, eta_rho = rng.standard_normal(3), 0.7
    g_phi = rng.standard_normal(4)

    def lin(v):
        return float(g_phi @ R.vertex_phases(v[:3], v[3], 0.8, 2.5)[0])

    v = np.concatenate([eta, [eta_rho]])
    _, c, pi, rho = R.vertex_phases(eta, eta_rho, 0.8, 2.5)
    g_eta, g_rho = R.vertex_phases_grad(g_phi, c, pi, rho, 0.8, 2.5)
    np.testing.assert_allclose(np.append(g_eta, g_rho), _fd(lin, v), rtol=1e-6, atol=1e-8)
    # some intervals below the anti-stagnation rate
    w = dataclasses.replace(runtime_config().realize, min_rate=0.9)
    phi_all = np.array([0.8, 1.0, 1.5, 1.7, 2.3])
    T = np.array([0.3, 0.4, 0.5, 0.35])

    def prog(y):
        return R.progress_cost(y[:5], y[5:9], y[9], w)[0]

    y = np.concatenate([phi_all, T, [0.8]])
    _, g_p, g_t, g_r = R.progress_cost(phi_all, T, 0.8, w)
    np.testing.assert_allclose(
        np.concatenate([g_p, g_t, [g_r]]), _fd(prog, y), rtol=1e-6, atol=1e-7
    )


def test_the_solution_starts_at_the_active_command_and_follows_the_path():
    pp = _problem()
    real = pp.solve()
    head = pp.problem.specs
    base0 = np.stack([real.base.evaluate(np.array([0.0]), d)[0] for d in range(4)])
    np.testing.assert_allclose(base0, head["base"].head, atol=1e-9)  # p, v, a, j fixed
    np.testing.assert_allclose(
        real.yaw.evaluate(np.array([0.0]))[0], head["yaw"].head[0], atol=1e-9
    )
    np.testing.assert_allclose(
        real.arm.evaluate(np.array([0.0]), 1)[0], head["arm"].head[1], atol=1e-9
    )
    assert np.all(np.diff(real.phases[1:]) > 0) and real.phases[0] == 0.55
    # after the bridge the base tracks q(s(t)) closely
    knots = np.concatenate([[0.0], np.cumsum(real.durations)])
    t = np.linspace(knots[1], knots[-2], 50)
    s = np.interp(t, knots, real.phases)
    err = np.linalg.norm(real.base.evaluate(t) - pp.path.evaluate(s)[:, :3], axis=1)
    assert err.max() < 0.02
    rates = np.diff(real.phases[1:-1]) / real.durations[1:-1]
    assert np.all(rates > 0.5) and np.all(rates < 1.5)


def test_collision_term_is_only_priced_near_obstacles():
    assert not _problem(wall_beside(make_path(), 2.0)).collision_active
    assert _problem(wall_beside(make_path(), 0.05)).collision_active
    assert not _problem(envelope=table_below(make_path(), 1.0)).collision_active
    assert _problem(envelope=table_below(make_path(), 0.05)).collision_active


def test_the_whole_body_term_lifts_the_gripper_out_of_the_table():
    from pipeline.planning.collision import clearances
    from pipeline.runtime.realization.path import WholeBodyPath
    from tests.runtime.support import chunk_arrays

    pos, yaw, theta, grip = chunk_arrays()
    s = (np.arange(pos.shape[0]) + 1) * 0.25
    pos[:, 2] -= 0.08 * np.exp(-(((s - 1.6) / 0.35) ** 2))  # an 8 cm dip after the takeover
    path = WholeBodyPath(pos, yaw, theta, grip, t_obs=0.0)
    env = table_below(path, -0.03)  # the dip puts the gripper 3 cm into the table
    group = env.groups[0]

    def lowest(r):
        t = np.linspace(0.0, r.base.total_duration, 400)
        d = clearances(
            group.scene,
            env.params,
            r.base.evaluate(t),
            r.base.evaluate(t, 2),
            r.yaw.evaluate(t)[:, 0],
            r.arm.evaluate(t),
        )
        return float(d[:, list(group.spheres), :].min())

    free = _problem(path=path).solve()  # without the envelope the realization follows it in
    assert lowest(free) < -0.01
    assert lowest(_problem(path=path, envelope=env).solve()) > 0.0


UP10 = np.array([0.0, 0.0, 0.1])


def test_clear_pose_moves_a_hover_out_of_the_envelopes_margins():
    path = make_path()
    env = table_below(path, -0.03)
    q = path.evaluate(np.array([path.s0]))[0]
    out = R.clear_pose(env, q[:3], float(q[3]), q[4:7])
    assert out[2] - q[2] == pytest.approx(0.03 + 0.008, abs=2e-3)  # straight up, margin kept
    np.testing.assert_array_equal(out[:2], q[:2])
    high = R.clear_pose(env, q[:3] + UP10, float(q[3]), q[4:7])
    np.testing.assert_array_equal(high, q[:3] + UP10)  # already clear: untouched


def test_weights_are_validated():
    w = runtime_config().realize
    with pytest.raises(ConfigError, match=r"runtime\.realize\.cross_track"):
        dataclasses.replace(w, cross_track=1.0, along_track=2.0)
    with pytest.raises(ConfigError, match=r"runtime\.realize\.intervals"):
        dataclasses.replace(w, intervals=0)
    with pytest.raises(ConfigError, match=r"runtime\.realize\.collision must be finite"):
        dataclasses.replace(w, collision=float("inf"))
    with pytest.raises(ValueError, match="s_join"):
        R.ProgressProblem(make_path(), state_on(make_path(), 0.5), 0.5, 2.6, 0.2, limits(), w)


def test_the_rest_at_the_path_end_is_held_inside_the_joint_limits():
    from pipeline.runtime.realization.path import WholeBodyPath
    from tests.runtime.support import chunk_arrays

    pos, yaw, theta, grip = chunk_arrays()
    lim = limits()
    theta[-3:, 2] = lim.arm.upper[2] + 0.2  # the chunk ends 0.2 rad past joint 3's limit
    path = WholeBodyPath(pos, yaw, theta, grip, t_obs=0.0)
    real = _problem(path=path).solve()
    end = real.arm.evaluate(np.array([real.arm.total_duration]))[0]
    assert end[2] == pytest.approx(lim.arm.upper[2])
    assert np.all(
        real.arm.evaluate(np.linspace(0, real.arm.total_duration, 200))[:, 2]
        < lim.arm.upper[2] + 0.05
    )
