"""Transfer references (finite-difference checked rates), yaw windows and handoff checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.planning.ik import RestPose
from pipeline.planning.poly import PolyTrajectory
from pipeline.planning.polytope import Polyhedron
from pipeline.scenegraph.navigation import transfer as T


def _line(a, b, duration: float) -> PolyTrajectory:
    """A rest-to-rest quintic from ``a`` to ``b`` (one piece, coefficients in time)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d, t = b - a, duration
    coeffs = np.zeros((1, 6, 3))
    coeffs[0, 0] = a
    coeffs[0, 3], coeffs[0, 4], coeffs[0, 5] = 10 * d / t**3, -15 * d / t**4, 6 * d / t**5
    return PolyTrajectory(coeffs, np.array([duration]))


START = RestPose((0.0, 0.0, 1.0), 3.0, (0.5, 0.6, 0.0))
END = RestPose((2.0, 1.0, 1.2), -3.0, (0.9, 1.2, -0.3))  # yaw -3 is 0.28 rad past +pi from 3


def _fd(ref, t: float, h: float = 1e-5) -> dict[str, np.ndarray]:
    a, b = ref(t - h), ref(t + h)
    return {
        "vel": (b.pos - a.pos) / (2 * h),
        "acc": (b.vel - a.vel) / (2 * h),
        "jerk": (b.acc - a.acc) / (2 * h),
        "yaw_rate": (b.yaw - a.yaw) / (2 * h),
        "theta_dot": (b.theta - a.theta) / (2 * h),
    }


def _check_rates(ref, times) -> None:
    for t in times:
        r, fd = ref(t), _fd(ref, t)
        for name in ("vel", "acc", "jerk", "yaw_rate", "theta_dot"):
            assert np.allclose(getattr(r, name), fd[name], atol=2e-4, rtol=1e-4), (name, t)


def test_the_transfer_reference_goes_from_start_to_end_with_consistent_rates():
    base = _line(START.pos, END.pos, 4.0)
    ref = T.TransferReference(base, 10.0, START, END, 1.0)
    assert ref.end.yaw == pytest.approx(-3.0 + 2 * math.pi)  # the short way round
    first, last = ref(10.0), ref(ref.t_end)
    assert np.allclose(first.pos, START.pos) and first.yaw == pytest.approx(3.0)
    assert np.allclose(first.theta, START.theta) and first.grip_close == 1.0
    assert np.allclose(last.pos, END.pos) and np.allclose(last.theta, END.theta)
    assert math.isclose(math.remainder(last.yaw - END.yaw, 2 * math.pi), 0.0, abs_tol=1e-9)
    assert ref.arm_from == pytest.approx(4.0 - ref.arm_time) and ref.duration == pytest.approx(4.0)
    assert np.allclose(ref(10.0 + ref.arm_from * 0.5).theta, START.theta)  # the arm waits
    _check_rates(ref, 10.0 + np.array([0.3, 1.1, 2.0, 3.3, 3.9]))
    peak = max(abs(ref(10.0 + t).yaw_rate) for t in np.linspace(0, 4, 81))
    assert peak <= ref.yaw_rate + 1e-9


def test_a_yaw_window_confines_the_turn_and_a_short_base_waits_for_the_blends():
    base = _line(START.pos, END.pos, 4.0)
    ref = T.TransferReference(base, 0.0, START, END, 0.0, yaw_window=(1.0, 3.5))
    assert ref(0.9).yaw == pytest.approx(3.0) and ref(3.5).yaw == pytest.approx(ref.end.yaw)
    _check_rates(ref, np.array([1.2, 2.0, 3.0]))
    short = T.TransferReference(_line(START.pos, END.pos, 0.3), 0.0, START, END, 0.0)
    assert short.duration > 0.3 and np.allclose(short(0.31).vel, 0.0)
    assert np.allclose(short(short.t_end).theta, END.theta)
    with pytest.raises(ValueError, match="yaw_window must be 0 <= lo <= hi"):
        T.TransferReference(base, 0.0, START, END, 0.0, yaw_window=(2.0, 1.0))


def test_yaw_window_is_when_the_base_leaves_the_start_box_and_enters_the_end_box():
    base = _line((0, 0, 1), (4, 0, 1), 4.0)
    lo_box = Polyhedron.box(np.array([-1, -1, 0.0]), np.array([1.0, 1, 2]), "start")
    hi_box = Polyhedron.box(np.array([3, -1, 0.0]), np.array([5.0, 1, 2]), "end")
    lo, hi = T.yaw_window(base, lo_box, hi_box)
    x = lambda t: float(base.evaluate(np.array([t]), 0)[0, 0])  # noqa: E731
    assert x(lo) > 1.0 and x(lo - 0.03) <= 1.0 + 1e-9
    assert x(hi) >= 3.0 - 1e-9 and x(hi - 0.03) < 3.0
    assert T.yaw_window(base) == (0.0, 4.0)


def test_a_pose_move_is_rest_to_rest_within_its_caps_with_consistent_rates():
    move = T.PoseMove(5.0, START, END, 0.0, max_speed=0.4)
    assert np.allclose(move(5.0).pos, START.pos) and np.allclose(move(move.t_end).pos, END.pos)
    assert np.allclose(move(5.0).vel, 0) and np.allclose(move(move.t_end).vel, 0)
    speeds = [np.linalg.norm(move(t).vel) for t in np.linspace(5.0, move.t_end, 101)]
    assert max(speeds) <= 0.4 + 1e-9
    _check_rates(move, 5.0 + move.duration * np.array([0.1, 0.37, 0.5, 0.81]))


def test_handoff_errors_and_tolerances():
    class S:
        pos, vel, yaw, theta = np.array([0.03, 0, 1.0]), np.array([0.2, 0, 0]), 3.1, (0.5, 0.7, 0)

    pose = RestPose((0, 0, 1), -3.1, (0.5, 0.6, 0.0))
    e = T.handoff_errors(S, pose)
    assert e["pos"] == pytest.approx(0.03) and e["yaw"] == pytest.approx(2 * math.pi - 6.2)
    assert e["joints"] == pytest.approx(0.1) and e["speed"] == pytest.approx(0.2)
    assert not T.within(e, T.HandoffTolerance())
    assert T.within(e, T.HandoffTolerance(yaw=0.1, joints=0.2, speed=0.3))
    with pytest.raises(ValueError, match=r"HandoffTolerance\.dwell must be > 0"):
        T.HandoffTolerance(dwell=0.0)
