"""The expert's plans for the tests that need one, and the robot's state along a plan."""

from __future__ import annotations

import numpy as np

from pipeline.expert.wholebody import plan_skill
from pipeline.robot.state import WholeBodyState, rot_to_quat, rot_z
from pipeline.scene.randomiser import layout_for_seed
from pipeline.tasks.goals import interaction_goal


def planned(skill: str, seed: int):
    """(layout, interaction goal, expert plan) of the scene ``skill``/``seed``."""
    layout = layout_for_seed(skill, seed)
    goal = interaction_goal(layout)
    return layout, goal, plan_skill(layout, goal)


def state_at(plan, t: float) -> WholeBodyState:
    """The state the plan's reference gives at time ``t`` (level, yawed as planned)."""
    ref = plan.sample_times([t])
    quat = rot_to_quat(rot_z(float(ref["yaw"][0])))
    omega = np.array([0.0, 0.0, float(ref["yaw_rate"][0])])
    return WholeBodyState(
        ref["pos"][0], quat, ref["vel"][0], omega, ref["theta"][0], ref["theta_dot"][0]
    )
