"""The free-space decomposition: convex, obstacle-free after erosion, adjacent, connected."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from pipeline import constants as C
from pipeline.planning.polytope import Polyhedron, chebyshev_ball
from pipeline.planning.sdf import SceneGeometry
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scenegraph.graph.builder import build_scene_graph, cell_from_box, cell_from_polyhedron
from pipeline.scenegraph.navigation.freespace import (
    FreeSpaceSettings,
    base_radius,
    decompose,
    grow_box,
    obstacle_boxes,
)

SAMPLES_PER_CELL = 300


def _sample(cell, rng, n=SAMPLES_PER_CELL):
    """Points uniform in the cell (rejection from its vertices' bounding box) plus its vertices."""
    v = np.array(cell.vertices)
    pts = rng.uniform(v.min(0), v.max(0), (4 * n, 3))
    pts = pts[np.all(pts @ np.array(cell.A).T <= np.array(cell.b), axis=1)][:n]
    return np.vstack([pts, v])


def test_default_clearance_is_the_base_radius_plus_margin(scenes):
    r = base_radius(DEFAULT_PARAMS)
    assert r == pytest.approx(math.hypot(0.14, 0.14, 0.02) + 0.11)  # rotor spheres of params.py
    for _, graph in scenes.values():
        assert graph.clearance == pytest.approx(r + FreeSpaceSettings().clearance_margin)


def test_cells_are_convex_with_an_interior(scene):
    _, graph = scene
    assert 8 <= len(graph.cells) <= FreeSpaceSettings().max_cells
    for cell in graph.cells:
        A, b = np.array(cell.A), np.array(cell.b)
        np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0)
        _, radius = chebyshev_ball(A, b, f"cell {cell.id}")
        assert radius == pytest.approx(cell.radius, abs=1e-9)
        assert cell.contains(cell.centre) and cell.margin(cell.centre) == pytest.approx(radius)
        assert np.all(np.array(cell.vertices) @ A.T <= b + 1e-9)  # vertices satisfy every face
        assert ConvexHull(np.array(cell.vertices)).volume == pytest.approx(cell.volume)
        assert cell.polyhedron.chebyshev_radius == pytest.approx(radius)


def test_cells_keep_the_clearance_from_every_obstacle(scene):
    layout, graph = scene
    obstacles = SceneGeometry(obstacle_boxes(layout))  # static prims + resting assets
    rng = np.random.default_rng(0)
    lower = np.array(graph.lower) + graph.clearance
    upper = np.array(graph.upper) - graph.clearance
    for cell in graph.cells:
        pts = _sample(cell, rng)
        assert np.all(pts >= lower - 1e-9) and np.all(pts <= upper + 1e-9), f"cell {cell.id}"
        d = obstacles.signed_distance(pts)  # (P, obstacles): distance to the eroded obstacles
        worst = np.unravel_index(int(np.argmin(d)), d.shape)
        assert d[worst] - graph.clearance >= -1e-9, (
            f"cell {cell.id}: point {pts[worst[0]]} is {d[worst]:.3f} m from "
            f"{obstacles.names[worst[1]]} (< clearance {graph.clearance:.3f})"
        )


def test_held_objects_are_not_obstacles(scenes):
    layout, _ = scenes[("water_plant", 0)]
    names = [b.name for b in obstacle_boxes(layout)]
    assert layout.held_id not in names and layout.receptacle_id in names


def test_adjacency_is_symmetric_and_matches_the_geometry(scene):
    _, graph = scene
    for i, cell in enumerate(graph.cells):
        for j in graph.neighbours(i):
            assert i in graph.neighbours(j)
            portal = graph.portal(i, j)
            assert graph.cells[i].contains(portal.point) and graph.cells[j].contains(portal.point)
        for j in range(i + 1, len(graph.cells)):
            other = graph.cells[j]
            try:
                cell.polyhedron.intersect(other.polyhedron)
                overlapping = True
            except ValueError:
                overlapping = False
            if overlapping:  # every overlap with an interior is an "overlap" portal
                assert graph.portal(i, j) is not None and graph.portal(i, j).kind == "overlap"
    assert any(p.kind == "overlap" for p in graph.portals)


def test_the_start_reaches_the_target_area_and_the_other_site(scene):
    layout, graph = scene
    start = graph.locate(graph.start.pos)
    assert start is not None, f"UAM start {graph.start.pos} is in no cell"
    reach = graph.reachable(start)
    target_area = graph.node(layout.target_id).area
    assert target_area == layout.asset(layout.target_id).area
    for area in (target_area, "site_a", "corridor", "site_b"):
        cells = set(graph.area(area).cells)
        assert cells and cells & reach, f"no cell of {area} reachable from the start"
    assert reach == frozenset(range(len(graph.cells)))  # one connected free space


def test_free_space_is_connected_for_every_skill_and_seed():
    """A sweep: start located, one connected component, geometric supports and areas agree."""
    for task in C.SKILLS:
        for seed in range(8):
            layout = layout_for_seed(task, seed)
            graph = build_scene_graph(layout)
            start = graph.locate(graph.start.pos)
            assert start is not None, (task, seed)
            assert len(graph.reachable(start)) == len(graph.cells), (task, seed)
            for a in layout.assets:
                node = graph.node(a.instance_id)
                assert (node.support, node.area) == (a.support, a.area), (task, seed, a)


def test_bridging_connects_what_coverage_leaves_apart(scenes):
    layout, graph = scenes[("grasp_bottle", 7)]
    plain = decompose(layout, settings=FreeSpaceSettings(max_bridges=0))
    assert len(plain.boxes) < len(graph.cells)  # coverage alone misses the doorway
    assert any(c.area == "corridor" for c in graph.cells)


def test_coverage_of_the_exact_free_space(scenes):
    """Sampled points at least the clearance from every obstacle are mostly inside a cell."""
    layout, graph = scenes[("discard_bottle", 5)]
    rng = np.random.default_rng(1)
    lower = np.array(graph.lower) + graph.clearance
    upper = np.array(graph.upper) - graph.clearance
    pts = rng.uniform(lower, upper, (3000, 3))
    free = SceneGeometry(obstacle_boxes(layout)).signed_distance(pts).min(-1) >= graph.clearance
    inside = np.array([[c.contains(p) for c in graph.cells] for p in pts[free]]).any(1)
    assert graph.coverage >= FreeSpaceSettings().coverage
    assert inside.mean() > 0.9


def test_decomposition_is_deterministic(scenes):
    layout, graph = scenes[("grasp_fan_block", 7)]
    a, b = decompose(layout), decompose(layout)
    assert len(a.boxes) == len(b.boxes) == len(graph.cells)
    for (lo1, hi1), (lo2, hi2) in zip(a.boxes, b.boxes, strict=True):
        assert np.array_equal(lo1, lo2) and np.array_equal(hi1, hi2)


def test_locate(scenes):
    layout, graph = scenes[("grasp_bottle", 1)]
    for cell in graph.cells:
        assert graph.locate(cell.centre) is not None
        assert cell.id in graph.cells_containing(cell.centre)
    table = layout.static_prim("table_a")
    assert graph.locate(table.pose.pos) is None  # inside the (inflated) table
    assert graph.locate((100.0, 0.0, 1.0)) is None


def test_grow_box_stops_exactly_at_obstacles_and_bounds():
    lower, upper = np.zeros(3), np.array([4.0, 2.0, 1.0])
    lo, hi = grow_box((0.5, 0.5, 0.5), lower, upper, np.empty((0, 3)), np.empty((0, 3)), 0.3)
    assert np.array_equal(lo, lower) and np.array_equal(hi, upper)
    o_lo, o_hi = np.array([[2.0, -1.0, -1.0]]), np.array([[3.0, 3.0, 2.0]])  # a wall at x in [2, 3]
    lo, hi = grow_box((0.5, 0.5, 0.5), lower, upper, o_lo, o_hi, 0.3)
    assert np.array_equal(lo, lower) and np.array_equal(hi, [2.0, 2.0, 1.0])


def test_cell_from_polyhedron_matches_cell_from_box():
    lo, hi = np.array([0.0, -1.0, 0.5]), np.array([2.0, 1.0, 1.5])
    a = cell_from_box(0, lo, hi, None)
    b = cell_from_polyhedron(0, Polyhedron.box(lo, hi), None)
    assert b.volume == pytest.approx(a.volume) and b.radius == pytest.approx(a.radius)
    got = sorted(tuple(v) for v in np.round(b.vertices, 9) + 0.0)  # + 0.0: no -0.0
    np.testing.assert_allclose(got, sorted(a.vertices), atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"grid_step": 0.0}, "grid_step"),
        ({"coverage": 1.5}, "coverage"),
        ({"clearance": -0.1}, "clearance"),
        ({"max_cells": 0}, "max_cells"),
        ({"max_bridges": -1}, "max_bridges"),
    ],
)
def test_settings_are_checked(kwargs, field):
    with pytest.raises(ValueError, match=field):
        FreeSpaceSettings(**kwargs)


def test_a_clearance_too_large_for_the_room_is_refused(scenes):
    layout, _ = scenes[("grasp_bottle", 1)]
    with pytest.raises(ValueError, match="clearance"):
        decompose(layout, settings=FreeSpaceSettings(clearance=2.0))
