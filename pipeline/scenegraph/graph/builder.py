"""Build the Scene Graph of a layout or a USD stage (paper, Sec. VI-A).

``build_scene_graph`` computes everything from the geometry of a
:class:`~pipeline.scene.layout.SceneLayout`: the clearance-eroded convex
free-space cells and their portals (:mod:`pipeline.scenegraph.navigation.freespace`),
the semantic areas the partition separates (:mod:`pipeline.scenegraph.graph.areas`),
one node per static prim and per asset with its boxes, area and support,
and the relation edges (:mod:`pipeline.scenegraph.graph.relations`).  Only the
identities (ids, categories, colours, sizes) come from the layout's
attributes; supports, areas and relations are recomputed, so a graph built
from a USD stage (:func:`from_stage`) equals the one built from the layout
that wrote it.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import replace

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection

from pipeline.planning.polytope import Polyhedron
from pipeline.planning.sdf import quat_to_matrix
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scene.layout import AssetPlacement, SceneLayout, StaticPrim
from pipeline.scenegraph.graph.areas import AreaRegion, area_of, area_of_box, area_regions
from pipeline.scenegraph.graph.model import (
    GRIPPER,
    Area,
    Box,
    Cell,
    Node,
    Portal,
    RelationSettings,
    SceneGraph,
    Viewer,
)
from pipeline.scenegraph.graph.relations import compute_relations, support_of
from pipeline.scenegraph.navigation.freespace import (
    FreeSpace,
    FreeSpaceSettings,
    decompose,
    flight_bounds,
)
from pipeline.tasks import geometry as G

DEFAULT_FREESPACE = FreeSpaceSettings()
DEFAULT_RELATIONS = RelationSettings()


def build_scene_graph(
    layout: SceneLayout,
    params: UAMParams = DEFAULT_PARAMS,
    *,
    freespace: FreeSpaceSettings = DEFAULT_FREESPACE,
    relations: RelationSettings = DEFAULT_RELATIONS,
    corridor_margin: float = 0.25,
) -> SceneGraph:
    """The Scene Graph of ``layout``; ``params`` give the UAM's clearance radius."""
    fs = decompose(layout, params, freespace)
    lower, upper = flight_bounds(layout)
    regions = area_regions(layout, lower, upper, fs.clearance, corridor_margin)
    nodes = _nodes(layout, regions, relations)
    cells = tuple(
        cell_from_box(i, lo, hi, area_of(regions, 0.5 * (lo + hi)))
        for i, (lo, hi) in enumerate(fs.boxes)
    )
    areas = tuple(
        Area(
            r.name,
            r.kind,
            r.lower,
            r.upper,
            cells=tuple(c.id for c in cells if c.area == r.name),
            nodes=tuple(n.id for n in nodes if n.area == r.name),
        )
        for r in regions
    )
    return SceneGraph(
        seed=int(layout.seed),
        task=layout.task,
        clearance=fs.clearance,
        coverage=fs.coverage,
        lower=tuple(map(float, lower)),
        upper=tuple(map(float, upper)),
        start=Viewer(layout.uam.pos, layout.uam.yaw),
        areas=areas,
        cells=cells,
        portals=_portals(fs),
        nodes=nodes,
        relations=compute_relations(nodes, relations),
        settings=relations,
    )


def from_stage(path: str | os.PathLike, params: UAMParams = DEFAULT_PARAMS, **kwargs) -> SceneGraph:
    """The Scene Graph of a USD stage (a ``scene.usda`` or its folder), via ``read_stage``."""
    from pipeline.scene.stage import read_stage  # lazy: pulls in pxr

    return build_scene_graph(read_stage(path), params, **kwargs)


def _portals(fs: FreeSpace) -> tuple[Portal, ...]:
    return tuple(Portal(i, j, kind, tuple(map(float, p)), m) for i, j, kind, p, m in fs.contacts)


# --- nodes -----------------------------------------------------------------------------


def furniture_node(s: StaticPrim, regions: tuple[AreaRegion, ...]) -> Node:
    """A static prim as a node; its area is None when it spans several areas."""
    box = Box(s.pose.pos, s.pose.quat, s.half_size)
    lo, hi = box.aabb()
    return Node(
        id=s.name,
        kind="furniture",
        category=s.kind,
        colour=s.color,
        area=area_of_box(regions, lo, hi),
        support=None,
        pos=s.pose.pos,
        quat=s.pose.quat,
        box=box,
        lower=tuple(map(float, lo)),
        upper=tuple(map(float, hi)),
    )


def object_box(a: AssetPlacement) -> Box:
    """The asset's bounding box in its full pose (a held object may be tilted)."""
    ext = G.extent(a)
    mid = 0.5 * (ext.bottom + ext.top)
    centre = np.asarray(a.pose.pos) + quat_to_matrix(a.pose.quat) @ np.array([0.0, 0.0, mid])
    half = (ext.half[0], ext.half[1], 0.5 * (ext.top - ext.bottom))
    return Box(tuple(map(float, centre)), a.pose.quat, half)


def object_node(a: AssetPlacement, regions: tuple[AreaRegion, ...]) -> Node:
    """An asset as a node; its support is filled in by :func:`_nodes`."""
    box = object_box(a)
    lo, hi = box.aabb()
    held = a.support == GRIPPER
    return Node(
        id=a.instance_id,
        kind="object",
        category=a.category,
        colour=a.color,
        area=area_of(regions, box.centre),
        support=GRIPPER if held else None,
        pos=a.pose.pos,
        quat=a.pose.quat,
        box=box,
        lower=tuple(map(float, lo)),
        upper=tuple(map(float, hi)),
        held=held,
        dims=tuple(sorted(a.dims.items())),
    )


def _nodes(layout: SceneLayout, regions, settings: RelationSettings) -> tuple[Node, ...]:
    furniture = tuple(furniture_node(s, regions) for s in layout.static)
    objects = tuple(object_node(a, regions) for a in layout.assets)
    everything = furniture + objects
    objects = tuple(
        o if o.held else replace(o, support=support_of(o, everything, settings)) for o in objects
    )
    return furniture + objects


# --- cells -----------------------------------------------------------------------------


def cell_from_box(cell_id: int, lo, hi, area: str | None) -> Cell:
    """An axis-aligned box lo <= x <= hi as a cell (exact corners, centre and volume)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    eye = np.eye(3)
    corners = tuple(
        tuple(float(v) for v in np.where(np.array(s) > 0, hi, lo))
        for s in itertools.product((0, 1), repeat=3)
    )
    return Cell(
        id=cell_id,
        area=area,
        A=tuple(tuple(map(float, r)) for r in np.vstack([eye, -eye])),
        b=tuple(map(float, np.concatenate([hi, -lo]))),
        vertices=corners,
        centre=tuple(map(float, 0.5 * (lo + hi))),
        radius=float(0.5 * np.min(hi - lo)),
        volume=float(np.prod(hi - lo)),
    )


def cell_from_polyhedron(cell_id: int, poly: Polyhedron, area: str | None) -> Cell:
    """Any bounded 3-D :class:`Polyhedron` as a cell (vertices by halfspace intersection)."""
    centre = poly.chebyshev_center
    hs = HalfspaceIntersection(np.hstack([poly.A, -poly.b[:, None]]), centre)
    hull = ConvexHull(hs.intersections)
    vertices = hs.intersections[hull.vertices]
    return Cell(
        id=cell_id,
        area=area,
        A=tuple(tuple(map(float, r)) for r in poly.A),
        b=tuple(map(float, poly.b)),
        vertices=tuple(tuple(map(float, v)) for v in vertices),
        centre=tuple(map(float, centre)),
        radius=poly.chebyshev_radius,
        volume=float(hull.volume),
    )
