"""The expert oracle as the mission executor's skill source, and its refusal.

A skill source is called ``source(layout, instruction, t0, rng) -> (chunk source,
timeout)`` for each local skill, ``layout`` being the skill's scene as the Scene Graph
has it from the measured handoff; :class:`OracleSkills` plans the skill with the
whole-body expert there (the trained policy's is ``run.PolicySkills``) and raises
:class:`SkillUnavailable` when it cannot.
"""

from __future__ import annotations

from pipeline.expert.wholebody import plan_skill
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.sources import OracleSource
from pipeline.runtime.settings import Runtime
from pipeline.scene.layout import SceneLayout
from pipeline.tasks.goals import interaction_goal


class SkillUnavailable(RuntimeError):
    """The skill source cannot run a skill from here (e.g. the expert cannot plan it)."""


class OracleSkills:
    """Chunk sources from the expert: each skill planned from the measured handoff state."""

    renderer = None

    def __init__(
        self, settings: Runtime, params: UAMParams = DEFAULT_PARAMS, slack: float = 4.0
    ) -> None:
        self.settings, self.params, self.slack = settings, params, float(slack)

    def __call__(self, layout: SceneLayout, instruction: str, t0: float, rng):
        try:
            plan = plan_skill(layout, interaction_goal(layout), self.params)
        except ValueError as exc:
            raise SkillUnavailable(f"the expert cannot plan {layout.task}: {exc}") from exc
        noise = self.settings.config.oracle
        src = OracleSource(
            plan,
            noise=noise,
            rng=None if noise.exact else rng,
            scales=self.settings.scales,
            t0=t0,
        )
        return src, plan.duration + self.slack
