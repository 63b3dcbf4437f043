"""The resolver's messages: a misspelt landmark is an unknown category (with a suggestion),
an emptied nested target says what was asked for, and colours match in any case, as
categories do."""

from __future__ import annotations

import pytest

from pipeline.scenegraph.language.resolver import GroundingError, Query, resolve_unique


def test_a_misspelt_landmark_is_an_unknown_category_with_a_suggestion(scenes):
    _, graph = scenes[("grasp_bottle", 1)]
    q = Query("bottle", relations=[("near", "shelve")])
    with pytest.raises(
        GroundingError,
        match=r"relation \('near', 'shelve'\): unknown category "
        r"'shelve' \(did you mean 'shelf'\?\)",
    ) as info:
        resolve_unique(graph, q)
    assert info.value.reason == "unknown_category"
    nested = Query("bottle", relations=[("near", Query("cup", relations=[("on", "tabel")]))])
    with pytest.raises(GroundingError, match=r"'tabel' .*did you mean 'table'") as info:
        resolve_unique(graph, nested)
    assert info.value.reason == "unknown_category"


def test_colours_match_in_any_case_as_categories_do(scenes):
    layout, graph = scenes[("grasp_bottle", 1)]
    target = layout.asset(layout.target_id)
    for colour in (target.color.upper(), f" {target.color.title()} "):
        q = Query("Bottle", {"colour": colour})
        assert q.attributes == (("colour", target.color),)
        assert resolve_unique(graph, q).id == target.instance_id


def test_an_emptied_nested_target_says_what_was_asked_for(scenes):
    _, graph = scenes[("water_plant", 0)]
    q = Query("bottle", relations=[("near", Query("cup", {"colour": "teal"}))])
    with pytest.raises(GroundingError) as info:
        resolve_unique(graph, q)
    text = str(info.value)
    assert info.value.reason == "none"
    assert "has no target: no instance matches 'cup[colour=teal]': [cup_" in text
    assert "match category 'cup', but none has colour='teal' (they have colour" in text
