"""Mission composers: language instruction + scene graph -> MissionPlan (paper, Sec. VI-A).

In the paper "an externally hosted LLM uses this graph context and the
available local VLA skills to map linguistic references to graph-supported
object categories and relations ... and compose an ordered graph-grounded
mission plan"; its experiments (Sec. VII-A, VII-C) run "fixed LLM-generated
task sequences".  Three composers share ``compose(instruction, graph)``:

* :class:`RuleComposer` - deterministic, no ML: a keyword grammar
  recognises the mission family of :data:`~pipeline.tasks.skills.MISSION_SPECS`
  (water, water-then-discard, discard, store a rectangular / fan-shaped
  block), extracts colour, site, held and relation mentions ("the red bottle
  left of the blue cup", "the bin by the shelf") into resolver queries and
  grounds each through :func:`~pipeline.scenegraph.language.resolver.resolve_unique`; a word
  it cannot read, or a meaning no plan carries (negation, repetition, metric
  coordinates), is refused naming the word (:mod:`~pipeline.scenegraph.language.lexicon`);
* :class:`FixedPlanComposer` - the fixed plans of ``configs/missions/<family>.yaml``,
  narrowed by the instruction's references (:func:`narrow_plan`: "with the white
  bottle" adds the colour to every bottle query; a reference the plan contradicts or
  has no step for is refused);
* :class:`~pipeline.scenegraph.language.llm.LlmComposer` - an OpenAI-compatible endpoint.

Every composer audits its plan with :func:`ground_plan` (each query resolves
to exactly one instance) and raises :class:`CompositionError` - carrying the
:class:`~pipeline.scenegraph.language.resolver.GroundingError`'s reason and candidates
- rather than return a plan that cannot be grounded.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Protocol

import yaml

from pipeline import constants as C
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.language.grammar import Mention, Recognition, recognise
from pipeline.scenegraph.language.lexicon import OBJECTS, RECEPTACLES
from pipeline.scenegraph.language.plan import (
    CompositionError,
    ExecuteVLA,
    MissionPlan,
    Navigate,
    PlanError,
    Recover,
)
from pipeline.scenegraph.language.resolver import (
    GroundingError,
    Query,
    category_matches,
    resolve_unique,
)
from pipeline.tasks.referring import NOUNS as ASSET_NOUNS
from pipeline.tasks.referring import area_label
from pipeline.tasks.skills import MISSION_SPECS, skill_spec

MISSIONS_DIR = Path(__file__).resolve().parents[3] / "configs" / "missions"


class ComposerUnavailable(CompositionError):
    """The composer is not configured (e.g. no LLM endpoint)."""


class Composer(Protocol):
    def compose(self, instruction: str, graph: SceneGraph) -> MissionPlan: ...


# --- grounding and plan building ----------------------------------------------------------


def _ground(graph: SceneGraph, q: Query, what: str) -> Query:
    """``q`` with the category of the one node it resolves to (``block`` -> ``rect_block``)."""
    try:
        node = resolve_unique(graph, q)
    except GroundingError as exc:
        raise CompositionError(f"cannot ground {what}: {exc}", exc.reason, exc.candidates) from exc
    return replace(q, category=node.category)


def ground_plan(plan: MissionPlan, graph: SceneGraph) -> dict[tuple[int, str], str]:
    """The audit before motion: (step index, field) -> the one node id each query resolves to."""
    out = {}
    for i, name, q in plan.queries():
        where = f"mission plan steps[{i}].{name} ({plan.steps[i].step})"
        try:
            node = resolve_unique(graph, q)
        except GroundingError as exc:
            raise CompositionError(
                f"{where}: cannot ground {q.describe()!r}: {exc}", exc.reason, exc.candidates
            ) from exc
        allowed = _allowed(plan.steps[i], name)
        if allowed and node.category not in allowed:
            raise CompositionError(
                f"{where}: {q.describe()!r} grounds to {node.describe()}, but the step needs "
                f"a {' or '.join(allowed)}",
                "category",
                (node.id,),
            )
        out[(i, name)] = node.id
    return out


def _allowed(step, name: str) -> tuple[str, ...]:
    """The categories a step's query may ground to (a head noun may hit the wrong one)."""
    skill = getattr(step, "skill", None) or getattr(step, "purpose", None)
    if skill is None:
        return ()
    spec = skill_spec(skill)
    if name == "receptacle" or (isinstance(step, Navigate) and spec.target_held):
        return (spec.receptacle_category,)
    return spec.accepted_targets


_REL_WORDS = {"left_of": "left of", "right_of": "right of", "same_area": "in the area of"}


def phrase(q: Query | str, relations: bool = True) -> str:
    """A noun phrase for a query, e.g. ``the red bottle on the table at site A``."""
    if isinstance(q, str):
        return f"the {ASSET_NOUNS.get(q, q.replace('_', ' '))}"
    attrs = dict(q.attributes)
    words = [
        "the",
        attrs.get("colour", ""),
        ASSET_NOUNS.get(q.category, q.category.replace("_", " ")),
    ]
    text = " ".join(w for w in words if w)
    if attrs.get("held"):
        text += " in the gripper"
    if relations:
        for name, target in q.relations:
            text += f" {_REL_WORDS.get(name, name)} {phrase(target)}"
    if "area" in attrs:
        text += f" at {area_label(attrs['area'])}"
    return text


def name_in(graph: SceneGraph | None, q: Query, relations: bool = True) -> str:
    """How a VLA instruction names ``q``: ``the <colour> <noun>`` when that is unique in
    ``graph`` (as :func:`pipeline.tasks.referring.refer` names it), else :func:`phrase`."""
    if graph is not None:
        node = resolve_unique(graph, q)
        twins = [n for n in graph.objects if (n.category, n.colour) == (node.category, node.colour)]
        if len(twins) == 1:
            return f"the {node.colour} {ASSET_NOUNS.get(node.category, node.category)}"
    return phrase(q, relations)


def vla_instruction(
    skill: str, target: Query, receptacle: Query | None, graph: SceneGraph | None = None
) -> str:
    """The local skill's first template naming target and receptacle (see :func:`name_in`)."""
    spec = skill_spec(skill)
    names = {"target": name_in(graph, target, relations=not spec.target_held)}
    if receptacle is not None:
        names["receptacle"] = name_in(graph, receptacle)
    return spec.templates[0].format(**names)


def plan_for(
    mission: str,
    target: Query,
    receptacles: Mapping[str, Query],
    *,
    retreat: bool = True,
    instruction: str | None = None,
    graph: SceneGraph | None = None,
) -> MissionPlan:
    """The plan of a mission family: per milestone Navigate, ExecuteVLA (and Recover retreat)."""
    steps = []
    for m in MISSION_SPECS[mission].milestones:
        rec = None if m.receptacle is None else receptacles[m.receptacle]
        run = ExecuteVLA(m.skill, target, rec, vla_instruction(m.skill, target, rec, graph))
        steps += [Navigate(run.site, m.skill), run]
        if retreat:
            steps.append(Recover("retreat", run.site))
    return MissionPlan(tuple(steps), mission, instruction)


class RuleComposer:
    """The deterministic composer (module docstring); ``retreat`` adds Recover steps."""

    name = "rules"

    def __init__(self, retreat: bool = True) -> None:
        self.retreat = retreat

    def compose(self, instruction: str, graph: SceneGraph) -> MissionPlan:
        rec = recognise(instruction)
        mission, target = _ground_object(rec, graph)
        receptacles = {}
        for m in MISSION_SPECS[mission].milestones:
            cat = m.receptacle
            if cat is not None and cat not in receptacles:
                said = rec.receptacle(cat)
                q = said.query() if said else Query(cat)
                what = f"the receptacle {phrase(q)!r}" if said else f"the {ASSET_NOUNS[cat]}"
                receptacles[cat] = _ground(graph, q, what)
        return plan_for(
            mission, target, receptacles, retreat=self.retreat, instruction=instruction, graph=graph
        )


def _ground_object(rec: Recognition, graph: SceneGraph) -> tuple[str, Query]:
    """(mission family, grounded object query); two store families are told apart here."""
    bottle = rec.families[0] in ("water_plant", "water_then_discard", "discard_empty_bottle")
    default = "bottle" if bottle else "block"
    q = rec.object.query() if rec.object else Query(default)
    what = (
        f"the object {phrase(q)!r}" if rec.object else f"the {default} (the instruction names none)"
    )
    q = _ground(graph, q, what)
    for family in rec.families:
        if MISSION_SPECS[family].milestones[0].target == q.category:
            return family, q
    raise CompositionError(f"{what} is a {q.category}; missions {rec.families} need another")


# --- fixed plans (configs/missions) -------------------------------------------------------


def load_plan(path: str | Path) -> MissionPlan:
    """A plan from a YAML (or JSON) file, validated; errors name the file, step and field."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise CompositionError(f"{path}: cannot read the mission plan: {exc}", "file") from exc
    try:
        return MissionPlan.from_json(data)
    except PlanError as exc:
        raise CompositionError(f"{path}: {exc}", "plan") from exc


def fixed_plan(mission: str, directory: str | Path = MISSIONS_DIR) -> MissionPlan:
    """The fixed plan of a mission family, ``<directory>/<mission>.yaml``."""
    if mission not in C.MISSIONS:
        raise CompositionError(f"unknown mission {mission!r} (known: {', '.join(C.MISSIONS)})")
    plan = load_plan(Path(directory) / f"{mission}.yaml")
    if plan.mission != mission:
        raise CompositionError(f"{directory}/{mission}.yaml: its mission is {plan.mission!r}")
    return plan


def _mention_for(q: Query, rec: Recognition) -> Mention | None:
    """What the instruction says of ``q``'s object or receptacle (None: nothing)."""
    if q.category in OBJECTS:
        return rec.object
    cat = next((c for c in RECEPTACLES if category_matches(q.category, c)), None)
    return None if cat is None else rec.receptacle(cat)


def _lateral(q: Query) -> bool:
    return any(n in ("left_of", "right_of") for n, _ in q.relations)


def _narrow(q: Query, said: Query, where: str) -> Query:
    """``q`` with the instruction's ``said`` attributes and relations added (contradiction:
    CompositionError naming both)."""
    if category_matches(said.category, q.category):
        category = q.category
    elif category_matches(q.category, said.category):
        category = said.category
    else:
        raise CompositionError(
            f"{where}: the instruction names {phrase(said)!r}, but the fixed plan acts on "
            f"{phrase(q)!r}",
            "fixed_plan",
        )
    attrs = dict(q.attributes)
    for key, value in said.attributes:
        if attrs.setdefault(key, value) != value:
            raise CompositionError(
                f"{where}: the instruction asks for {key} {value!r}, but the fixed plan's "
                f"{q.describe()!r} has {key} {attrs[key]!r}",
                "fixed_plan",
            )
    frames = {x.frame for x in (q, said) if _lateral(x)}
    if len(frames) > 1:
        raise CompositionError(
            f"{where}: the instruction's left/right ({said.describe()!r}) and the fixed "
            f"plan's ({q.describe()!r}) are judged from different frames",
            "fixed_plan",
        )
    relations = (*q.relations, *(r for r in said.relations if r not in q.relations))
    return Query(category, attrs, relations, next(iter(frames), q.frame))


def narrow_plan(plan: MissionPlan, rec: Recognition, instruction: str) -> MissionPlan:
    """``plan`` with each query narrowed by what ``rec`` says of its object or receptacle.

    The object mention narrows every query on an object category, a receptacle mention
    those on its category (:func:`_narrow`); a mention no query of the plan is on is
    refused.  An instruction that adds nothing gives ``plan`` itself; else a plan of the
    narrowed queries, its instruction ``instruction`` (VLA texts: :func:`named_plan`).
    """
    said, narrowed = set(), {}
    for i, name, q in plan.queries():
        m = _mention_for(q, rec)
        if m is not None:
            said.add(id(m))
            where = f"fixed plan {plan.mission} steps[{i}].{name} ({plan.steps[i].step})"
            narrowed[q] = _narrow(q, m.query(), where)
    for m in (rec.object, *rec.receptacles):
        if m is not None and id(m) not in said:
            raise CompositionError(
                f"the instruction names {phrase(m.query())!r}, but the fixed plan of "
                f"{plan.mission} has no step on a {m.category}",
                "fixed_plan",
            )
    if all(q == n for q, n in narrowed.items()):
        return plan
    steps = tuple(_narrow_step(s, narrowed) for s in plan.steps)
    return MissionPlan(steps, plan.mission, instruction)


def _narrow_step(step, narrowed: Mapping[Query, Query]):
    fields = ("target", "receptacle")
    change = {f: narrowed[q] for f in fields if (q := getattr(step, f, None)) in narrowed}
    return replace(step, **change) if change else step


def named_plan(plan: MissionPlan, graph: SceneGraph) -> MissionPlan:
    """``plan`` with every ExecuteVLA's instruction naming its (grounded) queries anew."""
    steps = tuple(
        replace(s, instruction=vla_instruction(s.skill, s.target, s.receptacle, graph))
        if isinstance(s, ExecuteVLA)
        else s
        for s in plan.steps
    )
    return replace(plan, steps=steps)


class FixedPlanComposer:
    """Fixed plans per family (the paper's fixed LLM-generated sequences), narrowed by the
    instruction's references (:func:`narrow_plan`) and audited on the graph."""

    name = "fixed"

    def __init__(self, directory: str | Path = MISSIONS_DIR) -> None:
        self.directory = Path(directory)

    def plan(self, mission: str) -> MissionPlan:
        """The family's plan as written, not narrowed by any instruction nor audited."""
        return fixed_plan(mission, self.directory)

    def compose(self, instruction: str, graph: SceneGraph) -> MissionPlan:
        rec = recognise(instruction)
        mission = rec.families[0] if len(rec.families) == 1 else _ground_object(rec, graph)[0]
        fixed = self.plan(mission)
        plan = narrow_plan(fixed, rec, instruction)
        ground_plan(plan, graph)
        return plan if plan is fixed else named_plan(plan, graph)


def composer_from_config(config: Mapping | None) -> Composer:
    """``{"kind": "rules" | "fixed" | "llm", ...}`` -> a composer (``rules`` by default)."""
    config = dict(config or {})
    kind = config.pop("kind", "rules")
    if kind == "rules":
        return RuleComposer(**config)
    if kind == "fixed":
        return FixedPlanComposer(**config)
    if kind == "llm":
        from pipeline.scenegraph.language.llm import LlmComposer  # cycle: llm imports composer

        return LlmComposer(config)
    raise CompositionError(f"unknown composer kind {kind!r} (known: rules, fixed, llm)")
