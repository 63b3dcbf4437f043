"""The mission plot: a routed synthetic mission drawn over a real scene graph (no MuJoCo)."""

from __future__ import annotations

from itertools import pairwise

import numpy as np
import pytest
from matplotlib.image import imread

from pipeline.eval.mission_plot import _title, plot_mission
from pipeline.planning.ik import RestPose
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.mission.mission_executor import route_info
from pipeline.scenegraph.mission.mission_scene import mission_layout
from pipeline.scenegraph.navigation.regions import interaction_candidates
from pipeline.scenegraph.navigation.routing import route


@pytest.fixture(scope="module")
def scene():
    """(layout, graph, route info dict) of water_plant seed 0: a route through the doorway."""
    layout = mission_layout("water_plant", 0)
    graph = build_scene_graph(layout)
    cands = interaction_candidates(graph, "water_plant", layout.target_id, "plant_pot_0", uam=None)
    pose = RestPose(layout.uam.pos, layout.uam.yaw, layout.uam.theta)
    r = route(graph, cands.attach(graph, pose), cands)
    return layout, graph, route_info(r, cands, "water_plant", 0)


def _result(info: dict, **over) -> dict:
    """A MissionResult.to_json()-shaped dict whose path follows the route's points."""
    pts = np.asarray(info["points"], float)
    pos = np.concatenate([np.linspace(a, b, 20, endpoint=False) for a, b in pairwise(pts)])
    pos = np.vstack([pos, pts[-1]])
    out = {
        "mission": "water_plant",
        "seed": 0,
        "ablation": None,
        "instruction": "water the plant with the red bottle",
        "success": True,
        "failure": None,
        "milestones": [True, True],
        "expected_milestones": 2,
        "records": [],
        "path": {"t": np.linspace(0.0, 10.0, len(pos)).tolist(), "pos": pos.round(4).tolist()},
        "routes": [info],
    }
    out.update(over)
    return out


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """The fraction of pixels whose colour differs noticeably."""
    return float((np.abs(a[..., :3] - b[..., :3]).max(axis=-1) > 0.05).mean())


def test_route_crosses_cells(scene):
    _, graph, info = scene
    assert info["kind"] == "topology" and len(info["cells"]) >= 2
    assert all(0 <= c < len(graph.cells) for c in info["cells"])


def test_writes_a_png(scene, tmp_path):
    _, graph, info = scene
    out = plot_mission(graph, _result(info), tmp_path / "sub" / "mission.png")
    assert out == tmp_path / "sub" / "mission.png"
    assert out.stat().st_size > 10_000
    img = imread(out)
    assert img.ndim == 3 and img.shape[0] >= 600 and img.shape[1] >= 600
    assert img[..., :3].std() > 0.05  # not a blank canvas


def test_second_call_overwrites_atomically(scene, tmp_path):
    _, graph, info = scene
    target = tmp_path / "mission.png"
    plot_mission(graph, _result(info), target)
    first = target.read_bytes()
    failed = _result(
        info, ablation="-R", success=False, failure=["transfer", "infeasible transfer: " * 10]
    )
    assert plot_mission(graph, failed, target) == target
    assert target.read_bytes() != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission.png"]  # no temporary left


@pytest.mark.parametrize("key", ["path", "routes"])
def test_missing_key_is_named(scene, tmp_path, key):
    _, graph, info = scene
    result = _result(info)
    del result[key]
    with pytest.raises(ValueError, match=repr(key)):
        plot_mission(graph, result, tmp_path / "x.png")
    assert not list(tmp_path.iterdir())


def test_foreign_cells_are_rejected(scene, tmp_path):
    _, graph, info = scene
    bad = dict(info, cells=[0, len(graph.cells) + 3])
    with pytest.raises(ValueError, match="not in the graph"):
        plot_mission(graph, _result(info, routes=[bad]), tmp_path / "x.png")


def test_routes_change_pixels(scene, tmp_path):
    _, graph, info = scene
    res = _result(info)
    with_routes = imread(plot_mission(graph, res, tmp_path / "a.png"))
    without = imread(plot_mission(graph, dict(res, routes=[]), tmp_path / "b.png"))
    assert with_routes.shape == without.shape
    changed = _changed(with_routes, without)
    assert changed > 0.02  # the highlighted cells cover a real part of the map
    # the cells' highlight itself, not only the polyline, region and star, changes them
    no_cells = imread(
        plot_mission(graph, dict(res, routes=[dict(info, cells=[])]), tmp_path / "d.png")
    )
    assert changed > _changed(no_cells, without) + 0.01
    straight = dict(
        info, kind="straight", blocked=True, points=[info["points"][0], info["handoff"]]
    )
    as_straight = imread(plot_mission(graph, dict(res, routes=[straight]), tmp_path / "c.png"))
    assert np.abs(as_straight[..., :3] - with_routes[..., :3]).max() > 0.05


def test_motionless_failure_still_plots(scene, tmp_path):
    _, graph, info = scene
    res = _result(info, success=False, failure=["transfer", "planning: no route"], routes=[])
    res["path"] = {"t": [], "pos": []}
    assert imread(plot_mission(graph, res, tmp_path / "empty.png")).shape[0] >= 600


def test_title():
    base = {"mission": "water_plant", "seed": 3, "milestones": [True, False]}
    assert "full: SUCCESS" in _title(dict(base, success=True, ablation=None))
    text = _title(dict(base, success=False, ablation="-H", failure=["handoff", "x" * 200]))
    assert "seed 3, -H: FAILED at handoff" in text and "…" in text and "1/2" in text
    assert len(text) < 150
