"""Where an object should be seen, and the graph update that follows an observation."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.perception.expect import expected_in_view
from pipeline.perception.truth import true_box
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.graph.update import update_graph
from tests.perception.scenes import Scene


def _belief(scene: Scene, iid: str) -> dict:
    centre, half = true_box(scene.model, scene.data, scene.compiled.body_ids[iid])
    return {iid: (centre, float(np.linalg.norm(half)))}


def test_an_object_in_view_is_expected_and_one_taken_away_still_is(fresh):
    iid = fresh.layout.target_id
    belief = _belief(fresh, iid)
    views = fresh.renderer.views(fresh.data).values()
    assert expected_in_view(views, belief) == {iid}
    base = fresh.data.xpos[fresh.model.body("uam_base").id]
    fresh.move(iid, base + np.array([0.0, 0.0, 0.6]))  # gone from its table: above the robot
    assert expected_in_view(fresh.renderer.views(fresh.data).values(), belief) == {iid}
    assert iid not in fresh.observe(5)


def test_an_object_behind_the_partition_is_not_expected(roomy):
    wall = roomy.layout.static_prim("partition_south")
    x_wall, y = wall.pose.pos[0], wall.pose.pos[1]
    roomy.place_uam((x_wall - 2.0, y, 1.3), yaw=0.0)
    hidden = {"x": ((x_wall + 1.0, y, 0.1), 0.1)}
    in_front = {"y": ((x_wall - 0.7, y, 0.1), 0.1)}
    views = list(roomy.renderer.views(roomy.data).values())
    assert expected_in_view(views, hidden | in_front) == {"y"}
    assert expected_in_view(views, {"z": ((x_wall - 2.0, y, 1.3), 0.05)}) == set()  # at the lens


def test_an_observation_moves_the_graphs_node_and_marks_the_missing_one(fresh):
    graph = build_scene_graph(fresh.layout)
    believed = {n.id: (n.centre, float(np.linalg.norm(n.box.half))) for n in graph.objects}
    iid = fresh.layout.target_id
    in_view = expected_in_view(fresh.renderer.views(fresh.data).values(), believed)
    others = sorted(in_view - {iid} - {n.id for n in graph.objects if n.held})
    assert iid in in_view and others, in_view
    asset = fresh.layout.asset(iid)
    fresh.move(iid, np.asarray(asset.pose.pos) + np.array([0.1, 0.08, 0.0]), asset.pose.quat)
    base = fresh.data.xpos[fresh.model.body("uam_base").id]
    fresh.move(others[0], base + np.array([0.0, 0.0, 0.6]))  # out of both views
    views = fresh.renderer.views(fresh.data)
    expected = expected_in_view(views.values(), believed)
    ests = fresh.observe(6)
    out = update_graph(graph, list(ests.values()), t=2.0, expected=expected)
    changes = {c.node: c.change for c in out.changes}
    assert changes[iid] == "moved" and changes[others[0]] == "unseen", changes
    assert out.node(others[0]).unseen and not out.node(iid).unseen
    moved = np.asarray(out.node(iid).centre) - graph.node(iid).centre
    np.testing.assert_allclose(moved[:2], [0.1, 0.08], atol=0.02)
    assert set(changes) == {iid, others[0]}, changes  # nothing else moved or missed


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="margin"):
        expected_in_view([], {"a": ((0, 0, 0), 0.1)}, margin=-1.0)
    with pytest.raises(ValueError, match="finite"):
        expected_in_view([], {"a": ((np.nan, 0, 0), 0.1)})
