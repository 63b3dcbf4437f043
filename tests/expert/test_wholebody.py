"""The whole-body expert planner: one plan per skill, continuity, limits, goals, errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.expert.wholebody import PlanOptions, WholeBodyPlan, plan_skill
from pipeline.planning.ik import IKError
from pipeline.robot.params import DEFAULT_PARAMS as P
from pipeline.scene.randomiser import layout_for_seed
from pipeline.tasks.goals import interaction_goal

SEED = 0
CONTACT_PHASE = {"grasp": "reach", "water": "approach", "store": "lower", "discard": "lower"}


@pytest.fixture(scope="module")
def plans() -> dict[str, tuple]:
    out = {}
    for skill in C.SKILLS:
        layout = layout_for_seed(skill, SEED)
        goal = interaction_goal(layout)
        out[skill] = (layout, goal, plan_skill(layout, goal))
    return out


def _kind(skill: str) -> str:
    from pipeline.tasks.skills import skill_spec

    return skill_spec(skill).predicate


@pytest.mark.parametrize("skill", C.SKILLS)
def test_every_phase_passes_the_dense_feasibility_check(plans, skill):
    _, _, plan = plans[skill]
    assert plan.feasible, plan.problems()
    for ph in plan.phases:
        assert ph.report.feasibility.ok, (ph.name, ph.report.feasibility.summary())
        names = {c.name for c in ph.report.feasibility.checks}
        assert {"speed", "acceleration", "tilt", "yaw_rate", "joint1_rate"} <= names
        assert all(c.clearance > 0 for c in ph.report.clearances)
    assert 5.0 < plan.duration < 20.0


@pytest.mark.parametrize("skill", C.SKILLS)
def test_phases_join_at_rest_and_the_base_is_c2(plans, skill):
    _, _, plan = plans[skill]
    for a, b in zip(plan.phases, plan.phases[1:], strict=False):
        assert b.t0 == pytest.approx(a.t0 + a.duration)
        for order in range(3):
            end = a.base.evaluate(a.duration, order)
            np.testing.assert_allclose(end, b.base.evaluate(0.0, order), atol=1e-9)
        np.testing.assert_allclose(a.base.evaluate(a.duration, 1), 0.0, atol=1e-9)
        np.testing.assert_allclose(a.arm.evaluate(a.duration), b.arm.evaluate(0.0), atol=1e-9)
        np.testing.assert_allclose(a.yaw.evaluate(a.duration), b.yaw.evaluate(0.0), atol=1e-9)
    s = plan.sample(0.002)  # dense samples: no jumps anywhere
    assert np.max(np.abs(np.diff(s["pos"], axis=0))) < 0.002 * 0.7
    assert np.max(np.abs(np.diff(s["acc"], axis=0))) < 0.01
    assert np.max(np.abs(np.diff(s["theta"], axis=0))) < 0.002 * 1.0


@pytest.mark.parametrize("skill", C.SKILLS)
def test_the_contact_rest_pose_puts_the_tcp_at_the_goal(plans, skill):
    layout, goal, plan = plans[skill]
    kind = _kind(skill)
    pose = plan.poses[CONTACT_PHASE[kind]]
    tcp = pose.tcp(P)
    if kind == "grasp":
        np.testing.assert_allclose(tcp, goal.tcp_pos, atol=1e-9)
    elif kind == "water":
        pot = np.asarray(layout.asset(goal.receptacle_id).pose.pos)
        assert np.hypot(*(tcp - pot)[:2]) <= PlanOptions().pour_offset + 1e-9
        assert tcp[2] == pytest.approx(goal.tcp_pos[2])
        assert pose.theta[2] >= C.WATER_MIN_THETA3
    else:
        np.testing.assert_allclose(tcp[:2], goal.tcp_pos[:2], atol=1e-9)
        assert goal.tcp_pos[2] - 1e-9 <= tcp[2] <= goal.tcp_pos[2] + 0.3


@pytest.mark.parametrize("skill", C.SKILLS)
def test_gripper_events_and_payload_follow_the_skill(plans, skill):
    layout, _, plan = plans[skill]
    kind = _kind(skill)
    t = np.linspace(0.0, plan.duration, 400)
    g = plan.grip_at(t)
    if kind == "grasp":
        assert not plan.grip0 and [e.close for e in plan.events] == [True]
        close = plan.events[0].time
        assert close == pytest.approx(next(p.t0 for p in plan.phases if p.name == "close"))
        assert np.all(g[t < close] == 0) and np.all(g[t >= close] == 1)
        assert plan.payload[0][1] == pytest.approx(layout.asset(layout.target_id).mass)
    elif kind == "water":
        assert plan.grip0 and not plan.events and np.all(g == 1)
        pour = next(p for p in plan.phases if p.name == "pour")
        assert pour.duration >= C.WATER_MIN_DURATION + 0.5
    else:
        assert plan.grip0 and [e.close for e in plan.events] == [False]
        assert plan.payload == ((plan.events[0].time, 0.0),)


def test_the_arm_reaches_while_the_base_flies(plans):
    _, _, plan = plans["grasp_bottle"]
    ph = plan.phases[0]
    assert ph.name == "approach" and ph.base.n_pieces >= 2
    t = np.linspace(0.0, ph.duration, 101)[1:-1]
    speed = np.linalg.norm(ph.base.evaluate(t, 1), axis=1)
    rate = np.abs(ph.arm.evaluate(t, 1)).max(axis=1)
    both = (speed > 0.05) & (rate > 0.02)
    assert both.mean() > 0.5  # mostly simultaneous, not fly-then-reach


def test_reference_matches_the_samples_and_clips(plans):
    _, _, plan = plans["store_block"]
    s = plan.sample_times([1.234])
    ref = plan.reference(1.234)
    np.testing.assert_allclose(ref.pos, s["pos"][0])
    np.testing.assert_allclose(ref.theta_dot, s["theta_dot"][0])
    assert ref.yaw == s["yaw"][0] and ref.grip_close == 1.0
    end = plan.reference(plan.duration + 5.0)
    np.testing.assert_allclose(end.pos, plan.phases[-1].end.pos, atol=1e-9)
    np.testing.assert_allclose(end.vel, 0.0, atol=1e-9)
    assert end.grip_close == 0.0
    with pytest.raises(ValueError, match="finite"):
        plan.reference(math.nan)


def test_plans_are_deterministic(plans):
    layout, goal, plan = plans["grasp_fan_block"]
    again = plan_skill(layout, goal)
    a, b = plan.arrays(), again.arrays()
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


def test_unreachable_goals_raise_naming_the_target(plans):
    layout, goal, _ = plans["grasp_bottle"]
    up = dataclasses.replace(goal, approach="top", approach_dir=np.array([0.0, 0.0, 1.0]))
    with pytest.raises(IKError, match=r"pre of bottle_0: joint 2 .* unreachable"):
        plan_skill(layout, up)
    table = layout.static_prim(layout.asset(goal.target_id).support)
    z = table.pose.pos[2]  # the table's centre: deep inside it
    inside = dataclasses.replace(
        goal,
        tcp_pos=np.array([*goal.tcp_pos[:2], z]),
        pre_pos=np.array([*goal.pre_pos[:2], z]),
        post_pos=np.array([*goal.post_pos[:2], z]),
    )
    with pytest.raises(ValueError, match=r"goal unreachable: .* into 'table_a'"):
        plan_skill(layout, inside)


def test_bad_inputs_are_clear_errors(plans):
    layout, goal, _ = plans["grasp_bottle"]
    with pytest.raises(ValueError, match="tcp_pos must be a finite"):
        dataclasses.replace(goal, tcp_pos=np.array([0.0, np.nan, 1.0]))
    other = plans["grasp_rect_block"][1]
    with pytest.raises(ValueError, match="grasp_rect_block: target 'bottle_0' is a bottle"):
        plan_skill(layout, other)
    with pytest.raises(ValueError, match="goal must be an InteractionGoal"):
        plan_skill(layout, "grasp")
    with pytest.raises(ValueError, match="pour_time must be positive"):
        PlanOptions(pour_time=float("nan"))
    with pytest.raises(ValueError, match="needs at least one phase"):
        WholeBodyPlan("grasp_bottle", (), (), False, (), goal, {})


def test_a_side_grasp_next_to_a_distractor_turns_its_approach():
    layout = layout_for_seed("grasp_bottle", 24)  # a ball 0.18 m from the bottle, by the approach
    goal = interaction_goal(layout)
    plan = plan_skill(layout, goal)
    assert plan.feasible, plan.problems()
    pose = plan.poses["reach"]
    np.testing.assert_allclose(pose.tcp(P), goal.tcp_pos, atol=1e-9)
    turn = math.remainder(pose.yaw - goal.base_yaw, 2 * math.pi)
    assert turn == pytest.approx(-0.4)  # the first of GRASP_YAW_OFFSETS that keeps the margins
