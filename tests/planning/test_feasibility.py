"""The dense feasibility check: named worst violations, their times and the clearance."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.planning.bounds import ArmBounds, BaseBounds, ClearanceBounds
from pipeline.planning.feasibility import FeasibilityReport, check_feasibility
from pipeline.planning.poly import PolyTrajectory
from pipeline.planning.polytope import Polyhedron
from pipeline.planning.sdf import OrientedBox, Plane, SceneGeometry


def _line(v: float, T: float = 2.0, z: float = 1.0) -> PolyTrajectory:
    """x = v t at height z, one cubic piece."""
    return PolyTrajectory(np.array([[[0.0, 0.0, z], [v, 0.0, 0.0], [0.0] * 3, [0.0] * 3]]), [T])


def _accel(a: float, T: float = 2.0) -> PolyTrajectory:
    """x = a t^2 / 2: speed a t grows to a T at the end."""
    return PolyTrajectory(
        np.array([[[0.0, 0.0, 1.0], [0.0] * 3, [a / 2, 0.0, 0.0], [0.0] * 3]]), [T]
    )


def test_feasible_line_is_ok():
    rep = check_feasibility(_line(1.0), BaseBounds(v_max=2.0))
    assert rep.ok and not rep.violated
    assert rep["speed"].worst == pytest.approx(1.0)
    assert rep["thrust_min"].worst == pytest.approx(9.81)
    assert rep.min_clearance is None and rep.corridor_depth is None
    assert "feasible: True" in rep.summary()


def test_violations_are_named_with_their_time():
    rep = check_feasibility(_accel(1.5), BaseBounds(v_max=2.0, a_max=1.0, tilt_max=0.1))
    assert not rep.ok
    names = {c.name for c in rep.violated}
    assert names == {"speed", "acceleration", "tilt"}
    assert rep["speed"].excess == pytest.approx(1.0) and rep["speed"].time == pytest.approx(2.0)
    assert rep["acceleration"].excess == pytest.approx(0.5)
    assert rep["tilt"].worst == pytest.approx(np.arctan2(1.5, 9.81))
    with pytest.raises(KeyError, match="no check named"):
        rep["teleport"]


def test_yaw_arm_corridor_and_clearance_checks():
    base = _line(1.0)
    yaw = PolyTrajectory(np.array([[[0.0], [2.0], [0.0], [0.0]]]), [2.0])  # 2 rad/s
    arm = PolyTrajectory(
        np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3]]), [2.0]
    )
    corridor = (
        [Polyhedron.box([-1, -1, 0], [1.5, 1, 2]), Polyhedron.box([-1, -1, 0], [3, 1, 2])],
        [0],
    )
    scene = SceneGeometry(
        [OrientedBox([1.0, 0.0, 0.7], np.eye(3), [0.2, 0.2, 0.2], "stool")],
        [Plane([0, 0, 1], 0.0, "floor")],
    )
    arm_bounds = ArmBounds((-1, -1, -1), (1.5, 1, 1), (0.8, 1, 1))
    rep = check_feasibility(
        base,
        BaseBounds(),
        yaw=yaw,
        arm=arm,
        arm_bounds=arm_bounds,
        corridor=corridor,
        scene=scene,
        clearance=ClearanceBounds(0.05),
    )
    bad = {c.name for c in rep.violated}
    assert bad == {"yaw_rate", "joint1_upper", "joint1_rate", "corridor", "clearance"}
    assert rep["corridor"].excess == pytest.approx(0.5) and rep["corridor"].time == pytest.approx(
        2.0
    )
    assert rep["joint1_upper"].excess == pytest.approx(0.5)
    assert rep.min_clearance_obstacle == "stool" and rep.min_clearance < 0.05
    assert rep.corridor_depth == pytest.approx(-0.5)


def test_mismatched_durations_and_bad_report():
    with pytest.raises(ValueError, match="arm trajectory lasts"):
        check_feasibility(_line(1.0), BaseBounds(), arm=PolyTrajectory(np.zeros((1, 4, 3)), [1.0]))
    with pytest.raises(ValueError, match="positive dt"):
        FeasibilityReport((), None, None, None, None, 0.0, 0.0)
    with pytest.raises(ValueError, match="corridor assignment"):
        check_feasibility(
            _line(1.0), BaseBounds(), corridor=([Polyhedron.box([0, 0, 0], [1, 1, 1])], [0, 0])
        )
