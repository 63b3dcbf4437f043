"""Online Scene Graph update from the robot's own observations (beyond the paper, Sec. VIII).

The paper builds the graph offline and never updates it.  :func:`update_graph` takes
what the cameras saw (object estimates: an instance id, its category, a world-frame
centre and half extents at a time; :class:`pipeline.perception.estimate.ObjectEstimate`
has them) and returns the next revision of the graph:

* an object whose estimate lies more than ``move_threshold`` from its node's centre
  **moves** there (pose and boxes translated; its orientation and size stay the graph's,
  which come from the asset, while a view sees only part of its surface);
* an instance seen for the first time is **inserted** (a level box of the estimated
  extent, colour ``unknown``);
* an object the caller expected in view (``expected``: its centre inside a camera's
  frustum and not behind a nearer surface) without an estimate is marked **unseen**; an
  unseen one seen again is **seen**.

Only what depends on a changed node is derived again: its area (the graph's area boxes,
the corridor first, as the builder assigns them), its support, the areas' member lists
and the relation edges with the node at either end; every other edge is kept as it was
(:func:`refresh_relations`, equal to a full :func:`~.relations.compute_relations` by
test).  Free-space cells, portals and furniture are not touched, and the interaction
regions are derived from the current graph whenever a skill needs them, so a moved
target gets new ones.  Each update that changes something bumps ``revision`` and records
every change with its time (:class:`~.model.GraphChange`); the JSON keeps both.  A held
object is left alone (the gripper carries it).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from pipeline.scenegraph.graph.areas import AreaRegion, area_of
from pipeline.scenegraph.graph.model import (
    RELATIONS,
    Area,
    Box,
    GraphChange,
    Node,
    Relation,
    SceneGraph,
)
from pipeline.scenegraph.graph.relations import holds, support_of

UNKNOWN_COLOUR = "unknown"


class Observed(Protocol):
    """What the update reads of an estimate (``ObjectEstimate`` has it)."""

    instance: str
    category: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass(frozen=True)
class UpdateSettings:
    """``move_threshold`` (m): how far an estimate must lie from a node's centre to move it
    (above the estimates' error, below what changes a handoff)."""

    move_threshold: float = 0.04

    def __post_init__(self) -> None:
        if not (math.isfinite(self.move_threshold) and self.move_threshold > 0):
            raise ValueError(
                f"UpdateSettings.move_threshold must be positive, got {self.move_threshold!r}"
            )


def update_graph(
    graph: SceneGraph,
    estimates: Sequence[Observed],
    *,
    t: float,
    expected: Collection[str] = (),
    settings: UpdateSettings = UpdateSettings(),
) -> SceneGraph:
    """The graph after the observation at time ``t`` (module doc); ``graph`` itself when
    nothing changed."""
    revision = graph.revision + 1
    nodes = {n.id: n for n in graph.nodes}
    changes: list[GraphChange] = []

    def note(node: Node, change: str) -> None:
        nodes[node.id] = node
        changes.append(GraphChange(revision, t, node.id, change, node.box.centre))

    seen = set()
    for e in estimates:
        seen.add(e.instance)
        old = nodes.get(e.instance)
        if old is None:
            note(_inserted(e), "inserted")
        elif old.kind == "object" and not old.held:
            shift = np.asarray(e.centre, float) - old.centre
            if float(np.linalg.norm(shift)) > settings.move_threshold:
                note(replace(_moved(old, shift), unseen=False), "moved")
            elif old.unseen:
                note(replace(old, unseen=False), "seen")
    for node_id in expected:
        node = nodes.get(node_id)
        if node is not None and node_id not in seen and not node.unseen and not node.held:
            note(replace(node, unseen=True), "unseen")
    if not changes:
        return graph
    placed = {c.node for c in changes if c.change in ("moved", "inserted")}
    ordered = _placed(graph, [nodes[n.id] for n in graph.nodes] + _new(graph, nodes), placed)
    return replace(
        graph,
        nodes=ordered,
        areas=_members(graph.areas, ordered),
        relations=refresh_relations(graph, ordered, placed),
        revision=revision,
        changes=graph.changes + tuple(changes),
    )


def _moved(node: Node, shift: np.ndarray) -> Node:
    def add(v) -> tuple[float, ...]:
        return tuple(float(x) for x in np.asarray(v, float) + shift)

    box = Box(add(node.box.centre), node.box.quat, node.box.half)
    return replace(node, pos=add(node.pos), box=box, lower=add(node.lower), upper=add(node.upper))


def _inserted(e: Observed) -> Node:
    centre = tuple(float(x) for x in e.centre)
    box = Box(centre, (1.0, 0.0, 0.0, 0.0), tuple(float(h) for h in e.half))
    lo, hi = box.aabb()
    return Node(
        id=e.instance,
        kind="object",
        category=e.category,
        colour=UNKNOWN_COLOUR,
        area=None,
        support=None,
        pos=centre,
        quat=box.quat,
        box=box,
        lower=tuple(map(float, lo)),
        upper=tuple(map(float, hi)),
    )


def _new(graph: SceneGraph, nodes: dict[str, Node]) -> list[Node]:
    return [n for k, n in nodes.items() if not graph.has_node(k)]


def _placed(graph: SceneGraph, nodes: list[Node], placed: set[str]) -> tuple[Node, ...]:
    """``nodes`` with the area and support of every placed (moved or inserted) one derived."""
    regions = tuple(AreaRegion(a.name, a.kind, a.lower, a.upper) for a in graph.areas)
    out = [replace(n, area=area_of(regions, n.centre)) if n.id in placed else n for n in nodes]
    everything = tuple(out)
    return tuple(
        replace(n, support=support_of(n, everything, graph.settings)) if n.id in placed else n
        for n in out
    )


def _members(areas: Iterable[Area], nodes: tuple[Node, ...]) -> tuple[Area, ...]:
    return tuple(replace(a, nodes=tuple(n.id for n in nodes if n.area == a.name)) for a in areas)


def refresh_relations(
    graph: SceneGraph, nodes: tuple[Node, ...], changed: Collection[str]
) -> tuple[Relation, ...]:
    """The edges of ``nodes``: those between unchanged nodes kept from ``graph``, those with
    a ``changed`` node at either end evaluated again; in ``compute_relations``' order."""
    kept: dict[tuple[str, str], list[Relation]] = {}
    for r in graph.relations:
        kept.setdefault((r.subject, r.target), []).append(r)
    out = []
    for a in nodes:
        for b in nodes:
            if a.id == b.id or (a.kind == "furniture" and b.kind == "furniture"):
                continue
            if a.id in changed or b.id in changed:
                out += [
                    Relation(k, a.id, b.id) for k in RELATIONS if holds(k, a, b, graph.settings)
                ]
            else:
                out += kept.get((a.id, b.id), [])
    return tuple(out)
