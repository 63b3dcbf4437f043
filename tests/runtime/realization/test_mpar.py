"""Every MPAR step of Sec. V-B/C and the takeover's accept / reject behaviour."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.data.encoding import WorldChunk
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.realization import mpar as M
from pipeline.runtime.realization.path import DEFAULT_SCALES, HandoffState
from pipeline.runtime.realization.trajectory import CommandState
from tests.runtime.support import (
    Fixed,
    chunk_arrays,
    hold_at,
    limits,
    make_path,
    runtime_config,
    state_on,
)

Z3 = np.zeros(3)
DEFAULT_ALL = DEFAULT_PARAMS.collision_spheres


def _chunk(**kw) -> WorldChunk:
    pos, yaw, theta, grip = chunk_arrays(**kw)
    return WorldChunk(joints=theta, grip=grip, pos=pos, yaw=yaw)


def _measured(cmd: CommandState, dp=Z3, dv=Z3, da=Z3) -> M.MeasuredState:
    x = HandoffState(cmd.pos + dp, cmd.vel + dv, cmd.yaw, cmd.yaw_rate, cmd.theta, cmd.theta_dot)
    return M.MeasuredState(x, cmd.acc + da)


def test_handoff_is_scheduled_by_the_paper_rule_within_the_committed_horizon():
    assert M.schedule_handoff(1.0, 1.1, 9.0, 0.3, 0.1) == pytest.approx(1.3)  # t_o + T_target
    assert M.schedule_handoff(1.0, 1.5, 9.0, 0.3, 0.1) == pytest.approx(1.6)  # t_r + T_lead
    assert M.schedule_handoff(1.0, 1.1, 1.25, 0.3, 0.1) == pytest.approx(1.25)  # horizon binds
    assert M.schedule_handoff(1.0, 1.5, 1.2, 0.3, 0.1) == pytest.approx(1.6)  # ended: hold


def test_residual_propagation_follows_equation_2():
    path = make_path()
    cmd_r, cmd_h = state_on(path, 1.0), state_on(path, 1.3)
    dp, dv, da = np.array([0.02, 0, 0]), np.array([0, 0.1, 0]), np.array([0, 0, 0.4])
    x = M.predict_handoff(_measured(cmd_r, dp, dv, da), cmd_r, cmd_h, 0.3)
    np.testing.assert_allclose(x.pos, cmd_h.pos + dp + dv * 0.3 + 0.5 * da * 0.09)
    np.testing.assert_allclose(x.vel, cmd_h.vel + dv + da * 0.3)
    np.testing.assert_allclose(x.theta, cmd_h.theta)
    same = M.predict_handoff(_measured(cmd_r), cmd_r, cmd_h, 0.3)
    np.testing.assert_allclose(same.pos, cmd_h.pos) and np.testing.assert_allclose(
        same.vel, cmd_h.vel
    )
    # yaw residual across the seam is wrapped
    seam = dataclasses.replace(cmd_r, yaw=np.pi - 0.01)
    m = M.MeasuredState(dataclasses.replace(_measured(seam).state, yaw=-np.pi + 0.01), seam.acc)
    assert M.predict_handoff(m, seam, cmd_h, 0.0).yaw == pytest.approx(cmd_h.yaw + 0.02)


def test_projection_is_accepted_when_it_improves_and_within_the_bound():
    path = make_path()
    x = state_on(path, 1.0).handoff()
    ps = runtime_config().projection
    a = M.align_phase(path, x, 1.3, ps, DEFAULT_SCALES)  # nominal is 0.3 s ahead of truth
    assert a.accepted and a.s_hat == pytest.approx(1.0, abs=5e-3) and a.d_hat < a.d_nom
    on = M.align_phase(path, x, 1.0, ps, DEFAULT_SCALES)  # nominal already right
    assert not on.accepted and on.s_hat == 1.0 and on.reason == "no improvement on s_nom"
    far = dataclasses.replace(x, pos=x.pos + np.array([0, 2.0, 0]))
    out = M.align_phase(path, far, 1.3, ps, DEFAULT_SCALES)
    assert not out.accepted and out.s_hat == 1.3 and out.reason == "outside the recovery bound"
    narrow = M.align_phase(path, x, 1.8, dataclasses.replace(ps, back=0.2), DEFAULT_SCALES)
    assert narrow.s_hat == pytest.approx(1.6, abs=1e-9)  # only inside W(s_nom)


@pytest.mark.parametrize("rate", [1.0, 0.6])
def test_the_bridge_is_c2_at_both_ends(rate):
    path = make_path()
    on = state_on(path, 0.9)
    cmd = dataclasses.replace(on, pos=on.pos + np.array([0.03, 0.01, 0]))
    t_b, s_join = 0.4, 0.9 + rate * 0.4
    base, yaw, arm = M._bridge_pieces(path, cmd, s_join, t_b, rate)
    q = [path.evaluate(np.array([s_join]), d)[0] for d in range(3)]
    for d, (start, end) in enumerate(
        [(cmd.pos, q[0][:3]), (cmd.vel, rate * q[1][:3]), (cmd.acc, rate**2 * q[2][:3])]
    ):
        np.testing.assert_allclose(base.evaluate(np.array([0.0]), d)[0], start, atol=1e-10)
        np.testing.assert_allclose(base.evaluate(np.array([t_b]), d)[0], end, atol=1e-9)
    np.testing.assert_allclose(arm.evaluate(np.array([t_b]), 1)[0], rate * q[1][4:], atol=1e-9)
    np.testing.assert_allclose(yaw.evaluate(np.array([0.0]), 1)[0], [cmd.yaw_rate], atol=1e-10)


def test_bridge_search_respects_the_limits_or_finds_none():
    path = make_path()
    cmd = state_on(path, 0.5, rate=0.0)  # at rest on the path
    b = M.search_bridge(path, cmd, 0.5, runtime_config().bridge, limits())
    assert b is not None and b.s_join == pytest.approx(0.5 + b.rate * b.t_b)
    t = np.linspace(0, b.t_b, 100)
    assert np.linalg.norm(b.base.evaluate(t, 1), axis=1).max() <= 1.0
    assert np.linalg.norm(b.base.evaluate(t, 2), axis=1).max() <= 2.0
    assert M.search_bridge(path, cmd, 0.5, runtime_config().bridge, limits(a_max=0.01)) is None


def _takeover(align=True, lim=None, **kw):
    lim = limits() if lim is None else lim
    return M.Takeover(dataclasses.replace(runtime_config(), **kw), lim, lim, align=align)


def test_an_accepted_takeover_continues_the_active_command_exactly():
    path = make_path()
    active = hold_at(path, 0.25)  # the robot hovers at the path's start
    res = _takeover()(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert res.accepted and res.t_h == pytest.approx(0.7)
    cmd = active.command(res.t_h)
    new = res.trajectory.command(res.t_h)
    for a, b in [
        (new.pos, cmd.pos),
        (new.vel, cmd.vel),
        (new.acc, cmd.acc),
        (new.theta, cmd.theta),
    ]:
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert res.alignment.accepted and res.s_tilde < res.s_nom  # the robot did not progress
    times = np.linspace(res.t_h, res.trajectory.t_end, 200)
    phases = [res.trajectory.phase_at(t) for t in times]
    assert np.all(np.diff(phases) >= -1e-12)  # progress is monotone
    assert res.feasibility.ok and not res.unsafe and res.realize_ms > 0


def test_nominal_time_takes_over_at_the_elapsed_phase():
    path = make_path()
    active = hold_at(path, 0.25)
    res = _takeover(align=False)(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert res.alignment is None and res.s_tilde == pytest.approx(res.s_nom)


def test_gripper_triggers_on_retimed_progress():
    path = make_path()
    res = _takeover()(
        _chunk(), 0.0, 0.6, _measured(hold_at(path, 0.25).command(0.6)), hold_at(path, 0.25)
    )
    traj = res.trajectory
    times = np.arange(res.t_h, traj.t_end, 0.002)
    phases = np.array([traj.phase_at(t) for t in times])
    grips = np.array([traj.grip_at(t) for t in times])
    switch = times[np.argmax(grips > 0.5)]
    assert traj.phase_at(switch) >= path.s[6] - 1e-9  # g_6 = 1 at s_6 = 1.75
    assert traj.phase_at(switch - 0.002) < path.s[6]
    assert not np.any(grips[phases < path.s[6] - 1e-9] > 0.5)


def _closed_takeover(grip: np.ndarray):
    """MPAR takes over at phase ~0.7 from a committed trajectory whose gripper is closed."""
    path = make_path()
    closed = dataclasses.replace(hold_at(path, 0.7), grip=1.0)
    pos, yaw, theta, _ = chunk_arrays()
    chunk = WorldChunk(joints=theta, grip=grip, pos=pos, yaw=yaw)
    res = _takeover()(chunk, 0.0, 0.6, _measured(closed.command(0.6)), closed)
    traj = res.trajectory
    times = np.arange(res.t_h, traj.t_end, 0.002)
    return path, traj, times, np.array([traj.grip_at(t) for t in times])


def test_a_takeover_landing_during_a_close_keeps_the_gripper_closed():
    # the new chunk still says open at the waypoints the robot has passed (s = 0.25, 0.5)
    # and closes from s = 0.75: the committed close must not be undone in between
    grip = (np.arange(10) >= 2).astype(float)
    path, traj, times, grips = _closed_takeover(grip)
    assert path.s[1] < traj.phase_at(times[0]) < path.s[2]  # the takeover lands between them
    assert traj.first_waypoint == 2
    assert np.all(grips == 1.0)


def test_after_a_takeover_a_later_waypoints_release_still_fires_at_its_phase():
    grip = (np.arange(10) < 5).astype(float)  # closed, then open from s_5 = 1.5
    path, traj, times, grips = _closed_takeover(grip)
    phases = np.array([traj.phase_at(t) for t in times])
    assert np.all(grips[phases < path.s[5] - 1e-9] == 1.0)
    assert np.all(grips[phases >= path.s[5]] == 0.0) and np.any(phases >= path.s[5])


def test_rejection_keeps_the_committed_trajectory():
    path = make_path()
    active = hold_at(path, 0.25)
    tight = limits(a_max=0.01)
    res = _takeover(lim=tight)(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert not res.accepted and res.trajectory is None and res.reason == "no admissible bridge"
    late = _takeover()(_chunk(), 0.0, 2.2, _measured(active.command(2.2)), active)
    assert not late.accepted and "expired" in late.reason


def test_dense_check_before_commitment_and_unsafe_publication():
    path = make_path()
    active = Fixed(state_on(path, 0.8))
    opt, check = limits(v_max=1.0), limits(v_max=0.05)  # the check's limit is far tighter
    tk = M.Takeover(runtime_config(), opt, check)
    res = tk(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert not res.accepted and res.reason.startswith("dense check") and not res.feasibility.ok
    loose = M.Takeover(dataclasses.replace(runtime_config(), check_before_commit=False), opt, check)
    res = loose(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert res.accepted and res.unsafe


def test_body_clearance_equals_the_planners_on_the_body_spheres():
    from pipeline.planning.collision import clearances
    from pipeline.runtime.realization.clearance import BodySpheres
    from tests.runtime.support import wall_beside

    lim = limits()
    rng = np.random.default_rng(8)
    pos = make_path().evaluate(np.linspace(0.3, 2.4, 30))[:, :3]
    acc, yaw = rng.normal(0, 1.0, (30, 3)), rng.uniform(-3, 3, 30)
    scene = wall_beside(make_path(), 0.05)
    ours = BodySpheres(lim.params).clearance(scene, pos, acc, yaw)
    ref = clearances(scene, lim.params, pos, acc, yaw, np.zeros((30, 3)))
    np.testing.assert_allclose(ours, ref, atol=1e-12)
    with pytest.raises(ValueError, match="base-body"):
        BodySpheres(dataclasses.replace(lim.params, collision_spheres=DEFAULT_ALL))


def test_the_dense_check_prices_clearance_against_nearby_obstacles():
    from tests.runtime.support import wall_beside

    path = make_path()
    active = hold_at(path, 0.25)
    blocked = limits(wall_beside(path, gap=-0.05))  # the wall cuts through the path
    res = _takeover(lim=blocked)(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert not res.accepted and "clearance" in res.reason
    free = limits(wall_beside(path, gap=1.5))
    res = _takeover(lim=free)(_chunk(), 0.0, 0.6, _measured(active.command(0.6)), active)
    assert res.accepted and res.feasibility["clearance"].worst > 1.0


def test_post_hoc_phase_breaks_ties_on_stationary_stretches_toward_s_nom():
    from pipeline.runtime.realization.path import WholeBodyPath

    k = 10
    still = np.tile(np.array([1.0, 2.0, 1.2]), (k, 1))  # the path stands still (gripper close)
    path = WholeBodyPath(still, np.zeros(k), np.zeros((k, 3)), np.zeros(k), t_obs=0.0)
    x = HandoffState(still[0], Z3, 0.0, 0.0, Z3, Z3)
    assert M.post_hoc_phase(path, x, DEFAULT_SCALES, prefer=1.3) == pytest.approx(1.3, abs=0.01)
    moving = make_path()  # on a moving path the unique minimum wins whatever is preferred
    on = state_on(moving, 1.0).handoff()
    assert M.post_hoc_phase(moving, on, DEFAULT_SCALES, prefer=2.0) == pytest.approx(1.0, abs=0.03)


def test_the_dense_check_prices_the_whole_body_envelope():
    from tests.runtime.support import table_below

    path = make_path()
    active = hold_at(path, 0.25)
    measured = _measured(active.command(0.6))
    above = dataclasses.replace(limits(), envelope=table_below(path, -0.3))  # 30 cm too high
    res = _takeover(lim=above)(_chunk(), 0.0, 0.6, measured, active)
    assert not res.accepted and "clearance support/gripper" in res.reason
    assert res.feasibility["clearance support/gripper"].worst < 0.0
    below = dataclasses.replace(limits(), envelope=table_below(path, 0.05))
    res = _takeover(lim=below)(_chunk(), 0.0, 0.6, measured, active)
    assert res.accepted
    check = res.feasibility["clearance support/gripper"]
    assert check.limit == 0.008 and check.limit < check.worst < 0.05  # the tilt swings the arm
