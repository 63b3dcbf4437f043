"""The rule composer's keyword grammar: an instruction -> its mission family and mentions.

:func:`recognise` tokenises the instruction (:func:`tokenise`), finds the object,
receptacle and furniture nouns (:data:`NOUNS`), their colours, sites, held and relation
phrases ("the red bottle left of the blue cup", "the bin by the shelf") as
mentions (:class:`Mention`), and the family's cue words (water, discard, store, after), and returns
a :class:`Recognition`: the family of :data:`~pipeline.tasks.skills.MISSION_SPECS` and
one resolver query per mention.  Grounding the queries in a graph is the composer's
(:mod:`.composer`); an instruction no family matches raises
:class:`~.plan.CompositionError` naming the families.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from pipeline import constants as C
from pipeline.scenegraph.plan import CompositionError
from pipeline.scenegraph.resolver import Query
from pipeline.tasks.referring import NOUNS as ASSET_NOUNS
from pipeline.tasks.skills import MISSION_SPECS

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
FILLER = {
    "the",
    "a",
    "an",
    "this",
    "that",
    "your",
    "its",
    "my",
    "empty",
    "small",
    "little",
    "big",
    "large",
    "full",
    "plastic",
    "same",
    "other",
}
LINK = {
    ",",
    "that",
    "which",
    "is",
    "are",
    "stands",
    "standing",
    "sits",
    "sitting",
    "lying",
    "located",
    "placed",
    "at",
    "in",
    "on",
    "from",
    "of",
    "one",
}
SUPERLATIVES = {
    "leftmost",
    "rightmost",
    "nearest",
    "closest",
    "farthest",
    "furthest",
    "largest",
    "smallest",
    "biggest",
    "tallest",
    "shortest",
    "middle",
}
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
        attrs = {
            k: v
            for k, v in (("colour", self.colour), ("area", self.area), ("held", self.held))
            if v is not None
        }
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
        return Mention(
            self.category,
            self.text,
            self.colour,
            self.area,
            self.held,
            tuple(self.relations),
            self.start,
        )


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
