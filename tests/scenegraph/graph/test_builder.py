"""Nodes, areas and relations of built graphs, checked against the layout's geometry."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline.scene.geometry import quat_yaw, to_local_2d
from pipeline.scene.layout import Pose
from pipeline.scenegraph.graph.builder import build_scene_graph, from_stage
from pipeline.scenegraph.graph.model import WORLD
from pipeline.scenegraph.graph.relations import holds
from pipeline.tasks import geometry as G
from pipeline.tasks.geometry import view_frame_xy

TOL = 1e-6


def _top(layout, name: str) -> tuple[float, tuple, tuple, float]:
    """(top z, centre xy, half xy, yaw) of a static prim or an upright asset."""
    try:
        s = layout.static_prim(name)
        return (
            s.pose.pos[2] + s.half_size[2],
            s.pose.pos[:2],
            s.half_size[:2],
            quat_yaw(s.pose.quat),
        )
    except KeyError:
        a = layout.asset(name)
        ext = G.extent(a)
        return G.top_z(a), a.pose.pos[:2], ext.half[:2], quat_yaw(a.pose.quat)


def test_nodes_mirror_the_layout(scene):
    layout, graph = scene
    assert {n.id for n in graph.furniture} == {s.name for s in layout.static}
    assert [n.id for n in graph.objects] == [a.instance_id for a in layout.assets]
    for a in layout.assets:
        node = graph.node(a.instance_id)
        assert (node.category, node.colour, node.held) == (
            a.category,
            a.color,
            a.support == "gripper",
        )
        assert node.support == a.support  # recomputed from the geometry
        assert node.area == a.area  # recomputed from the partition
        assert np.all(np.array(node.lower) <= node.centre) and np.all(node.centre <= node.upper)
    assert graph.node("table_a").area == "site_a" and graph.node("table_b").area == "site_b"
    assert graph.node("wall_north").area is None  # spans every area


def test_areas_partition_cells_and_nodes(scene):
    _, graph = scene
    assert [a.name for a in graph.areas] == ["site_a", "corridor", "site_b"]
    cells = [c for a in graph.areas for c in a.cells]
    assert sorted(cells) == list(range(len(graph.cells)))  # every cell in exactly one area
    for area in graph.areas:
        for c in area.cells:
            assert graph.cells[c].area == area.name
        for n in area.nodes:
            assert graph.node(n).area == area.name
    corridor = graph.area("corridor")
    partition = graph.node("partition_south")
    assert corridor.lower[0] < partition.lower[0] < partition.upper[0] < corridor.upper[0]


def test_on_edges_match_the_geometry(scene):
    layout, graph = scene
    on = [r for r in graph.relations if r.name == "on"]
    assert {(r.subject, r.target) for r in on} == {
        (a.instance_id, a.support) for a in layout.assets if a.support != "gripper"
    }
    for r in on:
        asset = layout.asset(r.subject)
        top, centre, half, yaw = _top(layout, r.target)
        assert abs(G.bottom_z(asset) - top) <= graph.settings.contact_tol
        local = to_local_2d(asset.pose.pos[:2], centre, yaw)
        assert abs(local[0]) <= half[0] + TOL and abs(local[1]) <= half[1] + TOL


def test_near_left_right_and_above_match_the_geometry(scene):
    layout, graph = scene
    resting = [a for a in layout.assets if a.support != "gripper"]
    s = graph.settings
    for a in resting:
        for b in resting:
            if a is b:
                continue
            d = math.dist(a.pose.pos[:2], b.pose.pos[:2])
            edge = b.instance_id in graph.related("near", a.instance_id)
            assert edge == (d <= s.near)
            dy = a.pose.pos[1] - b.pose.pos[1]  # the world frame looks along +x: +y is left
            assert (b.instance_id in graph.related("left_of", a.instance_id)) == (
                dy > s.lateral_margin
            )
            assert (b.instance_id in graph.related("right_of", a.instance_id)) == (
                dy < -s.lateral_margin
            )
        if a.support != "floor":  # the floor takes part in "on" and "same_area" only
            assert a.support in graph.related("above", a.instance_id)
            assert a.instance_id in graph.related("below", a.support)


def test_left_of_in_the_start_frame_agrees_with_the_referring_frame(scene):
    layout, graph = scene
    resting = [a for a in layout.assets if a.support != "gripper"]
    y = view_frame_xy(layout, [a.pose.pos for a in resting])[:, 1]
    for i, a in enumerate(resting):
        for j, b in enumerate(resting):
            got = holds(
                "left_of",
                graph.node(a.instance_id),
                graph.node(b.instance_id),
                graph.settings,
                graph.start,
            )
            assert got == (y[i] > y[j] + graph.settings.lateral_margin)


def test_same_area_and_structural_prims(scene):
    layout, graph = scene
    target = layout.target_id
    assert graph.node(target).area in ("site_a", "site_b")
    same = graph.related("same_area", target)
    assert {n.id for n in graph.nodes if n.area == graph.node(target).area} - {target} == same
    for r in graph.relations:  # floor and walls take part in on / same_area only
        ends = (graph.node(r.subject), graph.node(r.target))
        if any(n.category in ("floor", "wall") for n in ends):
            assert r.name in ("on", "same_area")
        assert not all(n.kind == "furniture" for n in ends)


def test_in_and_stacking_are_computed(scenes):
    layout, _ = scenes[("store_block", 3)]
    box, block = layout.asset("storage_box_0"), layout.asset(layout.held_id)
    inside = Pose(
        (box.pose.pos[0], box.pose.pos[1], G.bottom_z(box) + 0.012 + G.extent(block).half[2]),
        box.pose.quat,
    )
    cup_ext = G.extent(replace(block, category="cup", dims={}))
    on_top = Pose((box.pose.pos[0] + 0.05, box.pose.pos[1], G.top_z(box) - cup_ext.bottom))
    cup = replace(
        block, instance_id="cup_9", category="cup", color="white", dims={}, pose=on_top, support="x"
    )
    moved = replace(block, pose=inside, support="table_a")  # the layout's support is ignored
    uam = replace(layout.uam, grip_closed=False)
    assets = (*[a for a in layout.assets if a is not block], moved, cup)
    graph = build_scene_graph(replace(layout, assets=assets, held_id=None, uam=uam))
    b, c = graph.node(block.instance_id), graph.node("cup_9")
    assert "storage_box_0" in graph.related("in", b.id) and not graph.related("on", b.id)
    assert b.support == "storage_box_0" and not b.held
    assert graph.related("on", c.id) == {"storage_box_0"} and c.support == "storage_box_0"
    assert "storage_box_0" in graph.related("above", c.id)
    assert not holds("in", c, graph.node("storage_box_0"), graph.settings, WORLD)


def test_layout_labels_are_not_copied(scenes):
    """Supports and areas come from the geometry: wrong labels in the layout change nothing."""
    layout, graph = scenes[("grasp_fan_block", 7)]
    relabelled = tuple(
        replace(a, area="site_a", support="table_a") if a.support != "gripper" else a
        for a in layout.assets
    )
    assert build_scene_graph(replace(layout, assets=relabelled)) == graph


def test_from_stage_equals_the_layout_graph(scenes, tmp_path):
    pytest.importorskip("pxr")
    from pipeline.scene.stage import write_stage

    layout, graph = scenes[("discard_bottle", 5)]
    path = write_stage(layout, tmp_path / "scene")
    assert from_stage(path) == graph
    assert from_stage(path.parent) == graph  # the scene folder works too
