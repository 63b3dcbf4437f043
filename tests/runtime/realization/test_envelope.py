"""The runtime's whole-body envelope of each skill against the expert's own plans."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline import constants as C
from pipeline.expert.wholebody import plan_skill
from pipeline.runtime.realization.envelope import skill_envelope
from pipeline.scene.randomiser import layout_for_seed
from pipeline.tasks.goals import interaction_goal
from pipeline.tasks.skills import skill_spec


@pytest.fixture(scope="module")
def plans() -> dict[str, tuple]:
    out = {}
    for skill in C.SKILLS:
        layout = layout_for_seed(skill, 0)
        out[skill] = (layout, None, plan_skill(layout, interaction_goal(layout)))
    return out


def _kind(skill: str) -> str:
    return skill_spec(skill).predicate


@pytest.mark.parametrize("skill", C.SKILLS)
def test_every_expert_plan_keeps_its_skills_envelope(plans, skill):
    """The runtime's whole-body groups hold along the expert's own plan (the optimiser's
    soft penalty leaves at most a few mm), so MPAR does not fight expert-like chunks."""
    layout, _, plan = plans[skill]
    env = skill_envelope(layout)
    s = plan.sample(0.01)
    names = {g.name for g in env.groups}
    held = {"static/held", "receptacle/held"} & names
    if _kind(skill) == "grasp":
        assert "support/gripper" in names and "target/arm" in names and not held
    else:
        assert held and "support/gripper" not in names  # the held object's spheres count
    for g in env.groups:
        c, k, obstacle = g.clearance(env.params, s["pos"], s["acc"], s["yaw"], s["theta"])
        assert c > g.margin - 0.005, (g.name, obstacle, c, float(s["t"][k]))


def test_the_envelope_scales_and_needs_a_local_skills_layout(plans):
    layout, _, _ = plans["grasp_rect_block"]
    env = skill_envelope(layout)
    half = env.scaled(0.5)
    assert [g.margin for g in half.groups] == [0.5 * g.margin for g in env.groups]
    assert half.params is env.params
    with pytest.raises(ValueError, match="factor"):
        env.scaled(-1.0)
    with pytest.raises(ValueError):
        skill_envelope(dataclasses.replace(layout, task="not_a_skill"))
