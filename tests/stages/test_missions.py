"""The missions stage on smoke: mission scenes, their graphs, the index, metrics, tracking."""

from __future__ import annotations

import json

import pytest

from pipeline.config import load_config
from pipeline.scene.stage import read_stage
from pipeline.scenegraph.graph.codec import load as load_graph
from pipeline.scenegraph.mission.mission_scene import mission_layout
from pipeline.scenegraph.mission.mission_set import read_mission_set
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])


def test_the_stage_writes_each_mission_scene_and_its_scene_graph(smoke_run):
    root = smoke_run.root / SMOKE.paths.missions
    index = read_mission_set(root)
    assert [(e["mission"], e["seed"]) for e in index] == [("water_plant", SMOKE.mission.seed_base)]
    for e in index:
        layout = read_stage(root / e["stage"])
        assert layout == mission_layout(e["mission"], e["seed"])  # USD round trip
        graph = load_graph(root / e["graph"])
        assert len(graph.cells) == e["n_cells"] > 0 and len(graph.portals) == e["n_portals"]
        assert {n.id for n in graph.objects} == {a.instance_id for a in layout.assets}
        assert e["expected"] == {"bottle": layout.target_id, "plant_pot": layout.receptacle_id}
    assert not [p for p in root.parent.glob(f".{root.name}*")]  # no temporary folder left


def test_the_metrics_and_the_tracked_run(smoke_run):
    metrics = json.loads((smoke_run.root / "metrics" / "missions.json").read_text())
    assert metrics["n_missions"] == 1 and metrics["n_families"] == 1 and metrics["mean_cells"] > 3
    run = runs_of(smoke_run.uri, smoke_run.run_key)["missions"]
    assert run.data.params["mission.seeds_per_family"] == "1"
    assert run.data.metrics == pytest.approx({k: float(v) for k, v in metrics.items()})
