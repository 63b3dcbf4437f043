"""The whole-body collision envelope of a local skill, for the runtime (MPAR's J_feas).

The runtime does not know which phase of the skill a chunk is in, so it keeps
what the expert (:mod:`pipeline.expert.skillphases`) keeps in every phase:
the weakest of the phases' collision groups, on the expert's own sphere model
(:func:`pipeline.expert.obstacles.planning_params`: links, wrist, palm,
fingers and, while one is held, the held object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from pipeline.expert.obstacles import CollisionGroup, planning_params
from pipeline.expert.skillphases import Margins, Scenes, contact_groups, transit_groups
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scene.layout import SceneLayout
from pipeline.tasks.goals import interaction_goal
from pipeline.tasks.skills import skill_spec


@dataclass(frozen=True, eq=False)
class SkillEnvelope:
    """The collision groups every phase of a local skill's expert keeps (for the runtime).

    ``params`` carries the planning spheres (gripper, and the held object's
    while one is held) that the groups' sphere indices refer to.
    """

    params: UAMParams
    groups: tuple[CollisionGroup, ...]

    def scaled(self, factor: float) -> SkillEnvelope:
        """The same groups with every margin times ``factor`` (e.g. a looser dense check)."""
        if not (math.isfinite(factor) and factor >= 0):
            raise ValueError(f"SkillEnvelope.scaled: factor must be finite and >= 0, got {factor}")
        return SkillEnvelope(
            self.params, tuple(replace(g, margin=g.margin * factor) for g in self.groups)
        )


@dataclass(frozen=True, eq=False)
class _GroupInputs:
    """What the group builders read of a :class:`~pipeline.expert.skillphases.SkillContext`."""

    margins: Margins
    scenes: Scenes


def skill_envelope(
    layout: SceneLayout, params: UAMParams = DEFAULT_PARAMS, margins: Margins | None = None
) -> SkillEnvelope:
    """The weakest groups over the phases of the layout's skill, with its sphere model.

    The runtime does not know which phase a chunk is in, so it keeps what the
    expert keeps in every phase: for a grasp the fine-motion groups at the
    target (the gripper ``margins.support`` from the support, the wrist, palm
    and fingers free to touch the resting target, the base and links not);
    for watering, storage and discarding (the object held throughout) the
    carrying groups, the held object's spheres included.  Raises
    ``ValueError`` (from the goal) for a layout that is not a local skill's.
    """
    goal = interaction_goal(layout)
    held = layout.asset(layout.held_id) if layout.held_id else None
    model, sets = planning_params(params, held)
    inputs = _GroupInputs(margins or Margins(), Scenes.of(layout, goal.base_yaw))
    if skill_spec(layout.task).predicate == "grasp":
        groups = contact_groups(inputs, sets, target=True, held_support=False)
    else:
        groups = transit_groups(inputs, sets, target=False)
    return SkillEnvelope(model, groups)
