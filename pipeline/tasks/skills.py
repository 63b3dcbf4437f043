"""Local skills, their language instructions, and the cross-site missions.

A :class:`SkillSpec` is the static description of one local VLA skill of the
paper (section IV, experiments in section VII): which object category it
acts on, which receptacle (if any), whether the object starts in the gripper,
which physical success predicate of section VII-B decides it, and a time
limit.  :func:`instruction` turns a sampled layout into a language
instruction whose references are unique (section VI-B's |C(Q)| = 1).

A :class:`MissionSpec` is an ordered list of :class:`Milestone` s, the
physical milestones a cross-site episode must show in order (section VII-A,
"Mission success criteria"); later stages execute them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import constants as C
from pipeline.scene.layout import SceneLayout
from pipeline.tasks.referring import refer

PREDICATE_KINDS = ("grasp", "water", "store", "discard")


@dataclass(frozen=True)
class SkillSpec:
    """One local skill (paper, section IV / VII-B).

    ``target_category`` is the object a local-skill episode of this skill
    samples; ``accepted_targets`` also lists other categories a mission may
    use the skill with (``store_block`` stores fan blocks too).
    """

    name: str
    target_category: str
    receptacle_category: str | None
    target_held: bool  # the target starts in the gripper
    predicate: str  # one of PREDICATE_KINDS
    time_limit: float  # s of simulated time per local episode
    templates: tuple[str, ...]  # format strings with {target} and maybe {receptacle}
    accepted_targets: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.name not in C.SKILLS:
            raise ValueError(f"SkillSpec: unknown skill {self.name!r} (known: {C.SKILLS})")
        for cat in (self.target_category, self.receptacle_category, *self.accepted_targets):
            if cat is not None and cat not in C.ASSET_CATEGORIES:
                raise ValueError(f"SkillSpec {self.name}: unknown category {cat!r}")
        if self.predicate not in PREDICATE_KINDS:
            raise ValueError(
                f"SkillSpec {self.name}: predicate {self.predicate!r} not in {PREDICATE_KINDS}"
            )
        if not self.time_limit > 0:
            raise ValueError(f"SkillSpec {self.name}: time_limit must be positive")
        if not self.templates:
            raise ValueError(f"SkillSpec {self.name}: needs at least one template")
        for tpl in self.templates:
            has_rec = "{receptacle}" in tpl
            if "{target}" not in tpl or has_rec != (self.receptacle_category is not None):
                raise ValueError(
                    f"SkillSpec {self.name}: template {tpl!r} must name "
                    f"{{target}} and, iff the skill has one, {{receptacle}}"
                )
        if not self.accepted_targets:
            object.__setattr__(self, "accepted_targets", (self.target_category,))
        elif self.target_category not in self.accepted_targets:
            raise ValueError(
                f"SkillSpec {self.name}: accepted_targets must include {self.target_category!r}"
            )


_GRASP_TEMPLATES = ("pick up {target}", "grasp {target}", "grab {target}", "lift {target}")


def _grasp_skill(name: str, category: str, template: str) -> SkillSpec:
    """A grasp of a free ``category`` object: the shared grasp phrasings plus ``template``."""
    return SkillSpec(
        name,
        target_category=category,
        receptacle_category=None,
        target_held=False,
        predicate="grasp",
        time_limit=20.0,
        templates=(*_GRASP_TEMPLATES, template),
    )


SKILL_SPECS: dict[str, SkillSpec] = {
    s.name: s
    for s in (
        _grasp_skill("grasp_bottle", "bottle", "take hold of {target} from the side"),
        _grasp_skill("grasp_rect_block", "rect_block", "grasp {target} from above"),
        _grasp_skill("grasp_fan_block", "fan_block", "grasp {target} from above"),
        SkillSpec(
            "water_plant",
            target_category="bottle",
            receptacle_category="plant_pot",
            target_held=True,
            predicate="water",
            time_limit=25.0,
            templates=(
                "water the plant in {receptacle} with {target}",
                "pour water from {target} into {receptacle}",
                "use {target} to water the plant in {receptacle}",
                "tilt {target} over {receptacle} to water the plant",
            ),
        ),
        SkillSpec(
            "store_block",
            target_category="rect_block",
            receptacle_category="storage_box",
            target_held=True,
            predicate="store",
            time_limit=20.0,
            templates=(
                "put {target} into {receptacle}",
                "store {target} in {receptacle}",
                "place {target} in {receptacle}",
                "drop {target} into {receptacle}",
            ),
            accepted_targets=("rect_block", "fan_block"),
        ),
        SkillSpec(
            "discard_bottle",
            target_category="bottle",
            receptacle_category="trash_bin",
            target_held=True,
            predicate="discard",
            time_limit=20.0,
            templates=(
                "throw {target} into {receptacle}",
                "discard {target} in {receptacle}",
                "drop {target} into {receptacle}",
                "put {target} in {receptacle}",
            ),
        ),
    )
}
if tuple(SKILL_SPECS) != C.SKILLS:
    raise RuntimeError("SKILL_SPECS must cover constants.SKILLS in order")


def _look_up(specs: dict, name: str, what: str, known: tuple[str, ...]):
    """``specs[name]``; ``ValueError`` naming the ``known`` names for an unknown one."""
    try:
        return specs[name]
    except KeyError:
        raise ValueError(f"unknown {what} {name!r} (known: {known})") from None


def skill_spec(name: str) -> SkillSpec:
    """The :class:`SkillSpec` of ``name``; ``ValueError`` for an unknown skill."""
    return _look_up(SKILL_SPECS, name, "skill", C.SKILLS)


def check_layout(layout: SceneLayout, spec: SkillSpec) -> None:
    """Raise ``ValueError`` if the layout's target / receptacle do not fit the skill."""
    target = layout.asset(layout.target_id)
    if target.category not in spec.accepted_targets:
        raise ValueError(
            f"skill {spec.name}: target {target.instance_id!r} is a "
            f"{target.category}, expected one of {spec.accepted_targets}"
        )
    if spec.receptacle_category is None:
        return
    if layout.receptacle_id is None:
        raise ValueError(
            f"skill {spec.name} needs a {spec.receptacle_category} but the layout "
            f"has no receptacle_id"
        )
    rec = layout.asset(layout.receptacle_id)
    if rec.category != spec.receptacle_category:
        raise ValueError(
            f"skill {spec.name}: receptacle {rec.instance_id!r} is a "
            f"{rec.category}, expected {spec.receptacle_category}"
        )


def instruction(layout: SceneLayout, rng: np.random.Generator, skill: str | None = None) -> str:
    """Language instruction of the layout's task (or ``skill``), references unique.

    The phrasing is drawn from the skill's templates with ``rng``; target and
    receptacle are named by :func:`pipeline.tasks.referring.refer`, which
    raises ``AmbiguousReferenceError`` when no template identifies one.
    """
    spec = skill_spec(skill or layout.task)
    check_layout(layout, spec)
    template = spec.templates[int(rng.integers(len(spec.templates)))]
    names = {"target": refer(layout, layout.target_id, rng)}
    if spec.receptacle_category is not None:
        names["receptacle"] = refer(layout, layout.receptacle_id, rng)
    return template.format(**names)


# --- cross-site missions (paper, section VII-A) ------------------------------------


@dataclass(frozen=True)
class Milestone:
    """One physical milestone: ``skill`` on a ``target`` (into a ``receptacle``)."""

    skill: str
    target: str  # object category
    receptacle: str | None = None

    def __post_init__(self) -> None:
        spec = skill_spec(self.skill)
        if self.target not in spec.accepted_targets:
            raise ValueError(
                f"Milestone {self.skill}: target {self.target!r} not in {spec.accepted_targets}"
            )
        if self.receptacle != spec.receptacle_category:
            raise ValueError(
                f"Milestone {self.skill}: receptacle {self.receptacle!r} must be "
                f"{spec.receptacle_category!r}"
            )


@dataclass(frozen=True)
class MissionSpec:
    """A cross-site mission: milestones an evaluator must observe in order."""

    name: str
    milestones: tuple[Milestone, ...]
    instructions: tuple[str, ...]  # mission-level phrasings, no instance references

    def __post_init__(self) -> None:
        if self.name not in C.MISSIONS:
            raise ValueError(f"MissionSpec: unknown mission {self.name!r} (known: {C.MISSIONS})")
        if not self.milestones or not self.instructions:
            raise ValueError(f"MissionSpec {self.name}: needs milestones and instructions")

    @property
    def steps(self) -> tuple[tuple[str, str, str | None], ...]:
        """The milestones as (skill, target category, receptacle category) triples."""
        return tuple((m.skill, m.target, m.receptacle) for m in self.milestones)


_GRASP_BOTTLE = Milestone("grasp_bottle", "bottle")
_WATER = Milestone("water_plant", "bottle", "plant_pot")
_DISCARD = Milestone("discard_bottle", "bottle", "trash_bin")

MISSION_SPECS: dict[str, MissionSpec] = {
    m.name: m
    for m in (
        MissionSpec(
            "water_plant",
            (_GRASP_BOTTLE, _WATER),
            ("water the plant", "fetch the bottle and water the flower pot"),
        ),
        MissionSpec(
            "water_then_discard",
            (_GRASP_BOTTLE, _WATER, _DISCARD),
            (
                "water the plant, then throw the bottle away",
                "use the bottle to water the plant and discard it afterwards",
            ),
        ),
        MissionSpec(
            "discard_empty_bottle",
            (_GRASP_BOTTLE, _DISCARD),
            ("throw the empty bottle into the trash bin", "discard the empty bottle"),
        ),
        MissionSpec(
            "store_rect_block",
            (
                Milestone("grasp_rect_block", "rect_block"),
                Milestone("store_block", "rect_block", "storage_box"),
            ),
            ("put the rectangular block into the storage box", "store the rectangular block"),
        ),
        MissionSpec(
            "store_fan_block",
            (
                Milestone("grasp_fan_block", "fan_block"),
                Milestone("store_block", "fan_block", "storage_box"),
            ),
            ("put the fan-shaped block into the storage box", "store the fan-shaped block"),
        ),
    )
}
if tuple(MISSION_SPECS) != C.MISSIONS:
    raise RuntimeError("MISSION_SPECS must cover constants.MISSIONS in order")


def mission_spec(name: str) -> MissionSpec:
    """The :class:`MissionSpec` of ``name``; ``ValueError`` for an unknown mission."""
    return _look_up(MISSION_SPECS, name, "mission", C.MISSIONS)
