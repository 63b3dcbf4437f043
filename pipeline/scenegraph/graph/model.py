"""The relational Scene Graph: Areas, free-space Polyhedra, object and furniture nodes.

Paper, Sec. VI-A: "our Scene Graph organizes object instances within an
Area-Polyhedron hierarchy and encodes their spatial relations and free-space
connectivity".  This module holds only the records (frozen dataclasses,
checked on construction, plain tuples so that equality is by value and a
JSON round trip is exact); :mod:`pipeline.scenegraph.graph.builder` computes them
from a layout and :mod:`pipeline.scenegraph.graph.codec` reads and writes them.

* :class:`Cell` - a convex free-space Polyhedron {x : A x <= b} of base-centre
  positions (clearance-eroded), with its vertices, Chebyshev centre and
  radius, volume and area.
* :class:`Portal` - adjacency of two cells (``overlap`` or shared ``face``)
  with a point inside both (the overlap's Chebyshev centre).
* :class:`Area` - a semantic region (a site, the corridor) and its members.
* :class:`Node` - an object instance or a piece of furniture (static prim):
  category, colour, pose, oriented and axis-aligned box, area, support.
* :class:`Relation` - one geometric relation edge ``subject name target``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from pipeline.planning.polytope import Polyhedron
from pipeline.scenegraph.graph.nodes import (  # re-exported: the model's node records
    GRIPPER,
    NODE_KINDS,
    WORLD,
    Box,
    Node,
    Quat,
    RelationSettings,
    Vec3,
    Viewer,
    finite_vec,
)

SCHEMA_VERSION = 1
FORMAT = "uam-scene-graph"
AREA_KINDS = ("room", "site", "corridor")
PORTAL_KINDS = ("overlap", "face")
RELATIONS = ("on", "in", "near", "left_of", "right_of", "above", "below", "same_area")
CHANGES = ("moved", "inserted", "unseen", "seen")  # what an online update does to a node

__all__ = [
    "AREA_KINDS",
    "CHANGES",
    "FORMAT",
    "GRIPPER",
    "NODE_KINDS",
    "PORTAL_KINDS",
    "RELATIONS",
    "SCHEMA_VERSION",
    "WORLD",
    "Area",
    "Box",
    "Cell",
    "GraphChange",
    "Node",
    "Portal",
    "Quat",
    "Relation",
    "RelationSettings",
    "SceneGraph",
    "Vec3",
    "Viewer",
]


@dataclass(frozen=True)
class Cell:
    """A convex free-space Polyhedron {x : A x <= b} (unit-norm rows) and its summary."""

    id: int
    area: str | None
    A: tuple[Vec3, ...]
    b: tuple[float, ...]
    vertices: tuple[Vec3, ...]
    centre: Vec3  # Chebyshev centre
    radius: float  # Chebyshev radius
    volume: float

    def __post_init__(self) -> None:
        where = f"cell {self.id}"
        object.__setattr__(self, "A", tuple(finite_vec(r, 3, f"{where} A row") for r in self.A))
        object.__setattr__(self, "b", finite_vec(self.b, len(self.A), f"{where} b"))
        object.__setattr__(
            self, "vertices", tuple(finite_vec(v, 3, f"{where} vertex") for v in self.vertices)
        )
        object.__setattr__(self, "centre", finite_vec(self.centre, 3, f"{where} centre"))
        if len(self.A) < 4 or len(self.vertices) < 4:
            raise ValueError(f"{where}: a bounded 3-D polyhedron needs >= 4 faces and vertices")
        if not (self.radius > 0 and self.volume > 0):
            raise ValueError(f"{where}: radius and volume must be positive")

    @cached_property
    def polyhedron(self) -> Polyhedron:
        """The cell as a planning :class:`Polyhedron` (for corridors)."""
        return Polyhedron(np.array(self.A), np.array(self.b), f"cell {self.id}")

    def contains(self, point, tol: float = 1e-9) -> bool:
        p = np.asarray(point, float)
        return bool(np.all(np.array(self.A) @ p <= np.array(self.b) + tol))

    def margin(self, point) -> float:
        """Distance from ``point`` to the nearest face plane (negative outside)."""
        return float(np.min(np.array(self.b) - np.array(self.A) @ np.asarray(point, float)))


@dataclass(frozen=True)
class Portal:
    """Cells ``a < b`` are adjacent; ``point`` lies in both; ``measure`` is m^3 or m^2."""

    a: int
    b: int
    kind: str
    point: Vec3
    measure: float

    def __post_init__(self) -> None:
        if not 0 <= self.a < self.b:
            raise ValueError(f"portal ({self.a}, {self.b}): need 0 <= a < b")
        if self.kind not in PORTAL_KINDS:
            raise ValueError(
                f"portal ({self.a}, {self.b}): kind {self.kind!r} not in {PORTAL_KINDS}"
            )
        object.__setattr__(self, "point", finite_vec(self.point, 3, "portal point"))
        if not self.measure > 0:
            raise ValueError(f"portal ({self.a}, {self.b}): measure must be positive")


@dataclass(frozen=True)
class Area:
    """A semantic area: its region (an axis-aligned box) and the cells and nodes in it."""

    name: str
    kind: str
    lower: Vec3
    upper: Vec3
    cells: tuple[int, ...] = ()
    nodes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in AREA_KINDS:
            raise ValueError(f"area {self.name!r}: kind {self.kind!r} not in {AREA_KINDS}")
        object.__setattr__(self, "lower", finite_vec(self.lower, 3, f"area {self.name!r} lower"))
        object.__setattr__(self, "upper", finite_vec(self.upper, 3, f"area {self.name!r} upper"))
        object.__setattr__(self, "cells", tuple(int(c) for c in self.cells))
        object.__setattr__(self, "nodes", tuple(str(n) for n in self.nodes))


@dataclass(frozen=True)
class Relation:
    """The edge ``subject name target``, e.g. ``bottle_1 on table_a``."""

    name: str
    subject: str
    target: str

    def __post_init__(self) -> None:
        if self.name not in RELATIONS:
            raise ValueError(f"relation {self.name!r} not in {RELATIONS}")
        if self.subject == self.target:
            raise ValueError(f"relation {self.name}: {self.subject!r} relates to itself")


@dataclass(frozen=True)
class GraphChange:
    """One node's change by the online update of revision ``revision`` at time ``t`` (s):
    ``moved`` to, ``inserted`` at, ``unseen`` at or ``seen`` again at ``centre``."""

    revision: int
    t: float
    node: str
    change: str
    centre: Vec3

    def __post_init__(self) -> None:
        if self.change not in CHANGES:
            raise ValueError(f"change of {self.node!r}: {self.change!r} not in {CHANGES}")
        if not (isinstance(self.revision, int) and self.revision >= 1):
            raise ValueError(f"change of {self.node!r}: revision must be >= 1, got {self.revision}")
        if not (math.isfinite(self.t) and self.t >= 0):
            raise ValueError(f"change of {self.node!r}: time must be finite and >= 0, got {self.t}")
        object.__setattr__(self, "centre", finite_vec(self.centre, 3, f"change of {self.node!r}"))


def _unique(ids: Iterable, what: str) -> None:
    seen = set()
    for i in ids:
        if i in seen:
            raise ValueError(f"scene graph: duplicate {what} {i!r}")
        seen.add(i)


@dataclass(frozen=True)
class SceneGraph:
    """The whole graph of one scene (paper, Sec. VI-A); see the module docstring."""

    seed: int
    task: str
    clearance: float  # m, the erosion radius of the cells
    coverage: float  # fraction of the eroded free space the cells cover
    lower: Vec3  # room bounds (floor top to ceiling, inside the floor's footprint)
    upper: Vec3
    start: Viewer  # the UAM's initial base position and yaw
    areas: tuple[Area, ...]
    cells: tuple[Cell, ...]
    portals: tuple[Portal, ...]
    nodes: tuple[Node, ...]
    relations: tuple[Relation, ...]
    settings: RelationSettings = field(default_factory=RelationSettings)
    version: int = SCHEMA_VERSION
    revision: int = 0  # online updates applied (:mod:`.update`); 0 as built
    changes: tuple[GraphChange, ...] = ()  # every update's node changes, oldest first

    def __post_init__(self) -> None:
        if self.version != SCHEMA_VERSION:
            raise ValueError(f"scene graph version {self.version} != {SCHEMA_VERSION}")
        _unique((a.name for a in self.areas), "area")
        _unique((n.id for n in self.nodes), "node id")
        if [c.id for c in self.cells] != list(range(len(self.cells))):
            raise ValueError("scene graph: cell ids must be 0..n-1 in order")
        names, ids = {a.name for a in self.areas}, {n.id for n in self.nodes}
        for c in self.cells:
            if c.area is not None and c.area not in names:
                raise ValueError(f"cell {c.id}: unknown area {c.area!r}")
        for p in self.portals:
            if p.b >= len(self.cells):
                raise ValueError(f"portal ({p.a}, {p.b}): no such cell")
        for n in self.nodes:
            if n.area is not None and n.area not in names:
                raise ValueError(f"node {n.id!r}: unknown area {n.area!r}")
            if n.support not in (None, GRIPPER) and n.support not in ids:
                raise ValueError(f"node {n.id!r}: unknown support {n.support!r}")
        for r in self.relations:
            for end in (r.subject, r.target):
                if end not in ids:
                    raise ValueError(f"relation {r.name} {r.subject}->{r.target}: no node {end!r}")
        for c in self.changes:
            if c.node not in ids or c.revision > self.revision:
                raise ValueError(
                    f"scene graph: change {c.change} of {c.node!r} at revision {c.revision} "
                    f"names no node or comes after the graph's revision {self.revision}"
                )

    # --- lookups -------------------------------------------------------------------
    def node(self, node_id: str) -> Node:
        try:
            return self._nodes[node_id]
        except KeyError:
            raise KeyError(f"no node {node_id!r} in the scene graph") from None

    def has_node(self, node_id: str) -> bool:
        return node_id in self._nodes

    def area(self, name: str) -> Area:
        for a in self.areas:
            if a.name == name:
                return a
        raise KeyError(f"no area {name!r} (areas: {[a.name for a in self.areas]})")

    @cached_property
    def _nodes(self) -> dict[str, Node]:
        return {n.id: n for n in self.nodes}

    @property
    def objects(self) -> tuple[Node, ...]:
        return tuple(n for n in self.nodes if n.kind == "object")

    @property
    def furniture(self) -> tuple[Node, ...]:
        return tuple(n for n in self.nodes if n.kind == "furniture")

    @cached_property
    def _edges(self) -> dict[tuple[str, str], frozenset[str]]:
        out: dict[tuple[str, str], set[str]] = {}
        for r in self.relations:
            out.setdefault((r.name, r.subject), set()).add(r.target)
        return {k: frozenset(v) for k, v in out.items()}

    def related(self, name: str, subject: str) -> frozenset[str]:
        """Targets t with the stored edge ``subject name t``."""
        if name not in RELATIONS:
            raise ValueError(f"unknown relation {name!r} (known: {RELATIONS})")
        return self._edges.get((name, subject), frozenset())

    @cached_property
    def _adjacency(self) -> tuple[tuple[int, ...], ...]:
        nbrs: list[set[int]] = [set() for _ in self.cells]
        for p in self.portals:
            nbrs[p.a].add(p.b)
            nbrs[p.b].add(p.a)
        return tuple(tuple(sorted(s)) for s in nbrs)

    def neighbours(self, cell: int) -> tuple[int, ...]:
        return self._adjacency[cell]

    def portal(self, a: int, b: int) -> Portal | None:
        lo, hi = min(a, b), max(a, b)
        return next((p for p in self.portals if (p.a, p.b) == (lo, hi)), None)

    def cells_containing(self, point, tol: float = 1e-9) -> tuple[int, ...]:
        """Ids of every cell containing ``point``."""
        return tuple(c.id for c in self.cells if c.contains(point, tol))

    def locate(self, point) -> int | None:
        """The cell containing ``point`` deepest (largest face margin), or None."""
        inside = self.cells_containing(point)
        if not inside:
            return None
        return max(inside, key=lambda i: (self.cells[i].margin(point), -i))

    def reachable(self, cell: int) -> frozenset[int]:
        """Cells connected to ``cell`` through portals (breadth-first search)."""
        seen, frontier = {cell}, [cell]
        while frontier:
            nxt = [n for c in frontier for n in self.neighbours(c) if n not in seen]
            seen.update(nxt)
            frontier = list(dict.fromkeys(nxt))
        return frozenset(seen)

    # --- persistence (pipeline.scenegraph.graph.codec) ------------------------------------
    def to_json(self) -> dict:
        from pipeline.scenegraph.graph.codec import graph_to_json  # cycle: codec imports model

        return graph_to_json(self)

    @classmethod
    def from_json(cls, data) -> SceneGraph:
        from pipeline.scenegraph.graph.codec import graph_from_json  # cycle: codec imports model

        return graph_from_json(data)

    def save(self, path) -> Path:
        from pipeline.scenegraph.graph.codec import save  # cycle: codec imports model

        return save(self, path)

    @classmethod
    def load(cls, path) -> SceneGraph:
        from pipeline.scenegraph.graph.codec import load  # cycle: codec imports model

        return load(path)
