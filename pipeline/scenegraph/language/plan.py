"""Graph-grounded mission plans Pi_l = (u_1, ..., u_N) (paper, Sec. VI-A, Alg. 1).

"Each step refers to a graph-described task target rather than specifying
metric coordinates or control commands"; a deterministic executor runs the
sequence as a state machine.  A step is one of

* :class:`Navigate` - transfer to the interaction region of skill ``purpose``
  on the object ``target`` names;
* :class:`ExecuteVLA` - run local skill ``skill`` on ``target`` (into
  ``receptacle``) with the language ``instruction`` the VLA receives;
* :class:`Recover` - ``retreat`` (back out of the interaction region just
  used to the handoff state it was entered from) or ``rehover`` (hover in
  place and settle before a handoff is verified again), optionally naming
  the ``target`` whose region is meant.

Targets are resolver :class:`~pipeline.scenegraph.language.resolver.Query` s over the
scene graph the plan was composed on: an executor grounds every query once,
before motion (the audit of Sec. VII-C), and keeps that binding while the
objects move - a grasped bottle stays the same instance.
:class:`MissionPlan` checks on construction that the plan is executable:
every ExecuteVLA follows a Navigate to its interaction object (the target,
or the receptacle when the skill starts with the target held) for its skill,
with only ``rehover`` steps between; receptacles are given iff the skill has
one; a skill on a held object acts on the object grasped last; and no number
or coordinate stands where a graph description is expected.  The JSON form
(:data:`PLAN_SCHEMA`, :func:`plan_from_json`) raises :class:`PlanError`
naming the step and the field.  :meth:`MissionPlan.milestones` lists the
physical milestones of Sec. VII-A a plan claims to achieve, for the evaluator.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import ClassVar

from pipeline import constants as C
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.language.resolver import (
    Query,
    QueryError,
    category_matches,
    resolve_unique,
)
from pipeline.tasks.skills import MISSION_SPECS, Milestone, MissionSpec, skill_spec

FORMAT = "uam-mission-plan"
VERSION = 1
STEP_KINDS = ("navigate", "execute_vla", "recover")
RECOVER_KINDS = ("retreat", "rehover")
RELEASE_SKILLS = ("store_block", "discard_bottle")  # open the gripper: nothing held after
METRIC_KEYS = frozenset(
    "pos position pose xyz xy x y z yaw coordinates coords point location waypoint waypoints "
    "offset".split()
)  # step or query keys that would carry metric targets
_METRIC_TEXT = re.compile(
    r"\d(\.\d+)?\s*(m|cm|mm|metres?|meters?)\b|\(\s*-?\d+(\.\d+)?\s*,\s*-?\d+(\.\d+)?"
)


class CompositionError(ValueError):
    """No plan: no mission family matches, or a reference does not ground uniquely."""

    def __init__(self, message: str, reason: str = "", candidates: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.reason = reason  # "no_family", "unsupported", a GroundingError reason, ...
        self.candidates = candidates


class PlanError(ValueError):
    """A malformed or non-executable plan; ``step`` (index) and ``field`` say where."""

    def __init__(
        self, message: str, step: int | None = None, field: str | None = None, kind: str = ""
    ) -> None:
        self.step, self.field, self.kind, self.detail = step, field, kind, message
        where = "" if step is None else f"steps[{step}]"
        if field:
            where = f"{where}.{field}" if where else field
        if kind:
            where = f"{where} ({kind})"
        super().__init__(
            f"mission plan {where}: {message}" if where else f"mission plan: {message}"
        )

    def at(self, step: int, kind: str = "") -> PlanError:
        """The same error located at ``steps[step]``, a step of ``kind``."""
        return PlanError(self.detail, step, self.field, kind or self.kind)


def _check_query(q, field: str, optional: bool = False) -> None:
    if q is None and optional:
        return
    if not isinstance(q, Query):
        raise PlanError(f"expected a graph query, got {_what(q)}{_metric_hint(q)}", field=field)
    if not isinstance(q.frame, str):
        raise PlanError("frame must be 'world' or 'start', not a metric Viewer", field=field)
    for i, (_, target) in enumerate(q.relations):
        if isinstance(target, Query):
            _check_query(target, f"{field}.relations[{i}]")
        elif _is_number_text(target):
            raise PlanError(
                f"relation target {target!r} is a number{_metric_hint(1.0)}", field=field
            )


def _is_number_text(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _what(value) -> str:
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, int | float):
        return f"a number ({value!r})"
    if isinstance(value, list | tuple) and value and all(isinstance(v, int | float) for v in value):
        return f"a list of numbers ({list(value)!r})"
    return f"{type(value).__name__} {value!r}"[:120]


def _metric_hint(value) -> str:
    numeric = isinstance(value, int | float) and not isinstance(value, bool)
    listy = isinstance(value, list | tuple) and any(isinstance(v, int | float) for v in value)
    if numeric or listy:
        return (
            "; plans name targets through the scene graph (category, attributes, relations), "
            "never by metric coordinates"
        )
    return ""


def _check_skill(name, field: str) -> None:
    if name not in C.SKILLS:
        raise PlanError(f"unknown skill {name!r} (known: {', '.join(C.SKILLS)})", field=field)


def _fits(q: Query, categories) -> bool:
    return any(category_matches(q.category, c) for c in categories)


@dataclass(frozen=True)
class Navigate:
    """Transfer to the interaction region of skill ``purpose`` on ``target``."""

    target: Query
    purpose: str
    step: ClassVar[str] = "navigate"

    def __post_init__(self) -> None:
        _check_query(self.target, "target")
        _check_skill(self.purpose, "purpose")


@dataclass(frozen=True)
class ExecuteVLA:
    """Run local skill ``skill`` on ``target`` (into ``receptacle``) with ``instruction``."""

    skill: str
    target: Query
    receptacle: Query | None
    instruction: str
    step: ClassVar[str] = "execute_vla"

    def __post_init__(self) -> None:
        _check_skill(self.skill, "skill")
        spec = skill_spec(self.skill)
        _check_query(self.target, "target")
        if not _fits(self.target, spec.accepted_targets):
            raise PlanError(
                f"skill {self.skill!r} acts on {' or '.join(spec.accepted_targets)}, "
                f"not {self.target.category!r}",
                field="target",
            )
        if spec.receptacle_category is None:
            if self.receptacle is not None:
                raise PlanError(f"skill {self.skill!r} takes no receptacle", field="receptacle")
        else:
            if self.receptacle is None:
                raise PlanError(
                    f"skill {self.skill!r} needs a {spec.receptacle_category} receptacle",
                    field="receptacle",
                )
            _check_query(self.receptacle, "receptacle")
            if not _fits(self.receptacle, (spec.receptacle_category,)):
                raise PlanError(
                    f"skill {self.skill!r} needs a {spec.receptacle_category}, "
                    f"not {self.receptacle.category!r}",
                    field="receptacle",
                )
        if not isinstance(self.instruction, str) or not self.instruction.strip():
            raise PlanError("must be a non-empty string", field="instruction")
        if _METRIC_TEXT.search(self.instruction):
            raise PlanError(
                f"{self.instruction!r} contains metric coordinates or distances; "
                "name targets through the scene graph",
                field="instruction",
            )

    @property
    def site(self) -> Query:
        """The object the UAM goes to: the receptacle when the target starts held."""
        return self.receptacle if skill_spec(self.skill).target_held else self.target


@dataclass(frozen=True)
class Recover:
    """``retreat`` from, or ``rehover`` at, the last (or ``target``'s) interaction region."""

    kind: str
    target: Query | None = None
    step: ClassVar[str] = "recover"

    def __post_init__(self) -> None:
        if self.kind not in RECOVER_KINDS:
            raise PlanError(
                f"unknown recovery kind {self.kind!r} (known: {', '.join(RECOVER_KINDS)})",
                field="kind",
            )
        _check_query(self.target, "target", optional=True)


Step = Navigate | ExecuteVLA | Recover


@dataclass(frozen=True)
class MissionPlan:
    """An ordered, executable plan; ``mission`` (a family) and ``instruction`` are optional."""

    steps: tuple[Step, ...]
    mission: str | None = None
    instruction: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "steps", tuple(self.steps))
        if not self.steps:
            raise PlanError("has no steps", field="steps")
        for i, s in enumerate(self.steps):
            if not isinstance(s, Navigate | ExecuteVLA | Recover):
                raise PlanError(f"expected a Navigate, ExecuteVLA or Recover, got {_what(s)}", i)
        if self.mission is not None and self.mission not in C.MISSIONS:
            raise PlanError(
                f"unknown mission {self.mission!r} (known: {', '.join(C.MISSIONS)})",
                field="mission",
            )
        try:
            _check_sequence(self.steps)
            if self.mission is not None:
                _check_mission(self)
        except PlanError as exc:
            if exc.step is None:
                raise
            raise exc.at(exc.step, self.steps[exc.step].step) from None

    @property
    def executions(self) -> tuple[tuple[int, ExecuteVLA], ...]:
        return tuple((i, s) for i, s in enumerate(self.steps) if isinstance(s, ExecuteVLA))

    def queries(self) -> tuple[tuple[int, str, Query], ...]:
        """Every (step index, field, query) of the plan, in order: what an audit grounds."""
        out = []
        for i, s in enumerate(self.steps):
            for name in ("target", "receptacle"):
                q = getattr(s, name, None)
                if q is not None:
                    out.append((i, name, q))
        return tuple(out)

    def milestones(self, graph: SceneGraph | None = None) -> tuple[Milestone, ...]:
        """The milestones the plan claims, one per ExecuteVLA (categories made concrete).

        A head-noun category (``block``) is resolved in ``graph``; without one,
        only where the skill accepts a single matching category.
        """
        return tuple(
            Milestone(
                s.skill,
                _concrete(s.target, skill_spec(s.skill).accepted_targets, graph, i, "target"),
                None
                if s.receptacle is None
                else _concrete(
                    s.receptacle, (skill_spec(s.skill).receptacle_category,), graph, i, "receptacle"
                ),
            )
            for i, s in self.executions
        )

    def mission_spec(self, graph: SceneGraph | None = None) -> MissionSpec:
        """The :class:`MissionSpec` (family, milestones) the plan claims, for the evaluator."""
        milestones = self.milestones(graph)
        for spec in MISSION_SPECS.values():
            if spec.milestones == milestones:
                texts = (self.instruction,) if self.instruction else spec.instructions
                return MissionSpec(spec.name, milestones, texts)
        raise PlanError(
            f"its milestones {[(m.skill, m.target) for m in milestones]} are no mission family's "
            f"(families: {', '.join(C.MISSIONS)})"
        )

    def to_json(self) -> dict:
        return plan_to_json(self)

    @classmethod
    def from_json(cls, data) -> MissionPlan:
        return plan_from_json(data)


def _concrete(q: Query, allowed, graph: SceneGraph | None, i: int, field: str) -> str:
    if q.category in C.ASSET_CATEGORIES:
        return q.category
    fits = [c for c in allowed if category_matches(q.category, c)]
    if len(fits) == 1:
        return fits[0]
    if graph is None:
        raise PlanError(
            f"category {q.category!r} could be {' or '.join(fits)}: pass the scene graph", i, field
        )
    return resolve_unique(graph, q).category


def _check_sequence(steps: tuple[Step, ...]) -> None:
    pending: tuple[int, Navigate] | None = None  # the Navigate awaiting its ExecuteVLA
    held: tuple[int, Query] | None = None  # the object grasped last in this plan, if any
    for i, s in enumerate(steps):
        if isinstance(s, Recover):
            if pending is not None and s.kind != "rehover":
                raise PlanError(
                    f"a {s.kind!r} between the navigate at steps[{pending[0]}] and its "
                    "execute_vla leaves the interaction region; only 'rehover' may stand there",
                    i,
                    "kind",
                )
            continue
        if isinstance(s, Navigate):
            if pending is not None:
                raise PlanError(
                    f"the navigate at steps[{pending[0]}] for {pending[1].purpose!r} is not "
                    "followed by its execute_vla",
                    i,
                )
            pending = (i, s)
            continue
        if pending is None:
            raise PlanError(f"execute_vla {s.skill!r} is not preceded by a navigate", i)
        j, nav = pending
        if nav.purpose != s.skill:
            raise PlanError(f"follows a navigate for {nav.purpose!r} (steps[{j}])", i, "skill")
        if nav.target != s.site:
            raise PlanError(
                f"the navigate at steps[{j}] goes to {nav.target.describe()!r} but skill "
                f"{s.skill!r} needs {s.site.describe()!r}",
                i,
                "receptacle" if s.site is s.receptacle else "target",
            )
        pending = None
        spec = skill_spec(s.skill)
        if spec.target_held:
            marked = dict(s.target.attributes).get("held") is True
            if held is not None and held[1] != s.target and not marked:
                raise PlanError(
                    f"{s.target.describe()!r} is not the object grasped at steps[{held[0]}] "
                    f"({held[1].describe()!r})",
                    i,
                    "target",
                )
            if s.skill in RELEASE_SKILLS:
                held = None
        else:
            if held is not None:
                raise PlanError(
                    f"the gripper still holds {held[1].describe()!r} grasped at steps[{held[0]}]",
                    i,
                    "skill",
                )
            held = (i, s.target)
    if pending is not None:
        raise PlanError(f"the navigate for {pending[1].purpose!r} has no execute_vla", pending[0])


def _check_mission(plan: MissionPlan) -> None:
    spec = MISSION_SPECS[plan.mission]
    got = [s.skill for _, s in plan.executions]
    want = [m.skill for m in spec.milestones]
    if got != want:
        raise PlanError(f"mission {plan.mission!r} runs {want}, the steps run {got}", None, "steps")
    for (i, s), m in zip(plan.executions, spec.milestones, strict=True):
        if not category_matches(s.target.category, m.target):
            raise PlanError(f"mission {plan.mission!r} acts on a {m.target}", i, "target")


# --- JSON -------------------------------------------------------------------------------

_STEP_KEYS = {  # step -> (required, optional) keys besides "step"
    "navigate": ({"target", "purpose"}, set()),
    "execute_vla": ({"skill", "target", "instruction"}, {"receptacle"}),
    "recover": ({"kind"}, {"target"}),
}
_QUERY_SCHEMA = {
    "type": "object",
    "required": ["category"],
    "properties": {
        "category": {"type": "string", "description": "object category or its head noun"},
        "attributes": {"type": "object", "description": "colour, area, held, support, kind"},
        "relations": {"type": "array", "items": {"description": "[relation, id|category|query]"}},
        "frame": {"enum": ["world", "start"]},
    },
    "additionalProperties": False,
}
_FIELD_SCHEMA = {
    "target": _QUERY_SCHEMA,
    "receptacle": _QUERY_SCHEMA,
    "purpose": {"enum": list(C.SKILLS)},
    "skill": {"enum": list(C.SKILLS)},
    "instruction": {"type": "string"},
    "kind": {"enum": list(RECOVER_KINDS)},
}


def _step_schema(step: str) -> dict:
    required, optional = _STEP_KEYS[step]
    props = {k: _FIELD_SCHEMA[k] for k in sorted(required)}
    props |= {k: {"oneOf": [_FIELD_SCHEMA[k], {"type": "null"}]} for k in sorted(optional)}
    return {
        "type": "object",
        "required": ["step", *sorted(required)],
        "properties": {"step": {"const": step}, **props},
        "additionalProperties": False,
    }


PLAN_SCHEMA = {  # JSON Schema of the plan format; plan_from_json checks it by hand
    "type": "object",
    "required": ["steps"],
    "properties": {
        "format": {"const": FORMAT},
        "version": {"const": VERSION},
        "mission": {"enum": list(C.MISSIONS)},
        "instruction": {"type": "string"},
        "steps": {
            "type": "array",
            "minItems": 1,
            "items": {"oneOf": [_step_schema(k) for k in STEP_KINDS]},
        },
    },
    "additionalProperties": False,
}


def query_to_json(q: Query) -> dict:
    out: dict = {"category": q.category}
    if q.attributes:
        out["attributes"] = dict(q.attributes)
    if q.relations:
        out["relations"] = [
            [n, query_to_json(t) if isinstance(t, Query) else t] for n, t in q.relations
        ]
    if q.frame != "world":
        out["frame"] = q.frame
    return out


def query_from_json(data, field: str = "query") -> Query:
    """A :class:`Query` from its JSON object; :class:`PlanError` at ``field`` otherwise."""
    if not isinstance(data, dict):
        raise PlanError(
            f"expected a graph query object, got {_what(data)}{_metric_hint(data)}", field=field
        )
    _keys(data, {"category"}, {"attributes", "relations", "frame"}, field)
    for key, value in dict(data.get("attributes") or {}).items():
        if _metric_hint(value):
            raise PlanError(f"is {_what(value)}{_metric_hint(value)}", field=f"{field}.{key}")
    rels = data.get("relations", [])
    if not isinstance(rels, list):
        raise PlanError(
            f"must be a list of [relation, target] pairs, got {_what(rels)}",
            field=f"{field}.relations",
        )
    relations = []
    for k, rel in enumerate(rels):
        where = f"{field}.relations[{k}]"
        if not isinstance(rel, list | tuple) or len(rel) != 2:
            raise PlanError(f"must be a [relation, target] pair, got {_what(rel)}", field=where)
        name, target = rel
        if not isinstance(name, str):
            hint = (
                " (YAML reads an unquoted on/yes/no as a boolean: quote it)" if name is True else ""
            )
            raise PlanError(f"relation name {name!r} is not a string{hint}", field=where)
        if isinstance(target, dict):
            target = query_from_json(target, f"{where}[1]")
        elif not isinstance(target, str):
            raise PlanError(f"target is {_what(target)}{_metric_hint(target)}", field=where)
        relations.append((name, target))
    try:
        return Query(
            data["category"], data.get("attributes") or {}, relations, data.get("frame", "world")
        )
    except QueryError as exc:
        raise PlanError(str(exc), field=field) from None


def _keys(data: dict, required: set, optional: set, field: str | None) -> None:
    for key in data:
        if key in METRIC_KEYS:
            raise PlanError(
                f"key {key!r} gives metric coordinates; plans name targets through the scene "
                "graph, never by position",
                field=field,
            )
        if key not in required | optional:
            raise PlanError(
                f"unknown key {key!r} (allowed: {', '.join(sorted(required | optional))})",
                field=field,
            )
    missing = sorted(required - set(data))
    if missing:
        raise PlanError(f"missing {', '.join(repr(m) for m in missing)}", field=field)


def _step_from_json(data) -> Step:
    if not isinstance(data, dict):
        raise PlanError(f"expected a step object, got {_what(data)}")
    kind = data.get("step")
    if kind not in STEP_KINDS:
        raise PlanError(
            f"'step' must be one of {', '.join(STEP_KINDS)}, got {kind!r}", None, "step"
        )
    required, optional = _STEP_KEYS[kind]
    _keys(data, required | {"step"}, optional, None)

    def q(key, optional=False):
        value = data.get(key)
        return None if value is None and optional else query_from_json(value, key)

    if kind == "navigate":
        return Navigate(q("target"), data["purpose"])
    if kind == "execute_vla":
        return ExecuteVLA(data["skill"], q("target"), q("receptacle", True), data["instruction"])
    return Recover(data["kind"], q("target", True))


def plan_from_json(data) -> MissionPlan:
    """A :class:`MissionPlan` from its JSON object (:data:`PLAN_SCHEMA`), fully checked."""
    if not isinstance(data, dict):
        raise PlanError(f"expected a JSON object with 'steps', got {_what(data)}")
    _keys(data, {"steps"}, {"format", "version", "mission", "instruction"}, None)
    if data.get("format", FORMAT) != FORMAT or data.get("version", VERSION) != VERSION:
        raise PlanError(f"format/version must be {FORMAT!r} / {VERSION}", field="format")
    if not isinstance(data["steps"], list) or not data["steps"]:
        raise PlanError(f"must be a non-empty list, got {_what(data['steps'])}", field="steps")
    steps = []
    for i, item in enumerate(data["steps"]):
        try:
            steps.append(_step_from_json(item))
        except PlanError as exc:
            kind = item.get("step") if isinstance(item, dict) else None
            raise exc.at(i, kind if kind in STEP_KINDS else "") from None
    instruction = data.get("instruction")
    if instruction is not None and not isinstance(instruction, str):
        raise PlanError(f"must be a string, got {_what(instruction)}", field="instruction")
    return MissionPlan(tuple(steps), data.get("mission"), instruction)


def step_to_json(s: Step) -> dict:
    if isinstance(s, Navigate):
        return {"step": s.step, "target": query_to_json(s.target), "purpose": s.purpose}
    if isinstance(s, ExecuteVLA):
        rec = None if s.receptacle is None else query_to_json(s.receptacle)
        return {
            "step": s.step,
            "skill": s.skill,
            "target": query_to_json(s.target),
            "receptacle": rec,
            "instruction": s.instruction,
        }
    out = {"step": s.step, "kind": s.kind}
    if s.target is not None:
        out["target"] = query_to_json(s.target)
    return out


def plan_to_json(plan: MissionPlan) -> dict:
    out: dict = {"format": FORMAT, "version": VERSION}
    if plan.mission is not None:
        out["mission"] = plan.mission
    if plan.instruction is not None:
        out["instruction"] = plan.instruction
    out["steps"] = [step_to_json(s) for s in plan.steps]
    return out
