"""The mission set: scenes and graphs written whole, read back, bad indexes named."""

from __future__ import annotations

import json

import pytest

from pipeline.config.schema import MissionConfig
from pipeline.scenegraph.mission.mission_set import build_mission_set, graph_paths, read_mission_set


def test_a_set_is_written_whole_and_a_rebuild_replaces_it(tmp_path):
    root = tmp_path / "missions"
    cfg = MissionConfig(("store_fan_block",), 2, 5)
    index = build_mission_set(cfg, root)
    assert [(e["mission"], e["seed"]) for e in index] == [
        ("store_fan_block", 5),
        ("store_fan_block", 6),
    ]
    timing = ("stage_seconds", "graph_seconds")  # returned, never written (no wall clock)
    assert all(set(timing) <= set(e) for e in index)
    assert read_mission_set(root) == [
        {k: v for k, v in e.items() if k not in timing} for e in index
    ]
    names = [p.name for p in graph_paths(root)]
    assert names == ["store_fan_block_5.json", "store_fan_block_6.json"]
    before = (root / index[0]["graph"]).read_bytes()
    (root / "stale.txt").write_text("from an older run")
    again = build_mission_set(MissionConfig(("store_fan_block",), 1, 5), root)
    assert len(again) == 1 and not (root / "stale.txt").exists()
    assert (root / again[0]["graph"]).read_bytes() == before  # same seed, same bytes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["missions"]


def test_missing_and_malformed_indexes_are_named(tmp_path):
    with pytest.raises(ValueError, match="no mission index"):
        read_mission_set(tmp_path)
    (tmp_path / "index.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a mission index"):
        read_mission_set(tmp_path)
    (tmp_path / "index.json").write_text(json.dumps({"missions": [{"mission": "water_plant"}]}))
    with pytest.raises(ValueError, match=r"missions\[0\] lacks \['expected', 'graph'"):
        read_mission_set(tmp_path)
