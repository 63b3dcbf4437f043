"""The rule composer's vocabulary, and the words whose meaning no mission plan can carry.

:mod:`.grammar` reads an instruction (:func:`tokenise`) with these tables: the nouns of
the object, receptacle and furniture categories (:data:`NOUNS`), colours, relation and
held phrases, the mission families' cue words, and the words it reads and ignores
(:data:`FILLER`, :data:`LINK`, :data:`GLUE`).  The grammar refuses rather than guesses:

* :func:`refuse_unsupported` - what a plan cannot express, before any grammar: metric
  coordinates or distances (the check an ExecuteVLA instruction passes,
  :data:`~.plan._METRIC_TEXT`, and unit words), numbers, negation and exclusion
  ("non-yellow", "not", "other"), repetition and quantity ("twice", "again", "every",
  "all"), superlatives and ordinals, and unknown sites;
* :func:`refuse_unknown` - a word outside the vocabulary, named with a did-you-mean;
* :func:`refuse_unplaced` - a known word the grammar could not place (a colour before
  no noun, "left" outside "left of").

Each raises :class:`~.plan.CompositionError`, reason ``unsupported`` or ``unknown_word``.
"""

from __future__ import annotations

import re

from pipeline import constants as C
from pipeline.config.errors import suggest
from pipeline.scenegraph.language.plan import _METRIC_TEXT, CompositionError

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
PLURAL_OBJECTS = {"bottles": "bottle", "blocks": "block"}  # heads naming several objects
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
# prepositions that also head other complements ("discard it in the bin", "water it by
# pouring"): unattached, they are read as such; every other phrase must follow its object
# directly and be followed by its landmark
PREPOSITIONS = {"by", "at", "on", "from", "in", "inside", "into", "within", "on top of"}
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
FILLER = set(
    "the a an this that your its my empty small little big large full plastic same".split()
)
LINK = set(", that which is are stands standing lies lying sits sitting located placed".split())
LINK |= {"at", "in", "on", "from", "of", "one", "s"}  # "s": "that's", "it's"
# words read and ignored: verbs of acquiring, sequencing and politeness
GLUE = set(
    "with and then it away up pick grab grasp fetch take get bring carry lift move use using to "
    "need needs goes go fly afterwards afterward later first finally lastly please kindly can "
    "could would you now also some be been was has have there".split()
)
WATER_WORDS = {"water", "waters", "watering", "watered", "pour", "pouring", "irrigate"}
DISCARD_WORDS = {"discard", "throw", "toss", "dispose", "dump", "chuck", "recycle", "rid"}
STORE_WORDS = {"store", "stow", "pack", "put", "place", "drop", "keep", "tidy", "deposit"}
AFTER_WORDS = {"after", "once", "when", "having"}
PUNCTUATION = set(',.;:!?"')
SITE_WORDS = {"a": "site_a", "b": "site_b"}
# what no plan can express, refused by refuse_unsupported
SUPERLATIVES = set(
    "leftmost rightmost nearest closest farthest furthest largest smallest biggest tallest "
    "shortest middle".split()
)
ORDINALS = {"second", "third", "fourth", "fifth", "last"}  # "first" too, before a noun
NEGATIONS = set(
    "not no non never without except excluding but nor neither other others unlike instead "
    "isn aren don doesn didn wasn shouldn".split()
)
REPETITIONS = set(
    "twice thrice again repeat repeated repeatedly times every each all both several many "
    "more another multiple".split()
)
NUMBER_WORDS = set(
    "zero two three four five six seven eight nine ten eleven twelve dozen half".split()
)
UNITS = set(
    "m cm mm metre metres meter meters centimetre centimetres centimeter centimeters "
    "millimetre millimetres millimeter millimeters inch inches foot feet degree degrees".split()
)
CUE_WORDS = WATER_WORDS | DISCARD_WORDS | STORE_WORDS
STANDALONE = FILLER | LINK | GLUE | CUE_WORDS | AFTER_WORDS | PUNCTUATION
_PHRASES = [*NOUNS, *(p for p, _ in RELATIONS), *HELD_PHRASES, *(("site", s) for s in "ab")]
COLOURS = set(C.COLORS) | OTHER_COLOURS | set(COLOUR_ALIASES)
VOCABULARY = STANDALONE | COLOURS | {w for p in _PHRASES for w in p}


def colour(word: str) -> str | None:
    """The colour a word names (``gray`` -> ``grey``), or None."""
    word = COLOUR_ALIASES.get(word, word)
    return word if word in C.COLORS or word in OTHER_COLOURS else None


def tokenise(text: str) -> list[str]:
    """Lower-case words, numbers, and every other mark as its own token (apostrophes split)."""
    text = re.sub(r"[-_'\u2019]", " ", text.lower())
    return re.findall(r"[a-z]+|\d+(?:\.\d+)?|[^\sa-z\d]", text)


def at(tokens: list[str], i: int) -> str:
    """Where token ``i`` stands, e.g. ``word 4 in '... the block just left of ...'``."""
    lo, hi = max(0, i - 2), min(len(tokens), i + 3)
    text = " ".join(tokens[lo:hi])
    return f"word {i + 1} in '{'... ' if lo else ''}{text}{' ...' if hi < len(tokens) else ''}'"


def _unsupported(message: str) -> CompositionError:
    return CompositionError(message, "unsupported")


def refuse_unsupported(instruction: str, tokens: list[str]) -> None:
    """Raise on the first thing a mission plan cannot express (module docstring)."""
    metric = _METRIC_TEXT.search(instruction)
    if metric:
        start = metric.start()
        while start and instruction[start - 1] in "0123456789.":  # the whole number
            start -= 1
        raise _unsupported(
            f"the instruction gives metric coordinates or distances "
            f"({instruction[start : metric.end()]!r}); "
            "missions name their targets through the scene graph (category, colour, site, or "
            "a relation such as 'left of the blue cup'), never by coordinates"
        )
    for i in range(len(tokens)):
        why = _why_unsupported(tokens, i)
        if why:
            raise _unsupported(f"{why} ({at(tokens, i)})")


def _why_unsupported(tokens: list[str], i: int) -> str | None:
    word, nxt = tokens[i], (tokens[i + 1] if i + 1 < len(tokens) else "")
    if word in UNITS:
        return f"{word!r} is a unit of distance; missions name targets through the scene graph"
    if word[0].isdigit() or word in NUMBER_WORDS:
        return (
            f"{word!r} is a number: a mission plan cannot express counts, repetitions or distances"
        )
    if word in NEGATIONS:
        said = f"non-{nxt}" if word == "non" and nxt else word
        return (
            f"{said!r} is a negation or exclusion, which a scene-graph query cannot express "
            "(it matches what an object is, never what it is not); name the object by its "
            "colour, site or a relation"
        )
    if word in REPETITIONS:
        return (
            f"{word!r} asks for a repetition or for several objects, which a mission plan "
            "cannot express: it runs each milestone once, on one object"
        )
    if word in SUPERLATIVES:
        return (
            f"{word!r} is a superlative the scene graph cannot express as a query; name the "
            "object by colour, site or a relation (e.g. 'left of the blue cup')"
        )
    if word in ORDINALS or (word == "first" and (colour(nxt) or _starts_noun(tokens, i + 1))):
        return f"{word!r} is an ordinal the scene graph cannot express as a query"
    if word == "site" and nxt not in SITE_WORDS:
        return f"{('site ' + nxt).strip()!r} names no site (sites: site A, site B)"
    return None


def _starts_noun(tokens: list[str], i: int) -> bool:
    return any(tuple(tokens[i : i + len(p)]) == p for p in NOUNS)


def refuse_unknown(tokens: list[str], no_mission: str | None = None) -> None:
    """Raise naming every word outside :data:`VOCABULARY`; ``no_mission``: the message to
    give instead when the instruction holds no mission cue at all."""
    unknown = [i for i, w in enumerate(tokens) if w not in VOCABULARY]
    if not unknown:
        return
    words = ", ".join(
        f"{tokens[i]!r}{suggest(tokens[i], sorted(VOCABULARY - PUNCTUATION))} ({at(tokens, i)})"
        for i in unknown
    )
    if no_mission is not None:
        raise CompositionError(f"{no_mission}; words not understood: {words}", "no_family")
    raise CompositionError(
        f"the composer does not understand {words}; it refuses rather than guess what "
        "the instruction means",
        "unknown_word",
    )


def refuse_unplaced(tokens: list[str], used: set[int]) -> None:
    """Raise naming every known word the grammar could not place (module docstring)."""
    loose = [i for i, w in enumerate(tokens) if i not in used and w not in STANDALONE]
    if not loose:
        return
    raise CompositionError(
        "the composer cannot place " + "; ".join(_placement(tokens, i) for i in loose),
        "unknown_word",
    )


def _placement(tokens: list[str], i: int) -> str:
    word = tokens[i]
    if colour(word):
        return f"the colour {word!r} ({at(tokens, i)}): it must stand right before its noun"
    phrases = ", ".join(repr(" ".join(p)) for p in _PHRASES if word in p and len(p) > 1)
    where = f"it is read only in {phrases}" if phrases else "it does not fit the grammar here"
    return f"{word!r} ({at(tokens, i)}): {where}"
