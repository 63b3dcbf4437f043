"""The rule composer's keyword grammar: an instruction -> its mission family and mentions.

:func:`recognise` tokenises the instruction and first refuses what no plan can express
(:mod:`.lexicon`: metric coordinates, numbers, negation, repetition, superlatives, words
outside its vocabulary).  It then reads, left to right, the object, receptacle and
furniture nouns (:data:`~.lexicon.NOUNS`), their colours, sites, held and relation phrases
("the red bottle left of the blue cup", "the bin by the shelf") as mentions
(:class:`Mention`), and the family's cue words (water, discard, store, after), and returns
a :class:`Recognition`: the family of :data:`~pipeline.tasks.skills.MISSION_SPECS` and
one resolver query per mention.  Every word must find its place: a relation phrase
follows its object directly and is followed by its landmark (prepositions such as "in"
or "by" may head other complements), a colour stands before its noun, one mention has
one colour and site, and an action asked for again after another (water, discard,
water) is a repetition.  What does not fit raises :class:`~.plan.CompositionError`
naming the word, as does an instruction no family matches (naming the families).
Grounding the queries in a graph is the composer's (:mod:`.composer`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.scenegraph.language.lexicon import (
    AFTER_WORDS,
    CUE_WORDS,
    DISCARD_WORDS,
    FILLER,
    FURNITURE,
    HELD_PHRASES,
    LINK,
    NOUNS,
    OBJECTS,
    PLURAL_OBJECTS,
    PREPOSITIONS,
    RECEPTACLES,
    RELATIONS,
    SITE_WORDS,
    STORE_WORDS,
    WATER_WORDS,
    at,
    colour,
    refuse_unknown,
    refuse_unplaced,
    refuse_unsupported,
    tokenise,
)
from pipeline.scenegraph.language.plan import CompositionError
from pipeline.scenegraph.language.resolver import Query
from pipeline.tasks.referring import NOUNS as ASSET_NOUNS
from pipeline.tasks.skills import MISSION_SPECS

_FAMILY_HELP = "; ".join(f"{m}: {s.instructions[0]!r}" for m, s in MISSION_SPECS.items())
_ATTRIBUTES = ("colour", "area", "held")
_BACK_REFERENCE = AFTER_WORDS | {"is", "are", "was", "been", "be"}  # "once it is watered"
_NOUN_LIST = sorted(NOUNS.items(), key=lambda x: -len(x[0]))
_HELD_TABLE = [(p, True) for p in HELD_PHRASES]
_ACTIONS = {"water": WATER_WORDS, "discard": DISCARD_WORDS, "store": STORE_WORDS}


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
        attrs = {k: getattr(self, k) for k in _ATTRIBUTES if getattr(self, k) is not None}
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

    def give(self, key: str, value, what: str = "") -> None:
        """Set attribute ``key``; a second, different value is refused (one thing, one colour)."""
        old = getattr(self, key)
        if old is not None and old != value:
            raise CompositionError(
                f"the instruction names two different {what or self.text}s ({key} {old!r} and "
                f"{value!r}); a mission acts on one",
                "unsupported",
            )
        setattr(self, key, value)

    def attributes(self) -> dict:
        return {k: getattr(self, k) for k in _ATTRIBUTES if getattr(self, k) is not None}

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


def _match(tokens: list[str], i: int, table) -> tuple[tuple[str, ...], object] | None:
    for phrase, value in table:
        if tuple(tokens[i : i + len(phrase)]) == phrase:
            return phrase, value
    return None


def _adjectives(tokens: list[str], i: int) -> tuple[str | None, set[int]]:
    """(the colour among the words right before the noun at ``i``, the colours' positions)."""
    colours: dict[int, str] = {}
    j = i - 1
    while j >= 0 and (tokens[j] in FILLER or colour(tokens[j])):
        if colour(tokens[j]):
            colours[j] = colour(tokens[j])
        j -= 1
    if len(set(colours.values())) > 1:
        raise CompositionError(
            f"two colours ({', '.join(map(repr, sorted(set(colours.values()))))}) for one "
            f"{tokens[i]} ({at(tokens, i)}); a mention has one colour",
            "unsupported",
        )
    return next(iter(colours.values()), None), set(colours)


@dataclass
class _Reader:
    """One left-to-right reading of the tokens (:func:`_read`): mentions and placed words.

    A relation phrase or a site describes the last head mention only when it
    follows that mention's words directly (link words such as "which is"
    aside); otherwise a site belongs to what comes next ("at site B, water the
    plant") and a preposition heads another complement ("discard it in the bin").
    Any other relation phrase ("left of", "next to") that does not follow its object
    directly, or is not followed by its landmark, is refused.
    """

    tokens: list[str]
    heads: list[_Draft] = field(default_factory=list)
    used: set[int] = field(default_factory=set)  # positions the grammar placed
    rel: tuple[str, str] | None = None  # (relation, its phrase) awaiting its landmark noun
    pending: dict = field(default_factory=dict)  # site / held said before the noun they describe
    pending_at: int = 0
    end: int = 0  # the token after the last head mention or its modifiers

    def adjacent(self, i: int) -> bool:
        return bool(self.heads) and all(t in LINK or t in FILLER for t in self.tokens[self.end : i])

    def step(self, i: int) -> int:
        """Read the token at ``i``; the position of the next one."""
        t = self.tokens
        if t[i] == "site" and i + 1 < len(t) and t[i + 1] in SITE_WORDS:
            return self.site(i, SITE_WORDS[t[i + 1]])
        held = _match(t, i, _HELD_TABLE)
        if held:
            return self.held(i, len(held[0]))
        noun = _match(t, i, _NOUN_LIST)
        if noun:
            return self.noun(i, *noun)
        found = _match(t, i, RELATIONS)
        if found:
            return self.relation(i, *found)
        if self.rel is not None and t[i] not in FILLER and not colour(t[i]):
            self.drop_relation(i)
        return i + 1

    def drop_relation(self, i: int) -> None:
        """A relation phrase not followed by its landmark: a preposition's other use, or refused."""
        phrase = self.rel[1]
        self.rel = None
        if phrase in PREPOSITIONS:
            return
        got = at(self.tokens, i) if i < len(self.tokens) else "the instruction ends there"
        raise CompositionError(
            f"the relation {phrase!r} after {self.heads[-1].text!r} is not followed by the "
            f"landmark it relates to ({got}); say e.g. '{phrase} the blue cup'",
            "unsupported",
        )

    def site(self, i: int, area: str) -> int:
        if self.rel is not None:
            self.drop_relation(i)
        self.used |= {i, i + 1}
        if self.adjacent(i):
            self.heads[-1].give("area", area)
            self.end = i + 2
        elif self.pending.setdefault("area", area) != area:
            raise CompositionError(
                f"two sites ({at(self.tokens, self.pending_at)} and {at(self.tokens, i)}) "
                "before one object",
                "unsupported",
            )
        else:
            self.pending_at = i
        return i + 2

    def held(self, i: int, n: int) -> int:
        if self.rel is not None:
            self.drop_relation(i)
        self.used |= set(range(i, i + n))
        j = i + n
        while j < len(self.tokens) and (self.tokens[j] in FILLER or colour(self.tokens[j])):
            j += 1
        if self.adjacent(i) and not _match(self.tokens, j, _NOUN_LIST):
            self.heads[-1].held, self.end = True, i + n
        else:
            self.pending["held"], self.pending_at = True, i
        return i + n

    def noun(self, i: int, phrase: tuple[str, ...], category: str) -> int:
        hue, spots = _adjectives(self.tokens, i)
        self.used |= spots | set(range(i, i + len(phrase)))
        m = _Draft(category, " ".join(phrase), hue, start=i, **self.pending)
        self.pending = {}
        if self.rel is not None:
            _attach(self.heads, self.heads[-1], self.rel[0], m)
        else:
            self.heads.append(m)
        self.rel, self.end = None, i + len(phrase)
        return i + len(phrase)

    def relation(self, i: int, phrase: tuple[str, ...], name: str) -> int:
        if self.rel is not None:
            self.drop_relation(i)
        text = " ".join(phrase)
        self.used |= set(range(i, i + len(phrase)))
        if self.adjacent(i):
            self.rel = (name, text)
        elif text not in PREPOSITIONS:
            raise CompositionError(
                f"the relation {text!r} does not follow the object it describes "
                f"({at(self.tokens, i)}); the grammar reads a relation right after its noun "
                f"('the bottle {text} the blue cup')",
                "unsupported",
            )
        return i + len(phrase)

    def finish(self) -> None:
        if self.rel is not None:
            self.drop_relation(len(self.tokens))
        if self.pending:
            said = "a site" if "area" in self.pending else "'held'"
            raise CompositionError(
                f"{said} ({at(self.tokens, self.pending_at)}) describes no object that follows",
                "unsupported",
            )


def _read(tokens: list[str]) -> _Reader:
    """Head mentions in order, with their colours, sites, held marks and relations."""
    reader = _Reader(tokens)
    i = 0
    while i < len(tokens):
        i = reader.step(i)
    reader.finish()
    return reader


def _landmark(m: _Draft) -> str | Query:
    attrs = m.attributes()
    return Query(m.category, attrs) if attrs else m.category


def _attach(heads: list[_Draft], head: _Draft, name: str, m: _Draft) -> None:
    """A noun after a relation phrase: a landmark of ``head``, or itself a new head."""
    if name == "in" and m.category == head.category:  # "the plant in the red pot": one thing
        for key, value in m.attributes().items():
            head.give(key, value)
        return
    goal = name == "in" and m.category in RECEPTACLES and head.category in OBJECTS
    if goal or (name == "on" and m.category not in FURNITURE):
        heads.append(m)  # "put the block into the box", "water the plant from the bottle"
        return
    head.relations.append((name, _landmark(m)))


def _merge(mentions: list[_Draft], what: str) -> Mention | None:
    """One mention per role; repeated mentions must agree ("the bottle ... the bottle")."""
    if not mentions:
        return None
    out = mentions[0]
    for m in mentions[1:]:
        for key, value in m.attributes().items():
            out.give(key, value, what)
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


def _refuse_repetition(tokens: list[str]) -> None:
    """An action verb asked for again after another action's ("water ... discard ... water");
    a verb right after "after", "once", "is" refers back ("once the plant is watered")."""
    nouns, seen, last = _noun_positions(tokens), {}, None
    for i, t in enumerate(tokens):
        action = next((a for a, words in _ACTIONS.items() if t in words), None)
        if action is None or i in nouns or (i and tokens[i - 1] in _BACK_REFERENCE):
            continue
        if action in seen and action != last:
            first = seen[action]
            raise CompositionError(
                f"{t!r} ({at(tokens, i)}) asks again for the action of {tokens[first]!r} "
                f"({at(tokens, first)}) after another; a mission plan runs each milestone once",
                "unsupported",
            )
        seen.setdefault(action, i)
        last = action


def _refuse_plural(heads: list[_Draft]) -> None:
    for m in heads:
        if m.text in PLURAL_OBJECTS:
            raise CompositionError(
                f"{m.text!r} names several objects; a mission acts on one (name it, e.g. "
                f"'the red {PLURAL_OBJECTS[m.text]}')",
                "unsupported",
            )


def _no_family(instruction: str) -> str:
    return (
        f"{instruction!r} matches no mission family (picking up alone is a local skill); "
        f"missions: {_FAMILY_HELP}"
    )


def _mentions(instruction: str, tokens: list[str]) -> list[_Draft]:
    """The head mentions, after every refusal of what the grammar cannot read."""
    refuse_unsupported(instruction, tokens)
    cue = set(tokens) & CUE_WORDS or _noun_positions(tokens)
    refuse_unknown(tokens, None if cue else _no_family(instruction))
    reader = _read(tokens)
    refuse_unplaced(tokens, reader.used)
    _refuse_plural(reader.heads)
    _refuse_repetition(tokens)
    return reader.heads


def recognise(instruction: str) -> Recognition:
    """The mission families of ``instruction`` by keyword rules (no ML), and its mentions."""
    if not isinstance(instruction, str) or not instruction.strip():
        raise CompositionError("the instruction is empty", "no_family")
    tokens = tokenise(instruction)
    heads = _mentions(instruction, tokens)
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
        raise CompositionError(_no_family(instruction), "no_family")
    return Recognition((family,), obj, recs)
