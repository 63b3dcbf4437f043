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
  grounds each through :func:`~pipeline.scenegraph.resolver.resolve_unique`;
* :class:`FixedPlanComposer` - the fixed plans of ``configs/missions/<family>.yaml``;
* :class:`~pipeline.scenegraph.llm.LlmComposer` - an OpenAI-compatible endpoint.

Every composer audits its plan with :func:`ground_plan` (each query resolves
to exactly one instance) and raises :class:`CompositionError` - carrying the
:class:`~pipeline.scenegraph.resolver.GroundingError`'s reason and candidates
- rather than return a plan that cannot be grounded.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import yaml

from pipeline import constants as C
from pipeline.scenegraph.model import SceneGraph
from pipeline.scenegraph.plan import ExecuteVLA, MissionPlan, Navigate, PlanError, Recover
from pipeline.scenegraph.resolver import GroundingError, Query, resolve_unique
from pipeline.tasks.referring import NOUNS as ASSET_NOUNS
from pipeline.tasks.referring import area_label
from pipeline.tasks.skills import MISSION_SPECS, skill_spec

MISSIONS_DIR = Path(__file__).resolve().parents[2] / "configs" / "missions"


class CompositionError(ValueError):
    """No plan: no mission family matches, or a reference does not ground uniquely."""

    def __init__(self, message: str, reason: str = "", candidates: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.reason = reason  # "no_family", "unsupported", a GroundingError reason, ...
        self.candidates = candidates


class ComposerUnavailable(CompositionError):
    """The composer is not configured (e.g. no LLM endpoint)."""


class Composer(Protocol):
    def compose(self, instruction: str, graph: SceneGraph) -> MissionPlan: ...


# --- the keyword grammar -------------------------------------------------------------

_NOUN_TABLE = {
    "bottle": "bottle | bottles | water bottle | flask",
    "plant_pot": "flower pot | flowerpot | plant pot | pot | planter | plant | plants | flower "
    "| flowers | potted plant",
    "trash_bin": "trash bin | trash can | garbage bin | garbage can | rubbish bin | waste bin "
    "| wastebasket | waste basket | dustbin | bin | trash | garbage | rubbish",
    "storage_box": "storage box | storage bin | storage container | box | crate | container",
    "rect_block": "rectangular block | rectangle block | rect block | rectangular brick "
    "| cuboid | brick",
    "fan_block": "fan shaped block | fan block | fan shaped piece | sector block "
    "| sector shaped block | wedge",
    "block": "block | blocks | cube",
    "cup": "cup | mug",
    "ball": "ball",
    "table": "table | desk",
    "shelf": "shelf | shelves | rack",
    "obstacle": "pillar | column",
    "floor": "floor | ground",
}
NOUNS = {tuple(p.split()): cat for cat, text in _NOUN_TABLE.items() for p in text.split("|")}
OBJECTS = ("bottle", "rect_block", "fan_block", "block")
RECEPTACLES = ("plant_pot", "trash_bin", "storage_box")
FURNITURE = ("table", "shelf", "obstacle", "floor")
RELATION_PHRASES = {
    "to the left of": "left_of", "on the left of": "left_of", "left of": "left_of",
    "to the right of": "right_of", "on the right of": "right_of", "right of": "right_of",
    "next to": "near", "close to": "near", "near": "near", "beside": "near", "by": "near",
    "at": "near", "on top of": "on", "on": "on", "from": "on", "in": "in", "inside": "in",
    "into": "in", "within": "in", "above": "above", "under": "below", "below": "below",
    "beneath": "below", "underneath": "below",
}  # fmt: skip
RELATIONS = sorted(
    ((tuple(k.split()), v) for k, v in RELATION_PHRASES.items()), key=lambda x: -len(x[0])
)
HELD_PHRASES = sorted(
    (tuple(p.split()) for p in ("in the gripper", "in your gripper", "in its gripper", "held",
     "holding", "you are holding", "you re holding", "being held", "grasped", "carried")),
    key=lambda p: -len(p),
)  # fmt: skip
COLOUR_ALIASES = {"gray": "grey", "violet": "purple"}
OTHER_COLOURS = {"pink", "cyan", "magenta", "teal", "gold", "silver", "beige", "navy", "maroon"}
FILLER = {"the", "a", "an", "this", "that", "your", "its", "my", "empty", "small", "little",
          "big", "large", "full", "plastic", "same", "other"}  # fmt: skip
LINK = {",", "that", "which", "is", "are", "stands", "standing", "sits", "sitting", "lying",
        "located", "placed", "at", "in", "on", "from", "of", "one"}  # fmt: skip
SUPERLATIVES = {"leftmost", "rightmost", "nearest", "closest", "farthest", "furthest",
                "largest", "smallest", "biggest", "tallest", "shortest", "middle"}  # fmt: skip
WATER_WORDS = {"water", "waters", "watering", "watered", "pour", "pouring", "irrigate"}
DISCARD_WORDS = {"discard", "throw", "toss", "dispose", "dump", "chuck", "recycle", "rid"}
STORE_WORDS = {"store", "stow", "pack", "put", "place", "drop", "keep", "tidy", "deposit"}
AFTER_WORDS = {"after", "once", "when", "having"}
_FAMILY_HELP = "; ".join(f"{m}: {s.instructions[0]!r}" for m, s in MISSION_SPECS.items())


@dataclass(frozen=True)
class Mention:
    """One noun phrase of the instruction with its colour, site, held mark and relations."""

    category: str
    text: str
    colour: str | None = None
    area: str | None = None
    held: bool | None = None
    relations: tuple[tuple[str, str | Query], ...] = ()
    start: int = 0  # its first token

    def __post_init__(self) -> None:
        object.__setattr__(self, "relations", tuple(self.relations))
        self.query()  # checks the names

    def query(self) -> Query:
        """The resolver query: left/right are judged from the UAM's start pose."""
        attrs = {k: v for k, v in (("colour", self.colour), ("area", self.area),
                 ("held", self.held)) if v is not None}  # fmt: skip
        lateral = any(n in ("left_of", "right_of") for n, _ in self.relations)
        return Query(self.category, attrs, self.relations, "start" if lateral else "world")


@dataclass
class _Draft:
    """A mention while the grammar is still reading it."""

    category: str
    text: str
    colour: str | None = None
    area: str | None = None
    held: bool | None = None
    relations: list = field(default_factory=list)
    start: int = 0

    def freeze(self) -> Mention:
        return Mention(self.category, self.text, self.colour, self.area, self.held,
                       tuple(self.relations), self.start)  # fmt: skip


@dataclass(frozen=True)
class Recognition:
    """The mission families an instruction may mean (two for "store the block") and mentions."""

    families: tuple[str, ...]
    object: Mention | None
    receptacles: tuple[Mention, ...]

    def receptacle(self, category: str) -> Mention | None:
        return next((m for m in self.receptacles if m.category == category), None)


def tokenise(text: str) -> list[str]:
    return re.findall(r"[a-z]+|[,.;:!?]", text.lower().replace("-", " ").replace("_", " "))


def _match(tokens: list[str], i: int, table) -> tuple[tuple[str, ...], object] | None:
    for phrase, value in table:
        if tuple(tokens[i : i + len(phrase)]) == phrase:
            return phrase, value
    return None


_NOUN_LIST = sorted(NOUNS.items(), key=lambda x: -len(x[0]))


def _adjectives(tokens: list[str], i: int) -> str | None:
    """The colour among the words right before the noun at ``i``."""
    colour = None
    j = i - 1
    while j >= 0 and (tokens[j] in FILLER or _colour(tokens[j])):
        colour = colour or _colour(tokens[j])
        j -= 1
    return colour


def _colour(word: str) -> str | None:
    word = COLOUR_ALIASES.get(word, word)
    return word if word in C.COLORS or word in OTHER_COLOURS else None


def _mentions(tokens: list[str]) -> list[_Draft]:
    """Head mentions in order, with their colours, sites, held marks and relations.

    A relation phrase or a site describes the last head mention only when it
    follows that mention's words directly (link words such as "which is"
    aside); otherwise it belongs to what comes next ("discard it in the bin").
    """
    heads: list[_Draft] = []
    rel: tuple[str, int] | None = None  # a relation phrase awaiting its landmark noun
    pending: dict = {}  # site / held said before the noun they describe
    end = 0  # the token after the last head mention or its modifiers

    def adjacent(i: int) -> bool:
        return bool(heads) and all(t in LINK or t in FILLER for t in tokens[end:i])

    i = 0
    while i < len(tokens):
        word = tokens[i]
        if word in SUPERLATIVES:
            raise CompositionError(
                f"{word!r} is a superlative the scene graph cannot express as a query; name the "
                "object by colour, site or a relation (e.g. 'left of the blue cup')",
                "unsupported",
            )
        if word == "site" and i + 1 < len(tokens) and tokens[i + 1] in ("a", "b"):
            area = f"site_{tokens[i + 1]}"
            if adjacent(i):
                heads[-1].area, end = area, i + 2
            else:
                pending["area"] = area
            i += 2
            continue
        held = _match(tokens, i, [(p, True) for p in HELD_PHRASES])
        if held:
            j = i + len(held[0])
            while j < len(tokens) and (tokens[j] in FILLER or _colour(tokens[j])):
                j += 1
            if adjacent(i) and not _match(tokens, j, _NOUN_LIST):
                heads[-1].held, end = True, i + len(held[0])
            else:
                pending["held"] = True
            i += len(held[0])
            continue
        noun = _match(tokens, i, _NOUN_LIST)
        if noun:
            phrase, cat = noun
            m = _Draft(cat, " ".join(phrase), _adjectives(tokens, i), start=i, **pending)
            pending = {}
            gap_ok = rel is not None and all(t in FILLER or _colour(t) for t in tokens[rel[1] : i])
            if gap_ok and heads:
                _attach(heads, heads[-1], rel[0], m)
            else:
                heads.append(m)
            rel, end = None, i + len(phrase)
            i += len(phrase)
            continue
        found = _match(tokens, i, RELATIONS) if adjacent(i) else None
        if found:
            rel = (found[1], i + len(found[0]))
            i += len(found[0])
            continue
        i += 1
    return heads


def _attach(heads: list[_Draft], head: _Draft, name: str, m: _Draft) -> None:
    """A noun after a relation phrase: a landmark of ``head``, or itself a new head."""
    if name == "in" and m.category == head.category:  # "the plant in the red pot": one thing
        head.colour = head.colour or m.colour
        return
    goal = name == "in" and m.category in RECEPTACLES and head.category in OBJECTS
    if goal or (name == "on" and m.category not in FURNITURE):
        heads.append(m)  # "put the block into the box", "water the plant from the bottle"
        return
    target = Query(m.category, {"colour": m.colour}) if m.colour else m.category
    head.relations.append((name, target))


def _merge(mentions: list[_Draft], what: str) -> Mention | None:
    """One mention per role; repeated mentions must agree ("the bottle ... the bottle")."""
    if not mentions:
        return None
    out = mentions[0]
    for m in mentions[1:]:
        for key in ("colour", "area", "held"):
            a, b = getattr(out, key), getattr(m, key)
            if a is not None and b is not None and a != b:
                raise CompositionError(
                    f"the instruction names two different {what}s ({key} {a!r} and {b!r}); "
                    "a mission acts on one",
                    "unsupported",
                )
            setattr(out, key, a if a is not None else b)
        if m.category != "block" and out.category in ("block", m.category):
            out.category = m.category
        elif m.category not in ("block", out.category):
            raise CompositionError(
                f"the instruction names a {out.category} and a {m.category}; a mission acts on "
                "one block",
                "unsupported",
            )
        out.relations += [r for r in m.relations if r not in out.relations]
    return out.freeze()


def _noun_positions(tokens: list[str]) -> set[int]:
    """Token positions inside noun phrases ("water" in "water bottle" is no verb)."""
    out, i = set(), 0
    while i < len(tokens):
        noun = _match(tokens, i, _NOUN_LIST)
        n = len(noun[0]) if noun else 1
        if noun:
            out.update(range(i, i + n))
        i += n
    return out


def _cue(tokens: list[str], words: set[str], heads: list[_Draft], category: str) -> int | None:
    """The first position of a cue word (outside noun phrases) or of a ``category`` mention."""
    nouns = _noun_positions(tokens)
    spots = [i for i, t in enumerate(tokens) if t in words and i not in nouns]
    spots += [m.start for m in heads if m.category == category]
    return min(spots) if spots else None


def recognise(instruction: str) -> Recognition:
    """The mission families of ``instruction`` by keyword rules (no ML), and its mentions."""
    if not isinstance(instruction, str) or not instruction.strip():
        raise CompositionError("the instruction is empty", "no_family")
    tokens = tokenise(instruction)
    heads = _mentions(tokens)
    others = sorted({m.category for m in heads if m.category in ("cup", "ball")})
    if others:
        raise CompositionError(
            f"no mission acts on a {' or '.join(others)} (missions: {_FAMILY_HELP})", "unsupported"
        )
    obj = _merge([m for m in heads if m.category in OBJECTS], "object")
    recs = tuple(
        m
        for c in RECEPTACLES
        if (m := _merge([h for h in heads if h.category == c], ASSET_NOUNS[c]))
    )
    water = _cue(tokens, WATER_WORDS, heads, "plant_pot")
    discard = _cue(tokens, DISCARD_WORDS, heads, "trash_bin")
    has_box = any(m.category == "storage_box" for m in recs)
    block = obj is not None and obj.category != "bottle"
    if obj is not None and obj.held:
        raise CompositionError(
            f"the {obj.text} is already held, but every mission begins by acquiring its "
            "object; run the local skill alone instead",
            "unsupported",
        )
    if block and (water is not None or discard is not None):
        raise CompositionError(
            "no mission waters the plant with a block or discards one (blocks are stored in "
            f"the storage box); missions: {_FAMILY_HELP}",
            "unsupported",
        )
    if has_box and not block:
        if obj is not None or water is not None or discard is not None:
            raise CompositionError(
                "no mission puts a bottle into the storage box (only blocks are stored)",
                "unsupported",
            )
    if block or has_box:
        if not has_box and not set(tokens) & STORE_WORDS:
            raise CompositionError(
                f"{instruction!r}: a block can only be stored (e.g. 'store the red block'); "
                f"missions: {_FAMILY_HELP}",
                "no_family",
            )
        cat = obj.category if obj is not None else "block"
        families = {"rect_block": ("store_rect_block",), "fan_block": ("store_fan_block",)}
        return Recognition(families.get(cat, ("store_rect_block", "store_fan_block")), obj, recs)
    if water is not None and discard is not None:
        if discard < water and not set(tokens[discard:water]) & AFTER_WORDS:
            raise CompositionError(
                "discarding the bottle before watering is no mission (the only order supported "
                "is water the plant, then discard the bottle)",
                "unsupported",
            )
        family = "water_then_discard"
    elif water is not None:
        family = "water_plant"
    elif discard is not None:
        family = "discard_empty_bottle"
    else:
        raise CompositionError(
            f"{instruction!r} matches no mission family (picking up alone is a local skill); "
            f"missions: {_FAMILY_HELP}",
            "no_family",
        )
    return Recognition((family,), obj, recs)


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


class FixedPlanComposer:
    """Fixed plans per family (the paper's fixed LLM-generated sequences), audited on the graph."""

    name = "fixed"

    def __init__(self, directory: str | Path = MISSIONS_DIR) -> None:
        self.directory = Path(directory)

    def plan(self, mission: str) -> MissionPlan:
        return fixed_plan(mission, self.directory)

    def compose(self, instruction: str, graph: SceneGraph) -> MissionPlan:
        rec = recognise(instruction)
        mission = rec.families[0] if len(rec.families) == 1 else _ground_object(rec, graph)[0]
        plan = self.plan(mission)
        ground_plan(plan, graph)
        return plan


def composer_from_config(config: Mapping | None) -> Composer:
    """``{"kind": "rules" | "fixed" | "llm", ...}`` -> a composer (``rules`` by default)."""
    config = dict(config or {})
    kind = config.pop("kind", "rules")
    if kind == "rules":
        return RuleComposer(**config)
    if kind == "fixed":
        return FixedPlanComposer(**config)
    if kind == "llm":
        from pipeline.scenegraph.llm import LlmComposer

        return LlmComposer(config)
    raise CompositionError(f"unknown composer kind {kind!r} (known: rules, fixed, llm)")
