"""The relational resolver: unique, ambiguous and empty queries; malformed ones."""

from __future__ import annotations

import math

import pytest

from pipeline.scenegraph.graph.model import Viewer
from pipeline.scenegraph.language.resolver import (
    GroundingError,
    Query,
    QueryError,
    resolve,
    resolve_unique,
)
from pipeline.tasks.geometry import view_frame_xy


def _ids(nodes) -> list[str]:
    return [n.id for n in nodes]


def test_every_task_target_and_receptacle_resolves_uniquely(scene):
    """The randomiser makes (category, colour) of target and receptacle unique: |C(Q)| = 1."""
    layout, graph = scene
    for iid in filter(None, (layout.target_id, layout.receptacle_id)):
        a = layout.asset(iid)
        assert resolve_unique(graph, Query(a.category, {"colour": a.color})).id == iid


def test_relations_and_head_nouns(scenes):
    _, graph = scenes[("grasp_rect_block", 2)]
    q = Query("block", attributes={"colour": "orange"}, relations=[("on", "table")])
    assert resolve_unique(graph, q).id == "rect_block_0"
    assert _ids(resolve(graph, Query("block", relations=[("on", "table_b")]))) == [
        "rect_block_0",
        "rect_block_1",
    ]
    assert resolve(graph, Query("block", relations=[("on", "table_a")])) == ()
    assert resolve_unique(graph, Query("table", {"area": "site_b"})).id == "table_b"
    _, water = scenes[("water_plant", 0)]
    assert resolve_unique(water, Query("pot")).id == "plant_pot_0"
    assert resolve_unique(water, Query("bottle", {"held": True})).id == "bottle_0"
    assert resolve_unique(water, Query("Plant Pot", {"color": "red"})).id == "plant_pot_0"


def test_ambiguous_names_the_candidates(scenes):
    _, graph = scenes[("grasp_fan_block", 7)]
    with pytest.raises(GroundingError, match="ambiguous: 3 candidates") as info:
        resolve_unique(graph, Query("block", relations=[("on", "table")]))
    assert info.value.reason == "ambiguous"
    assert info.value.candidates == ("fan_block_0", "fan_block_1", "fan_block_2")
    for iid in info.value.candidates:
        assert iid in str(info.value)
    assert resolve_unique(graph, Query("block", {"colour": "red"})).id == "fan_block_2"


def test_empty_names_the_eliminating_relation(scenes):
    layout, graph = scenes[("discard_bottle", 5)]
    bottle, bin_ = layout.asset("bottle_1"), layout.asset("trash_bin_0")
    assert math.dist(bottle.pose.pos[:2], bin_.pose.pos[:2]) > graph.settings.near  # the premise
    q = Query("bottle", {"colour": "red"}, [("on", "table"), ("near", "bin")])
    with pytest.raises(GroundingError) as info:
        resolve_unique(graph, q)
    msg = str(info.value)
    assert info.value.reason == "none" and info.value.candidates == ()
    assert "[bottle_1]" in msg and "('near', 'bin') eliminated them" in msg
    assert "trash_bin_0" in msg  # the targets it was checked against
    with pytest.raises(GroundingError, match=r"none has colour='pink' \(they have colour"):
        resolve_unique(graph, Query("bottle", {"colour": "pink"}))


def test_unknown_or_absent_categories(scenes):
    _, graph = scenes[("grasp_bottle", 1)]
    with pytest.raises(GroundingError, match=r"unknown category 'botle' \(did you mean 'bottle'"):
        resolve_unique(graph, Query("botle"))
    with pytest.raises(GroundingError, match="did you mean 'rect_block'") as info:
        resolve(graph, Query("rectangular block"))
    assert info.value.reason == "unknown_category"
    with pytest.raises(GroundingError, match="no 'trash_bin' in this scene graph") as info:
        resolve_unique(graph, Query("trash_bin"))
    assert info.value.reason == "none"
    with pytest.raises(GroundingError, match=r"\('near', 'bin'\) has no target: no 'bin'"):
        resolve_unique(graph, Query("bottle", relations=[("near", "bin")]))


def test_targets_by_id_and_nested_query(scenes):
    layout, graph = scenes[("water_plant", 0)]
    anchor = layout.asset("bottle_1")
    expected = [
        a.instance_id
        for a in layout.assets
        if a.category == "cup"
        and math.dist(a.pose.pos[:2], anchor.pose.pos[:2]) <= graph.settings.near
    ]
    for target in ("bottle_1", Query("bottle", {"colour": "orange"}, [("on", "table")])):
        assert _ids(resolve(graph, Query("cup", relations=[("near", target)]))) == expected


def test_left_right_in_a_viewer_frame(scene):
    layout, graph = scene
    resting = [a for a in layout.assets if a.support != "gripper"]
    lateral = view_frame_xy(layout, [a.pose.pos for a in resting])[:, 1]
    y = {a.instance_id: float(v) for a, v in zip(resting, lateral, strict=True)}
    m = graph.settings.lateral_margin
    for anchor in resting:
        q = anchor.instance_id
        for name, sign in (("left_of", 1.0), ("right_of", -1.0)):
            found = {
                n.id
                for cat in {a.category for a in resting}
                for n in resolve(graph, Query(cat, {"held": False}, [(name, q)], frame="start"))
            }
            want = {i for i in y if sign * (y[i] - y[anchor.instance_id]) > m}
            assert found == want
    # the explicit Viewer of the start pose gives the same answers
    viewer = Viewer(layout.uam.pos, layout.uam.yaw)
    a = resting[0]
    for name in ("left_of", "right_of"):
        qs = [
            Query(a.category, relations=[(name, b.instance_id)], frame=f)
            for b in resting
            for f in ("start", viewer)
        ]
        for q1, q2 in zip(qs[::2], qs[1::2], strict=True):
            assert resolve(graph, q1) == resolve(graph, q2)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Query(3), "Query.category must be a non-empty string"),
        (lambda: Query(""), "Query.category must be a non-empty string"),
        (lambda: Query("cup", relations=[("nera", "table")]), "unknown relation 'nera'.*'near'"),
        (lambda: Query("cup", relations=["on"]), r"relations\[0\] must be a \(relation, target\)"),
        (lambda: Query("cup", relations=("on", "table")), r"relations\[0\] must be a"),
        (lambda: Query("cup", relations=[("on", 5)]), "the target must be an instance id"),
        (lambda: Query("cup", relations="on table"), "must be a list of"),
        (lambda: Query("cup", {"size": 2}), "unknown attribute 'size'"),
        (lambda: Query("cup", {"held": "yes"}), r"attributes\['held'\] must be a bool"),
        (lambda: Query("cup", {"colour": 1}), r"attributes\['colour'\] must be a str"),
        (lambda: Query("cup", ["colour"]), "must be a mapping"),
        (lambda: Query("cup", frame="east"), "Query.frame must be one of"),
    ],
)
def test_malformed_queries(make, message):
    with pytest.raises(QueryError, match=message):
        make()


def test_resolve_checks_its_argument(scenes):
    _, graph = scenes[("grasp_bottle", 1)]
    with pytest.raises(QueryError, match="expected a Query"):
        resolve(graph, "bottle")
    with pytest.raises(QueryError, match="expected a Query"):
        resolve_unique(graph, {"category": "bottle"})


def test_describe_and_determinism(scenes):
    _, graph = scenes[("grasp_bottle", 1)]
    q = Query("bottle", {"colour": "blue"}, [("on", "table"), ("near", Query("cup"))])
    assert q.describe() == "bottle[colour=blue] on table, near (cup)"
    assert resolve(graph, q) == resolve(graph, q)
    assert _ids(resolve(graph, Query("bottle"))) == ["bottle_0", "bottle_1", "bottle_2"]
