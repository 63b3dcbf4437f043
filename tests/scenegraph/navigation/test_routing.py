"""Topology-guided routing: the doorway, feasible corridor transfers, errors, -R and -H."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.expert.sequences import start_pose
from pipeline.planning.bounds import BaseBounds
from pipeline.planning.polytope import Polyhedron, overlaps
from pipeline.scenegraph.navigation.regions import interaction_candidates
from pipeline.scenegraph.navigation.routing import (
    Route,
    RouteSettings,
    RoutingError,
    assemble_corridor,
    junction,
    plan_transfer,
    route,
    segment_hits,
    straight_route,
)

BOUNDS = BaseBounds()
# one scene per skill (the shared fixtures'), the held-object tasks at both sites
TASK_SCENES = {
    "grasp_bottle": 1,
    "grasp_rect_block": 2,
    "grasp_fan_block": 7,
    "water_plant": 0,
    "store_block": 3,
    "discard_bottle": 5,
}
CROSS = (("grasp_bottle", 1), ("water_plant", 0), ("grasp_fan_block", 7))


@pytest.fixture(scope="module")
def sets(scenes):
    """task -> (layout, graph, CandidateSet) for one scene per skill."""
    out = {}
    for task, seed in TASK_SCENES.items():
        layout, graph = scenes[(task, seed)]
        cs = interaction_candidates(
            graph, task, layout.target_id, layout.receptacle_id, uam=layout.uam
        )
        out[task] = (layout, graph, cs)
    return out


def _state(p) -> np.ndarray:
    s = np.zeros((4, 3))
    s[0] = p
    return s


def _far_start(graph, layout) -> np.ndarray:
    """The centre of the largest cell in the site the task does not use."""
    site = graph.node(layout.receptacle_id or layout.target_id).area
    other = next(a for a in graph.areas if a.kind == "site" and a.name != site)
    return np.array(max((graph.cells[i] for i in other.cells), key=lambda c: c.volume).centre)


def _partition_x(graph) -> float:
    return float(graph.node("partition_south").pos[0])


def _check_overlaps(polys, margin=0.1):
    for o in overlaps(polys):
        assert o.chebyshev_radius > margin, o.name
    for p in polys:
        assert p.chebyshev_radius > margin, p.name


@pytest.mark.parametrize("task", C.SKILLS)
def test_transfer_from_the_uam_start_to_the_chosen_handoff(sets, task):
    layout, graph, cs = sets[task]
    start = cs.attach(graph, start_pose(layout))
    r = route(graph, start, cs)
    assert r.kind == "topology" and r.handoff in cs.candidates
    polys = assemble_corridor(r)
    _check_overlaps(polys)
    t0 = time.perf_counter()
    res = plan_transfer(graph, _state(layout.uam.pos), r, BOUNDS)
    elapsed = time.perf_counter() - t0
    assert res.ok, res.feasibility.summary()
    _, (pos,) = res.trajectory.sample(0.01)
    np.testing.assert_allclose(pos[[0, -1]], [layout.uam.pos, r.handoff.pos], atol=1e-9)
    assert elapsed < 10.0


@pytest.mark.parametrize("task,seed", CROSS, ids=[t for t, _ in CROSS])
def test_a_blocked_straight_line_is_routed_through_the_doorway(sets, task, seed):
    layout, graph, cs = sets[task]
    start = _far_start(graph, layout)
    r = route(graph, start, cs)
    areas = [graph.cells[c].area for c in r.cells]
    assert "corridor" in areas, areas
    assert areas[0] != areas[-1] and {"site_a", "site_b"} <= set(areas)
    # the straight segment to the same handoff hits the partition
    hits = segment_hits(graph, start, r.handoff.pos, graph.clearance)
    assert {"partition_south", "partition_north"} & set(hits), hits
    # the flown route crosses the partition plane inside the doorway only
    res = plan_transfer(graph, _state(start), r, BOUNDS)
    assert res.ok, res.feasibility.summary()
    _, (pos,) = res.trajectory.sample(0.01)
    south, north = graph.node("partition_south"), graph.node("partition_north")
    near = np.abs(pos[:, 0] - _partition_x(graph)) < 0.1
    assert near.any()
    assert np.all(pos[near, 1] > south.upper[1]) and np.all(pos[near, 1] < north.lower[1])
    assert r.length > np.linalg.norm(r.handoff.pos - start)  # a detour, not the straight line


def test_the_search_jointly_picks_route_and_handoff(sets):
    layout, graph, cs = sets["store_block"]
    start = _far_start(graph, layout)
    best = route(graph, start, cs)
    singles = [route(graph, start, [c]).cost for c in cs.candidates[:12]]
    assert best.cost <= min(singles) + 1e-9
    # with no terminal weight the route is the shortest path to any candidate
    short = route(graph, start, cs, RouteSettings(terminal_weight=0.0))
    assert short.cost <= best.cost


def test_junctions_bridge_face_contacts_and_thin_overlaps():
    a = Polyhedron.box([0, 0, 0], [1, 1, 1], "a")
    face = Polyhedron.box([1, 0.2, 0.2], [2, 0.8, 0.8], "face")
    thin = Polyhedron.box([0.95, 0, 0], [2, 1, 1], "thin")
    deep = Polyhedron.box([0.5, 0, 0], [2, 1, 1], "deep")
    far = Polyhedron.box([1.5, 0, 0], [2, 1, 1], "far")
    assert junction(a, deep, 0.1) == ()
    assert junction(a, far, 0.1) is None
    for b in (face, thin):
        (bridge,) = junction(a, b, 0.1)
        _check_overlaps([a, bridge, b])
        pts = np.random.default_rng(0).uniform(-bridge.b[3:], bridge.b[:3], (500, 3))
        assert np.all(a.contains(pts) | b.contains(pts))  # the bridge is inside a | b


def test_unreachable_and_no_candidate_errors(sets):
    layout, graph, cs = sets["grasp_bottle"]
    start = _far_start(graph, layout)
    cut = replace(graph, portals=())  # no adjacency: every cell alone
    with pytest.raises(RoutingError, match="no candidate handoff is reachable") as e:
        route(cut, start, cs)
    assert e.value.reason == "unreachable"
    with pytest.raises(RoutingError, match="interaction region is empty") as e:
        route(graph, start, replace(cs, candidates=()))
    assert e.value.reason == "no_candidate"
    lost = [replace(c, attachment=None, problems=("no_free_space",)) for c in cs.candidates]
    with pytest.raises(RoutingError, match="joins the cell graph"):
        route(graph, start, lost)
    table = graph.node("table_a").centre
    with pytest.raises(RoutingError, match="lies in no free-space cell") as e:
        route(graph, table, cs)
    assert e.value.reason == "start_outside"
    with pytest.raises(ValueError, match="start must be a position"):
        route(graph, [0.0, 1.0], cs)


def test_minus_r_flies_straight_through_the_partition(sets):
    layout, graph, cs = sets["water_plant"]
    start = _far_start(graph, layout)
    sr = straight_route(graph, start, cs)
    assert sr.kind == "straight" and sr.blocked and sr.cells == ()
    assert {"partition_south", "partition_north"} & set(sr.hits)
    assert [p.name for p in assemble_corridor(sr)] == ["room"]
    res = plan_transfer(graph, _state(start), sr, BOUNDS)
    _, (pos,) = res.trajectory.sample(0.01)
    south = graph.node("partition_south")
    crossing = np.abs(pos[:, 0] - _partition_x(graph)) < 0.05
    assert np.any(pos[crossing, 1] < south.upper[1])  # through the wall, not the doorway
    # from the UAM's own start the straight segment stays in free space
    near = straight_route(graph, cs.attach(graph, start_pose(layout)), cs)
    assert not near.blocked and near.pieces


def test_minus_h_routes_to_the_nominal_point(sets):
    layout, graph, cs = sets["grasp_rect_block"]
    start = cs.attach(graph, start_pose(layout))
    full, nominal = route(graph, start, cs), route(graph, start, cs.nominal_only())
    assert nominal.handoff is cs.nominal
    assert full.handoff in cs.candidates and full.cost <= nominal.cost + 1e-9


def test_route_and_transfer_input_checks(sets):
    layout, graph, cs = sets["grasp_bottle"]
    r = route(graph, cs.attach(graph, start_pose(layout)), cs)
    with pytest.raises(ValueError, match="is not the route's start"):
        plan_transfer(graph, _state(np.zeros(3)), r, BOUNDS)
    with pytest.raises(ValueError, match="start_state must be"):
        plan_transfer(graph, np.zeros(3), r, BOUNDS)
    with pytest.raises(ValueError, match="kind must be"):
        replace(r, kind="teleport")
    with pytest.raises(ValueError, match=r"RouteSettings\.margin"):
        RouteSettings(margin=float("nan"))
    assert isinstance(r, Route) and r.length > 0
