"""How a handoff joins the free-space cells: its approach box and links (paper, Sec. VI-B).

The cells keep 0.36 m around the *base*, so a hover just above a table lies in none.  A
handoff links to the cells containing it and through its *approach box* (:func:`attach`):
the box of base positions grown from it (:func:`~.freespace.grow_box`) in C-space boxes
(:class:`HandoffScene`: each obstacle's AABB, a round asset's disk as a stack of thin
slabs, grown by sphere radius + margin and shifted by the sphere's offset at the
handoff's yaw and joints), so the whole body, frozen at the handoff, keeps every margin
anywhere in it.  It links to a cell where their overlap's inscribed radius exceeds
``attach_radius``; the result is an :class:`Attachment`.  The candidate set that uses
it is :mod:`.regions`'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.planning.collision import sphere_centers
from pipeline.planning.ik import RestPose
from pipeline.planning.polytope import Polyhedron
from pipeline.robot.params import UAMParams
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.navigation.freespace import grow_box

if TYPE_CHECKING:  # annotations only: regions imports this module
    from pipeline.scenegraph.navigation.regions import RegionSettings


@dataclass(frozen=True, eq=False)
class Attachment:
    """How a base position joins the cell graph: its approach ``box`` (None: none grown)
    and ``links`` (cell id, entry point, inscribed radius, via the box?).  A direct link
    (the position inside the cell) has the position as its entry point."""

    pos: np.ndarray
    box: Polyhedron | None
    links: tuple[tuple[int, np.ndarray, float, bool], ...]
    certified: bool  # whole-body clear in the box (False: an unfiltered -H nominal)

    def __post_init__(self) -> None:
        if self.box is None and any(via for *_, via in self.links):
            raise ValueError("Attachment: a link through the approach box needs a box")

    @property
    def cells(self) -> tuple[int, ...]:
        return tuple(dict.fromkeys(c for c, *_ in self.links))


@dataclass(frozen=True, eq=False)
class HandoffScene:
    """The obstacle groups a handoff keeps its margins from, on the sphere model ``params``;
    ``round`` names the round assets (cylinders: their C-space cover is a stack of slabs)."""

    groups: tuple
    params: UAMParams
    round: frozenset[str] = frozenset()
    slab: float = 0.01  # m, width of the slabs covering a round obstacle's C-space disk

    def cspace(self, yaw: float, theta) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) boxes of the base positions at which some sphere comes within its
        group's margin of an obstacle, the body level at ``yaw`` with joints ``theta``: each
        box's AABB grown by radius + margin and shifted by the sphere offset (a round
        asset's disk by slabs), so outside them all every margin is kept."""
        off = sphere_centers(
            self.params, np.zeros(3), np.zeros(3), float(yaw), np.asarray(theta, float)
        )
        radii = np.array([s.radius for s in self.params.collision_spheres])
        los, his = [np.zeros((0, 3))], [np.zeros((0, 3))]
        for g in self.groups:
            if g.scene.planes:
                raise ValueError(f"group {g.name!r}: planes have no AABB")
            idx = np.array(g.spheres)
            grow = radii[idx] + g.margin  # (S,)
            for b in g.scene.boxes:
                lo, hi = self._cover(b, grow)  # (S, K, 3) each
                los.append((lo - off[idx][:, None]).reshape(-1, 3))
                his.append((hi - off[idx][:, None]).reshape(-1, 3))
        return np.vstack(los), np.vstack(his)

    def _cover(self, b, grow: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S, K, 3) lo and hi of K boxes per sphere covering ``b`` grown by ``grow`` (S,)."""
        h, g = b.half_extents, grow[:, None, None]
        upright = abs(b.rotation[2, 2] - 1.0) < 1e-9
        if b.name not in self.round or not upright or abs(h[0] - h[1]) > 1e-9:
            half = np.abs(b.rotation) @ h
            return b.center - half - g, b.center + half + g
        rad = h[0] + grow  # (S,) C-space disk radius: cylinder + sphere + margin
        k = max(1, math.ceil(2 * float(rad.max()) / self.slab))
        edges = rad[:, None] * np.linspace(-1.0, 1.0, k + 1)  # (S, k + 1)
        a, c = edges[:, :-1], edges[:, 1:]
        near = np.where((a < 0) & (c > 0), 0.0, np.minimum(np.abs(a), np.abs(c)))
        yh = np.sqrt(np.maximum(rad[:, None] ** 2 - near**2, 0.0))
        z = np.broadcast_to(grow[:, None], a.shape)
        lo = np.stack([a, -yh, -h[2] - z], -1) + b.center
        hi = np.stack([c, yh, h[2] + z], -1) + b.center
        return lo, hi


def box_bounds(poly: Polyhedron) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) of an axis-aligned box polyhedron (rows +-e_k), else None."""
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    for a, b in zip(poly.A, poly.b, strict=True):
        k = int(np.argmax(np.abs(a)))
        if abs(abs(a[k]) - 1.0) > 1e-9:
            return None
        if a[k] > 0:
            hi[k] = min(hi[k], b)
        else:
            lo[k] = max(lo[k], -b)
    return (lo, hi) if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) else None


_BOX_A = (
    (1.0, 0.0, 0.0),
    (0.0, 1.0, 0.0),
    (0.0, 0.0, 1.0),
    (-1.0, 0.0, 0.0),
    (0.0, -1.0, 0.0),
    (0.0, 0.0, -1.0),
)


def cell_boxes(graph: SceneGraph) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids, lo, hi) of the graph's axis-aligned box cells (the builder's kind)."""
    cells = [c for c in graph.cells if c.A == _BOX_A]
    b = np.array([c.b for c in cells]).reshape(-1, 6)
    return np.array([c.id for c in cells], int), -b[:, 3:], b[:, :3]


def _links(graph: SceneGraph, lo, hi, min_radius: float):
    """Links (cell, centre, radius, True) of the box [lo, hi] to the cells it overlaps."""
    ids, c_lo, c_hi = cell_boxes(graph)
    i_lo, i_hi = np.maximum(lo, c_lo), np.minimum(hi, c_hi)
    r = 0.5 * np.min(i_hi - i_lo, axis=1)
    return tuple(
        (int(ids[k]), 0.5 * (i_lo[k] + i_hi[k]), float(r[k]), True)
        for k in np.flatnonzero(r > min_radius)
    )


def attach(
    graph: SceneGraph,
    scene: HandoffScene,
    pose: RestPose,
    settings: RegionSettings,
    allow_contact: bool = False,
) -> Attachment:
    """The approach box of ``pose`` and its links to the cells (module doc).

    The box is grown only from a pose outside every C-space box (certified);
    with ``allow_contact`` (the -H nominal) the boxes containing it are
    ignored.  The cells containing the position link directly as well.
    """
    p = np.asarray(pose.pos, float)
    lo, hi = scene.cspace(pose.yaw, pose.theta)
    inside = np.all((lo < p) & (p < hi), axis=1)
    certified = not inside.any()
    box, links = None, ()
    if certified or allow_contact:
        lower = np.maximum(np.array(graph.lower), p - settings.approach_reach)
        upper = np.minimum(np.array(graph.upper), p + settings.approach_reach)
        near = ~inside & np.all((lo < upper) & (hi > lower), axis=1)
        blo, bhi = grow_box(p, lower, upper, lo[near], hi[near], settings.approach_step)
        links = _links(graph, blo, bhi, settings.attach_radius)
        box = Polyhedron.box(blo, bhi, "approach box") if links else None
    return Attachment(p.copy(), box, direct_links(graph, p) + links, certified)


def direct_links(graph: SceneGraph, pos) -> tuple[tuple[int, np.ndarray, float, bool], ...]:
    """The links of a position to the cells containing it (its own entry point)."""
    p = np.asarray(pos, float)
    return tuple((c, p.copy(), graph.cells[c].margin(p), False) for c in graph.cells_containing(p))
