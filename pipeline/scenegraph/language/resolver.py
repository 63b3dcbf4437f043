"""Deterministic resolver of relational queries Q = (c, Phi) (paper, Sec. VI-B).

"A deterministic resolver selects object nodes matching the category and all
specified relations, and execution proceeds only when the query identifies
a unique instance, i.e. |C(Q)| = 1."  :func:`resolve` returns C(Q) in graph
order; :func:`resolve_unique` returns its single member or raises
:class:`GroundingError` saying why not: the candidates when ambiguous, the
filter (attribute or relation) that eliminated the last candidates when
none is left, or the unknown category with a close-match suggestion.

A :class:`Query` names a category, attributes to match exactly (``colour``,
``area``, ``held``, ``support``, ``kind``; a colour, like a category, in any case)
and relations ``(name, target)``, where the target is an instance id, a category,
or a nested :class:`Query`; a relation holds when it holds for at least one target
node.  An unknown category raises in a relation's target as in the query itself;
an empty target says what was asked for and why nothing matched.  Categories
match exactly or by their head noun: ``block`` matches ``rect_block`` and
``fan_block``, ``bin`` matches ``trash_bin`` (spaces and hyphens read as
underscores).  World-frame relations are read from the graph's edges;
``left_of``/``right_of`` in another frame (``"start"``: the UAM's initial
pose, or any :class:`~pipeline.scenegraph.graph.model.Viewer`) are evaluated from
the nodes' geometry.  A malformed query raises :class:`QueryError`.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from pipeline import constants as C
from pipeline.scenegraph.graph.model import RELATIONS, Node, SceneGraph, Viewer
from pipeline.scenegraph.graph.relations import VIEW_RELATIONS, holds

ATTRIBUTES = {"colour": str, "area": str, "held": bool, "support": str, "kind": str}
ALIASES = {"color": "colour"}
FRAMES = ("world", "start")


class QueryError(ValueError):
    """A malformed query: wrong types, unknown relation or attribute names."""


class GroundingError(ValueError):
    """The query does not identify exactly one instance (``reason``: why; ``candidates``)."""

    def __init__(self, message: str, reason: str, candidates: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.reason = reason  # "unknown_category", "none" or "ambiguous"
        self.candidates = candidates


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, sorted(set(options)), n=2, cutoff=0.7)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


def normalise_category(text: str) -> str:
    return text.strip().lower().replace("-", "_").replace(" ", "_")


def head(category: str) -> str:
    """The head noun of a category: ``rect_block`` -> ``block``."""
    return category.rsplit("_", 1)[-1]


def category_matches(query: str, category: str) -> bool:
    return query == category or query == head(category)


@dataclass(frozen=True)
class Query:
    """Q = (category, attributes, relations) in a frame for left/right (module docstring)."""

    category: str
    attributes: Mapping[str, object] | tuple[tuple[str, object], ...] = ()
    relations: Sequence[tuple[str, str | Query]] = ()
    frame: str | Viewer = "world"

    def __post_init__(self) -> None:
        if not isinstance(self.category, str) or not self.category.strip():
            raise QueryError(f"Query.category must be a non-empty string, got {self.category!r}")
        object.__setattr__(self, "category", normalise_category(self.category))
        object.__setattr__(self, "attributes", self._check_attributes(self.attributes))
        object.__setattr__(self, "relations", self._check_relations(self.relations))
        if not (isinstance(self.frame, Viewer) or self.frame in FRAMES):
            raise QueryError(f"Query.frame must be one of {FRAMES} or a Viewer, got {self.frame!r}")

    @staticmethod
    def _check_attributes(attrs) -> tuple[tuple[str, object], ...]:
        items = attrs.items() if isinstance(attrs, Mapping) else attrs
        if isinstance(items, str) or not all(
            isinstance(kv, tuple | list) and len(kv) == 2 for kv in items
        ):
            raise QueryError(f"Query.attributes must be a mapping of name -> value, got {attrs!r}")
        out = {}
        for key, value in items:
            key = ALIASES.get(key, key)
            if key not in ATTRIBUTES:
                raise QueryError(
                    f"Query.attributes: unknown attribute {key!r}{_suggest(str(key), ATTRIBUTES)}"
                    f"; known: {', '.join(ATTRIBUTES)}"
                )
            want = ATTRIBUTES[key]
            if not isinstance(value, want) or (want is not bool and isinstance(value, bool)):
                raise QueryError(
                    f"Query.attributes[{key!r}] must be a {want.__name__}, got {value!r}"
                )
            out[key] = value.strip().lower() if key == "colour" else value
        return tuple(sorted(out.items()))

    @staticmethod
    def _check_relations(relations) -> tuple[tuple[str, str | Query], ...]:
        if isinstance(relations, str | Mapping) or not isinstance(relations, Sequence):
            raise QueryError(
                f"Query.relations must be a list of (relation, target) pairs, got {relations!r}"
            )
        out = []
        for i, rel in enumerate(relations):
            if isinstance(rel, str) or not isinstance(rel, Sequence) or len(rel) != 2:
                raise QueryError(
                    f"Query.relations[{i}] must be a (relation, target) pair, got {rel!r}"
                )
            name, target = rel
            if name not in RELATIONS:
                hint = _suggest(str(name), RELATIONS)
                raise QueryError(
                    f"Query.relations[{i}]: unknown relation {name!r}{hint}; "
                    f"known: {', '.join(RELATIONS)}"
                )
            if not (isinstance(target, Query) or (isinstance(target, str) and target.strip())):
                raise QueryError(
                    f"Query.relations[{i}]: the target must be an instance id, a category or a "
                    f"Query, got {target!r}"
                )
            out.append((name, target))
        return tuple(out)

    def describe(self) -> str:
        """A readable form, e.g. ``block[colour=red] on table, near bin``."""
        attrs = ",".join(f"{k}={v}" for k, v in self.attributes)
        text = self.category + (f"[{attrs}]" if attrs else "")
        rels = ", ".join(f"{n} {_describe_target(t)}" for n, t in self.relations)
        return f"{text} {rels}" if rels else text


def _describe_target(target: str | Query) -> str:
    return f"({target.describe()})" if isinstance(target, Query) else target


@dataclass(frozen=True)
class _Trace:
    nodes: tuple[Node, ...]
    error: GroundingError | None = None  # set when the category is unknown or absent


def _category_pool(graph: SceneGraph, q: Query) -> _Trace:
    pool = tuple(n for n in graph.nodes if category_matches(q.category, n.category))
    if pool:
        return _Trace(pool)
    present = sorted({n.category for n in graph.nodes})
    vocabulary = set(C.ASSET_CATEGORIES) | set(C.STATIC_KINDS)
    vocabulary |= {head(c) for c in vocabulary}
    if q.category in vocabulary:
        msg = f"no {q.category!r} in this scene graph (categories here: {', '.join(present)})"
        return _Trace((), GroundingError(msg, "none"))
    options = set(present) | {head(c) for c in present} | vocabulary
    msg = (
        f"unknown category {q.category!r}{_suggest(q.category, options)}; "
        f"categories in this scene graph: {', '.join(present)}"
    )
    return _Trace((), GroundingError(msg, "unknown_category"))


def _viewer(graph: SceneGraph, frame: str | Viewer) -> Viewer | None:
    if isinstance(frame, Viewer):
        return frame
    return graph.start if frame == "start" else None


def _related(graph: SceneGraph, q: Query, name: str, a: Node, b: Node) -> bool:
    viewer = _viewer(graph, q.frame)
    if name in VIEW_RELATIONS and viewer is not None:
        pair = a.kind == "object" or b.kind == "object"  # as the stored edges
        return pair and holds(name, a, b, graph.settings, viewer)
    return b.id in graph.related(name, a.id)


def _targets(graph: SceneGraph, name: str, target: str | Query) -> tuple[tuple[Node, ...], str]:
    """(target nodes, why empty): an instance id, else a category or a nested query.

    An unknown category in the target raises, naming the relation: a misspelt landmark
    is no empty result.
    """
    if isinstance(target, str) and graph.has_node(target):
        return (graph.node(target),), ""
    sub = target if isinstance(target, Query) else Query(target)
    try:
        nodes, why = _filter(graph, sub)
    except GroundingError as exc:
        if exc.reason != "unknown_category":
            return (), str(exc)
        raise GroundingError(
            f"relation ({name!r}, {_describe_target(target)!r}): {exc}", exc.reason
        ) from exc
    return nodes, "" if nodes else f"no instance matches {sub.describe()!r}: {why}"


def _filter(graph: SceneGraph, q: Query) -> tuple[tuple[Node, ...], str | None]:
    """(C(Q), the message of the filter that emptied it or None)."""
    trace = _category_pool(graph, q)
    if trace.error is not None:
        raise trace.error
    nodes, passed = trace.nodes, [f"category {q.category!r}"]
    for key, value in q.attributes:
        kept = tuple(n for n in nodes if n.attributes()[key] == value)
        if not kept:
            have = sorted({str(n.attributes()[key]) for n in nodes})
            return (), (
                f"{_ids(nodes)} match {' and '.join(passed)}, but none has {key}={value!r} "
                f"(they have {key} {', '.join(have)})"
            )
        nodes, passed = kept, [*passed, f"{key}={value!r}"]
    for name, target in q.relations:
        targets, why = _targets(graph, name, target)
        if not targets:
            return (), (
                f"{_ids(nodes)} match {' and '.join(passed)}, but relation ({name!r}, "
                f"{_describe_target(target)!r}) has no target: {why}"
            )
        kept = tuple(n for n in nodes if any(_related(graph, q, name, n, t) for t in targets))
        if not kept:
            return (), (
                f"{_ids(nodes)} match {' and '.join(passed)}, but relation ({name!r}, "
                f"{_describe_target(target)!r}) eliminated them: none is {name} any of "
                f"{_ids(targets)}"
            )
        nodes, passed = kept, [*passed, f"{name} {_describe_target(target)}"]
    return nodes, None


def _ids(nodes) -> str:
    return "[" + ", ".join(n.id for n in nodes) + "]"


def resolve(graph: SceneGraph, query: Query) -> tuple[Node, ...]:
    """C(Q): every node matching the category, attributes and relations, in graph order.

    Raises :class:`GroundingError` only for an unknown or absent category (or an
    unknown one in a relation's target); an empty result is ``()``.
    """
    if not isinstance(query, Query):
        raise QueryError(f"resolve: expected a Query, got {type(query).__name__}")
    return _filter(graph, query)[0]


def resolve_unique(graph: SceneGraph, query: Query) -> Node:
    """The single node of C(Q); :class:`GroundingError` when |C(Q)| != 1 (module docstring)."""
    if not isinstance(query, Query):
        raise QueryError(f"resolve_unique: expected a Query, got {type(query).__name__}")
    nodes, why = _filter(graph, query)
    if len(nodes) == 1:
        return nodes[0]
    if not nodes:
        raise GroundingError(f"no instance matches {query.describe()!r}: {why}", "none")
    listing = "; ".join(n.describe() for n in nodes)
    raise GroundingError(
        f"{query.describe()!r} is ambiguous: {len(nodes)} candidates match: {listing}; "
        "add an attribute or a relation that singles one out",
        "ambiguous",
        tuple(n.id for n in nodes),
    )
