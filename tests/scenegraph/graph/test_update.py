"""The online update: moved, inserted, unseen and seen nodes, against full rebuilds."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from pipeline.scene.layout import Pose
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.graph.model import GraphChange, SceneGraph
from pipeline.scenegraph.graph.relations import compute_relations
from pipeline.scenegraph.graph.update import UpdateSettings, refresh_relations, update_graph


@dataclass(frozen=True)
class Seen:  # an estimate as the update reads it (perception's ObjectEstimate has more)
    instance: str
    category: str
    centre: tuple[float, float, float]
    half: tuple[float, float, float]


def _seen(node, shift=(0.0, 0.0, 0.0)) -> Seen:
    return Seen(node.id, node.category, tuple(node.centre + np.asarray(shift)), node.box.half)


def _moved_layout(layout, instance: str, shift) -> object:
    assets = tuple(
        replace(a, pose=Pose(tuple(np.asarray(a.pose.pos) + shift), a.pose.quat))
        if a.instance_id == instance
        else a
        for a in layout.assets
    )
    return replace(layout, assets=assets)


def _free_object(layout, graph):
    """An object not held, and a shift along its support's top that keeps it there."""
    node = next(n for n in graph.objects if not n.held and n.support not in (None, "gripper"))
    return node, np.array([0.06, -0.05, 0.0])


def test_a_moved_object_gives_the_graph_a_full_rebuild_gives(scene):
    layout, graph = scene
    node, shift = _free_object(layout, graph)
    truth = build_scene_graph(_moved_layout(layout, node.id, shift))
    moved = truth.node(node.id)
    out = update_graph(graph, [_seen(node, shift)], t=1.5)
    assert out.revision == 1 and [(c.node, c.change, c.t) for c in out.changes] == [
        (node.id, "moved", 1.5)
    ]
    got = out.node(node.id)
    np.testing.assert_allclose(got.centre, moved.centre, atol=1e-9)
    np.testing.assert_allclose(got.lower, moved.lower, atol=1e-9)
    assert (got.area, got.support) == (moved.area, moved.support)
    assert out.relations == truth.relations
    assert [a.nodes for a in out.areas] == [a.nodes for a in truth.areas]
    assert out.cells is graph.cells and out.portals is graph.portals


def test_an_estimate_within_the_threshold_changes_nothing(scene):
    layout, graph = scene
    node, _ = _free_object(layout, graph)
    near = _seen(node, (0.02, 0.0, 0.0))
    assert update_graph(graph, [near], t=0.5) is graph
    assert update_graph(graph, [near], t=0.5, settings=UpdateSettings(0.01)).revision == 1


def test_refreshed_relations_equal_a_full_recompute(scenes):
    layout, graph = scenes[("store_block", 3)]
    node, _ = _free_object(layout, graph)
    out = update_graph(graph, [_seen(node, (0.4, 0.3, 0.0))], t=2.0)
    assert out.relations == compute_relations(out.nodes, out.settings)
    assert refresh_relations(graph, graph.nodes, ()) == graph.relations


def test_first_seen_instances_are_inserted_and_related(scenes):
    _, graph = scenes[("grasp_rect_block", 2)]
    table = next(n for n in graph.furniture if n.category == "table")
    half = (0.03, 0.03, 0.04)
    centre = (*table.centre[:2], table.top + half[2])
    out = update_graph(graph, [Seen("cup_new", "cup", centre, half)], t=3.0)
    new = out.node("cup_new")
    assert (new.kind, new.category, new.support, new.area) == (
        "object",
        "cup",
        table.id,
        table.area,
    )
    on = [r for r in out.relations if r.subject == "cup_new" and r.name == "on"]
    assert [r.target for r in on] == [table.id]
    assert "cup_new" in out.area(table.area).nodes
    assert out.relations == compute_relations(out.nodes, out.settings)


def test_expected_but_not_seen_is_marked_unseen_then_seen_again(scenes):
    layout, graph = scenes[("grasp_bottle", 1)]
    node, _ = _free_object(layout, graph)
    gone = update_graph(graph, [], t=1.0, expected=[node.id])
    assert gone.node(node.id).unseen and gone.changes[-1].change == "unseen"
    assert update_graph(gone, [], t=2.0, expected=[node.id]) is gone  # marked once
    back = update_graph(gone, [_seen(node)], t=3.0)
    assert not back.node(node.id).unseen
    assert [(c.revision, c.change) for c in back.changes] == [(1, "unseen"), (2, "seen")]
    assert update_graph(graph, [], t=1.0) is graph  # not expected in view: nothing to say


def test_a_held_object_is_left_to_the_gripper(scenes):
    _, graph = scenes[("water_plant", 0)]
    held = next(n for n in graph.objects if n.held)
    assert update_graph(graph, [_seen(held, (0.3, 0.0, 0.0))], t=1.0, expected=[held.id]) is graph


def test_an_updated_graph_round_trips_through_json_with_its_changes(scenes):
    layout, graph = scenes[("discard_bottle", 5)]
    node, shift = _free_object(layout, graph)
    out = update_graph(graph, [_seen(node, shift)], t=0.25, expected=[])
    out = update_graph(out, [], t=0.5, expected=[node.id])
    data = out.to_json()
    assert data["revision"] == 2 and [c["change"] for c in data["changes"]] == ["moved", "unseen"]
    assert SceneGraph.from_json(data) == out
    assert "revision" not in graph.to_json()  # a graph as built keeps the old format's bytes
    assert all("unseen" not in n for n in graph.to_json()["nodes"])


def test_bad_settings_and_changes_are_refused():
    with pytest.raises(ValueError, match="move_threshold must be positive"):
        UpdateSettings(0.0)
    with pytest.raises(ValueError, match="not in"):
        GraphChange(1, 0.0, "x", "vanished", (0.0, 0.0, 0.0))
