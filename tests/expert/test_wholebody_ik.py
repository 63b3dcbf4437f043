"""Whole-body IK of the expert's rest poses against the numpy kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.planning.ik import SIDE_THETA1, IKError, RestPose, arm_tcp_local, solve_ik
from pipeline.robot.kinematics import forward_kinematics
from pipeline.robot.params import DEFAULT_PARAMS as P
from pipeline.robot.state import rot_z


@pytest.mark.parametrize("seed", range(4))
def test_ik_round_trip_puts_the_tcp_and_the_approach_axis_on_target(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        tcp = rng.uniform([-3, -2, 0.3], [3, 2, 1.5])
        yaw = rng.uniform(-math.pi, math.pi)
        tilt = rng.uniform(0.0, math.pi / 2)  # from straight down to horizontal
        a = np.array(
            [math.cos(yaw) * math.sin(tilt), math.sin(yaw) * math.sin(tilt), -math.cos(tilt)]
        )
        theta3 = rng.uniform(-1.5, 1.5)
        pose = solve_ik(P, tcp, a, theta3, yaw=yaw if tilt < 1e-6 else None)
        f = forward_kinematics(P, pose.pos, rot_z(pose.yaw), pose.theta)
        np.testing.assert_allclose(f.tcp, tcp, atol=1e-12)
        np.testing.assert_allclose(-f.body("wrist")[1][:, 2], a, atol=1e-12)
        assert pose.theta[2] == pytest.approx(theta3)
        assert pose.theta[0] + pose.theta[1] == pytest.approx(tilt)


def test_side_grasp_matches_the_randomisers_grasp_arm():
    from pipeline.scene.reach import GRASP_ARM, grasp_offset

    pose = solve_ik(P, [1.0, 0.5, 0.8], [0.0, 1.0, 0.0], 0.0)
    np.testing.assert_allclose(pose.theta, GRASP_ARM, atol=1e-12)
    assert SIDE_THETA1 == GRASP_ARM[0]
    reach, drop = grasp_offset(P)
    np.testing.assert_allclose(pose.pos, [1.0, 0.5 - reach, 0.8 + drop], atol=1e-9)
    local = arm_tcp_local(P, SIDE_THETA1, math.pi / 2)
    assert local[0] == pytest.approx(reach) and -local[2] == pytest.approx(drop)


def test_top_grasp_needs_a_yaw_and_the_redundancy_is_theta1():
    with pytest.raises(IKError, match="vertical approach needs an explicit base yaw"):
        solve_ik(P, [0, 0, 1], [0, 0, -1], 0.0)
    a = solve_ik(P, [0, 0, 1], [0, 0, -1], 0.2, yaw=0.3)
    b = solve_ik(P, [0, 0, 1], [0, 0, -1], 0.2, yaw=0.3, theta1=1.0)
    assert a.theta[0] + a.theta[1] == pytest.approx(0.0)
    assert b.pos[2] < a.pos[2]  # swinging the upper arm forward lowers the base
    np.testing.assert_allclose(b.tcp(P), [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(tcp=[0, 0, np.nan], approach_dir=[1, 0, 0]), "TCP target must be 3 finite"),
        (dict(tcp=[0, 0, 1], approach_dir=[0, 0, 0]), "approach direction must be nonzero"),
        (dict(tcp=[0, 0, 1], approach_dir=[0, 0, 1], yaw=0.0), "joint 2 would be .* unreachable"),
        (dict(tcp=[0, 0, 1], approach_dir=[1, 0, 0], yaw=1.0), "contradicts the approach heading"),
        (dict(tcp=[0, 0, 1], approach_dir=[1, 0, 0], theta1=2.6), "joint 1 would be"),
    ],
)
def test_bad_ik_inputs_name_the_target_and_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        solve_ik(P, theta3=0.0, name="grasp of bottle_0", **kwargs)
    with pytest.raises(ValueError, match="grasp of bottle_0"):
        solve_ik(P, theta3=0.0, name="grasp of bottle_0", **kwargs)


def test_rest_pose_validates_and_moves():
    with pytest.raises(ValueError, match=r"RestPose\.pos"):
        RestPose([0, 0, np.nan], 0.0, [0, 0, 0])
    with pytest.raises(ValueError, match=r"RestPose\.theta"):
        RestPose([0, 0, 1], 0.0, [0, 0])
    p = RestPose([0, 0, 1], 0.5, [0.1, 0.2, 0.3]).moved([0, 0, 0.1], theta=[0, 0, 0])
    np.testing.assert_allclose(p.pos, [0, 0, 1.1])
    np.testing.assert_allclose(p.theta, 0.0)
