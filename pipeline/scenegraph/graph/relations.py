"""Geometric spatial relations between Scene Graph nodes (paper, Sec. VI-A/B).

The resolver of Sec. VI-B selects nodes "matching the category and all
specified relations"; the relations are computed here from the nodes'
boxes, never written by hand.  For nodes ``a`` (subject) and ``b`` (target),
with ``tol = contact_tol``:

* ``on``: ``a`` rests on top of ``b``: |bottom(a) - top(b)| <= tol and the
  centre of ``a`` lies inside the footprint of ``b`` (its oriented box in xy).
* ``in``: ``a`` is inside the receptacle ``b`` (a pot, box, bin or cup): the
  centre of ``a`` inside the footprint of ``b``, bottom(a) within
  [bottom(b) - tol, top(b)).
* ``near``: the horizontal distance from the centre of ``a`` to ``b`` is at
  most ``near``: to the centre of an object, to the footprint of furniture
  (a table's centre says little about what stands at its edge).
* ``left_of`` / ``right_of``: in a :class:`~pipeline.scenegraph.graph.model.Viewer`
  frame (x forward, y left): lateral(a) > lateral(b) + margin (resp. <).
  Stored edges use the world frame (looking along +x); the resolver
  re-evaluates them in any other frame.
* ``above`` / ``below``: bottom(a) >= top(b) - tol and the xy extents
  overlap (``below`` is the converse).
* ``same_area``: both have the same (non-None) area.

Stored edges (:func:`compute_relations`) cover every ordered pair with at
least one object (furniture-furniture pairs carry no task meaning); with a
structural prim (floor, wall), whose centre and footprint say nothing about
a position in the room, only ``on`` and ``same_area`` are evaluated.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.scenegraph.graph.model import (
    RELATIONS,
    WORLD,
    Node,
    Relation,
    RelationSettings,
    Viewer,
)

RECEPTACLES = frozenset({"plant_pot", "storage_box", "trash_bin", "cup"})
VIEW_RELATIONS = frozenset({"left_of", "right_of"})
STRUCTURE = frozenset({"floor", "wall"})  # furniture categories with only on / same_area
STRUCTURE_RELATIONS = frozenset({"on", "same_area"})


def applies(name: str, a: Node, b: Node) -> bool:
    """Whether ``name`` is evaluated for the pair (structural prims: on, same_area only)."""
    structural = any(n.kind == "furniture" and n.category in STRUCTURE for n in (a, b))
    return name in STRUCTURE_RELATIONS or not structural


def footprint_contains(b: Node, point, margin: float = 0.0) -> bool:
    """The xy of ``point`` lies inside ``b``'s oriented box footprint (grown by ``margin``)."""
    q = b.box.local(np.array([point[0], point[1], b.box.centre[2]]))
    return bool(abs(q[0]) <= b.box.half[0] + margin and abs(q[1]) <= b.box.half[1] + margin)


def footprint_distance(b: Node, point) -> float:
    """Horizontal distance from ``point`` to ``b``'s oriented footprint (0 inside)."""
    q = b.box.local(np.array([point[0], point[1], b.box.centre[2]]))
    gap = np.maximum(np.abs(q[:2]) - np.asarray(b.box.half[:2]), 0.0)
    return float(np.hypot(*gap))


def horizontal_distance(a: Node, b: Node) -> float:
    """What ``near`` thresholds: centre to centre, or centre to furniture footprint."""
    if b.kind == "furniture":
        return footprint_distance(b, a.centre)
    if a.kind == "furniture":
        return footprint_distance(a, b.centre)
    return float(math.hypot(*(a.centre[:2] - b.centre[:2])))


def _xy_overlap(a: Node, b: Node) -> bool:
    return all(min(a.upper[k], b.upper[k]) - max(a.lower[k], b.lower[k]) > 0.0 for k in range(2))


def holds(name: str, a: Node, b: Node, settings: RelationSettings, frame: Viewer = WORLD) -> bool:
    """Whether ``a name b`` holds geometrically (see the module docstring)."""
    if name not in RELATIONS:
        raise ValueError(f"unknown relation {name!r} (known: {', '.join(RELATIONS)})")
    if a.id == b.id or not applies(name, a, b):
        return False
    tol = settings.contact_tol
    if name == "on":
        return not a.held and abs(a.bottom - b.top) <= tol and footprint_contains(b, a.centre)
    if name == "in":
        return (
            b.category in RECEPTACLES
            and not a.held
            and footprint_contains(b, a.centre)
            and b.bottom - tol <= a.bottom < b.top
        )
    if name == "near":
        return horizontal_distance(a, b) <= settings.near
    if name == "left_of":
        return frame.lateral(a.centre) > frame.lateral(b.centre) + settings.lateral_margin
    if name == "right_of":
        return frame.lateral(a.centre) < frame.lateral(b.centre) - settings.lateral_margin
    if name == "above":
        return a.bottom >= b.top - tol and _xy_overlap(a, b)
    if name == "below":
        return b.bottom >= a.top - tol and _xy_overlap(a, b)
    if name == "same_area":
        return a.area is not None and a.area == b.area
    raise ValueError(f"unknown relation {name!r} (known: {', '.join(RELATIONS)})")


def compute_relations(
    nodes: tuple[Node, ...], settings: RelationSettings, frame: Viewer = WORLD
) -> tuple[Relation, ...]:
    """Every relation edge between node pairs with at least one object, in node order."""
    out = []
    for a in nodes:
        for b in nodes:
            if a.id == b.id or (a.kind == "furniture" and b.kind == "furniture"):
                continue
            out.extend(
                Relation(name, a.id, b.id)
                for name in RELATIONS
                if holds(name, a, b, settings, frame)
            )
    return tuple(out)


def support_of(a: Node, candidates: tuple[Node, ...], settings: RelationSettings) -> str | None:
    """What ``a`` rests on: the closest ``on`` contact, else the receptacle it is ``in``.

    Ties go to the first candidate; None when nothing supports it.
    """
    best, gap = None, math.inf
    for b in candidates:
        if holds("on", a, b, settings) and abs(a.bottom - b.top) < gap:
            best, gap = b.id, abs(a.bottom - b.top)
    if best is None:
        best = next((b.id for b in candidates if holds("in", a, b, settings)), None)
    return best
