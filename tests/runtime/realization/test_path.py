"""The whole-body VLA path of a chunk (eq. 1), the disagreement D and its projection (eq. 3)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.runtime.realization.path import (
    DEFAULT_SCALES,
    DisagreementScales,
    HandoffState,
    WholeBodyPath,
    disagreement,
    project,
)


def _path(seed: int = 0, k: int = 10, **kw) -> WholeBodyPath:
    rng = np.random.default_rng(seed)
    s = (np.arange(k) + 1) * 0.25
    pos = np.stack([0.3 * s, 0.1 * np.sin(2 * s), 1.0 + 0.05 * s], 1) + 0.01 * rng.standard_normal(
        (k, 3)
    )
    yaw = 0.2 * np.sin(s)
    theta = np.stack([0.1 * s, 0.2 + 0 * s, -0.3 * s], 1)
    grip = (np.arange(k) >= 6).astype(float)
    return WholeBodyPath(pos, yaw, theta, grip, t_obs=1.0, **kw)


def _on_path(path: WholeBodyPath, s: float, rate: float = 1.0) -> HandoffState:
    q, dq = path.evaluate(np.array([s]))[0], path.evaluate(np.array([s]), 1)[0] * rate
    return HandoffState(q[:3], dq[:3], float(q[3]), float(dq[3]), q[4:], dq[4:])


def test_path_passes_through_the_waypoints_at_their_phases():
    path = _path()
    np.testing.assert_allclose(path.s, (np.arange(10) + 1) * 0.25)
    np.testing.assert_allclose(path.evaluate(path.s), path.q, atol=1e-12)
    assert path.s0 == 0.25 and path.s_end == 2.5


@pytest.mark.parametrize("order", [1, 2, 3])
def test_phase_derivatives_match_finite_differences(order):
    path = _path(1)
    s = np.concatenate([path.s[:-1] + 0.07, path.s[:-1] + 0.19])  # off the knots (q''' jumps)
    h = 1e-6
    num = (path.evaluate(s + h, order - 1) - path.evaluate(s - h, order - 1)) / (2 * h)
    np.testing.assert_allclose(path.evaluate(s, order), num, rtol=1e-5, atol=1e-5)


def test_yaw_is_unwrapped_along_the_chunk_and_moved_to_the_robot_branch():
    k = 10
    yaw = np.linspace(3.0, 3.6, k)
    wrapped = (yaw + np.pi) % (2 * np.pi) - np.pi  # crosses the seam
    pos, theta, grip = np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k)
    path = WholeBodyPath(pos, wrapped, theta, grip, t_obs=0.0)
    np.testing.assert_allclose(path.q[:, 3], yaw, atol=1e-12)
    near = WholeBodyPath(pos, wrapped, theta, grip, t_obs=0.0, yaw_near=3.0 - 2 * np.pi)
    np.testing.assert_allclose(near.q[:, 3], yaw - 2 * np.pi, atol=1e-12)


def test_gripper_commands_keep_their_waypoint_association():
    path = _path()
    assert path.grip_at(0.1) == 0.0 and path.grip_at(1.74) == 0.0
    assert path.grip_at(1.75) == 1.0 and path.grip_at(2.6) == 1.0  # g_6 from s_6 = 1.75 on


def test_arc_length_of_a_straight_path_is_exact():
    k = 10
    s = (np.arange(k) + 1) * 0.25
    pos = np.stack([0.4 * s, 0.3 * s, 0 * s], 1)  # 0.5 m per second of phase
    path = WholeBodyPath(pos, np.zeros(k), np.zeros((k, 3)), np.zeros(k), t_obs=0.0)
    assert path.arc_between(0.5, 2.0) == pytest.approx(0.75, abs=1e-9)
    assert path.arc_between(2.0, 0.5) == pytest.approx(0.75, abs=1e-9)
    assert path.arc_between(0.0, 0.25) == 0.0  # clipped to the path


def test_disagreement_is_zero_on_the_path_and_grows_off_it():
    path = _path(2)
    x = _on_path(path, 1.3)
    assert disagreement(path, x, np.array([1.3]), DEFAULT_SCALES)[0] == pytest.approx(0, abs=1e-18)
    off = dataclasses.replace(x, pos=x.pos + np.array([0.05, 0, 0]))
    assert (
        disagreement(path, off, np.array([1.3]), DEFAULT_SCALES)[0] > 0.5
    )  # (0.05/0.05)^2 - tangent


@pytest.mark.parametrize("s_true", [0.4, 1.1, 2.2])
def test_projection_recovers_the_phase_of_a_state_on_the_path(s_true):
    path = _path(3)
    s_hat, d = project(path, _on_path(path, s_true), DEFAULT_SCALES)
    assert s_hat == pytest.approx(s_true, abs=2e-3) and d < 1e-3
    s_win, _ = project(path, _on_path(path, s_true), DEFAULT_SCALES, s_true + 0.2, s_true + 0.5)
    assert s_win == pytest.approx(min(s_true + 0.2, path.s_end), abs=1e-9)  # the window binds


def test_bad_input_is_refused_with_the_problem_named():
    with pytest.raises(ValueError, match="pos must be"):
        WholeBodyPath(np.zeros((1, 3)), [0.0], np.zeros((1, 3)), [0.0], t_obs=0.0)
    with pytest.raises(ValueError, match="NaN"):
        WholeBodyPath(np.full((3, 3), np.nan), np.zeros(3), np.zeros((3, 3)), np.zeros(3), t_obs=0)
    with pytest.raises(ValueError, match="increasing"):
        WholeBodyPath(
            np.zeros((3, 3)),
            np.zeros(3),
            np.zeros((3, 3)),
            np.zeros(3),
            t_obs=0,
            phases=[0.0, 0.0, 1.0],
        )
    with pytest.raises(ValueError, match=r"DisagreementScales\.pos"):
        DisagreementScales(pos=0.0)
    with pytest.raises(ValueError, match="order"):
        _path().evaluate(np.array([1.0]), 4)
