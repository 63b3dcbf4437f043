"""Versioned JSON: exact round trips, atomic saves, errors that name the field."""

from __future__ import annotations

import copy
import json

import pytest

from pipeline.scenegraph.graph.codec import SceneGraphFormatError
from pipeline.scenegraph.graph.model import SCHEMA_VERSION, SceneGraph


@pytest.fixture(scope="module")
def graph(scenes):
    return scenes[("water_plant", 0)][1]


def test_round_trip_is_exact(scenes):
    for _, graph in scenes.values():
        text = json.dumps(graph.to_json())
        again = SceneGraph.from_json(json.loads(text))
        assert again == graph
        assert json.dumps(again.to_json()) == text


def test_save_and_load(graph, tmp_path):
    path = graph.save(tmp_path / "graphs" / "scene.json")
    assert SceneGraph.load(path) == graph
    assert [p.name for p in path.parent.iterdir()] == ["scene.json"]  # no temporary left
    data = json.loads(path.read_text())
    assert data["format"] == "uam-scene-graph" and data["version"] == SCHEMA_VERSION
    assert graph.save(path) == path and SceneGraph.load(path) == graph  # replaces in place


def _broken(graph, edit) -> dict:
    data = copy.deepcopy(graph.to_json())
    edit(data)
    return data


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(version=SCHEMA_VERSION + 1), r"version: 2 is not the supported"),
        (lambda d: d.update(format="something-else"), r"format: expected 'uam-scene-graph'"),
        (lambda d: d.pop("cells"), r"scene graph\.cells: missing field"),
        (lambda d: d["cells"][2].pop("b"), r"cells\[2\]\.b: missing field"),
        (lambda d: d["cells"][1].update(A="rows"), r"cells\[1\]\.A: expected a list"),
        (lambda d: d["cells"][0].update(radius=-1.0), r"cells\[0\]: .*radius"),
        (lambda d: d["nodes"][0].pop("held"), r"nodes\[floor\]\.held: missing field"),
        (lambda d: d["nodes"][-1]["pose"].update(quat=[1, 0, 0]), r"nodes\[cup_1\]\.pose\.quat"),
        (lambda d: d["nodes"][-1].update(support="nowhere"), r"unknown support 'nowhere'"),
        (lambda d: d["portals"][0].update(b=999), r"portal .*999.*no such cell"),
        (lambda d: d["relations"].append(["touches", "cup_0", "cup_1"]), r"relations\[\d+\]"),
        (lambda d: d["relations"].append(["on", "cup_0"]), r"relations\[\d+\]: expected"),
        (lambda d: d["start"].update(yaw="north"), r"start\.yaw: expected a number"),
        (lambda d: d.update(seed=True), r"scene graph\.seed: expected an integer"),
    ],
)
def test_bad_input_names_the_field(graph, edit, message):
    with pytest.raises(SceneGraphFormatError, match=message):
        SceneGraph.from_json(_broken(graph, edit))


def test_load_errors_name_the_file(graph, tmp_path):
    with pytest.raises(SceneGraphFormatError, match="no such scene graph file"):
        SceneGraph.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SceneGraphFormatError, match=r"bad\.json: not valid JSON"):
        SceneGraph.load(bad)
    old = tmp_path / "old.json"
    old.write_text(json.dumps(_broken(graph, lambda d: d.update(version=0))))
    with pytest.raises(SceneGraphFormatError, match=r"old\.json: scene graph\.version: 0"):
        SceneGraph.load(old)
    with pytest.raises(SceneGraphFormatError, match="expected an object, got list"):
        SceneGraph.from_json([])
