"""The bundle stage on smoke: the trained policy's runtime bundle, its tar, metrics, tracking."""

from __future__ import annotations

import hashlib
import json

from mlflow import MlflowClient

from pipeline.config import config_hash, load_config, to_dict
from pipeline.runtime.bundle.core import load_bundle
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.scenegraph.graph.codec import load as load_graph
from pipeline.train.layout import DEPLOYED_STATS, FINAL_DIR
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke"])
METRICS = {
    "n_files", "n_scene_graphs", "bytes", "tar_bytes", "verify_seconds", "policy_load_seconds",
    "manifest_sha256", "seconds", "peak_memory_mb",
}  # fmt: skip


def test_the_stage_writes_a_bundle_and_its_tar_that_verify(smoke_run):
    folder = smoke_run.root / SMOKE.paths.bundle
    tar = smoke_run.root / f"{SMOKE.paths.bundle}.tar"
    final = smoke_run.root / SMOKE.paths.deployed_policy / FINAL_DIR  # the last round's
    for path in (folder, tar):
        with load_bundle(path) as bundle:
            assert bundle.runtime == to_dict(SMOKE.runtime)
            assert bundle.manifest.created["config_hash"] == config_hash(SMOKE)
            assert bundle.manifest.created["policy_type"] == SMOKE.policy.name
            for name in ("model.safetensors", "processor.json", "config.json"):
                assert (bundle.policy_dir / name).read_bytes() == (final / name).read_bytes()
            stats = smoke_run.root / SMOKE.paths.deployed_policy / DEPLOYED_STATS
            assert bundle.stats_path.read_bytes() == stats.read_bytes()
            graphs = sorted((smoke_run.root / SMOKE.paths.missions / "graphs").glob("*.json"))
            assert [p.name for p in bundle.scene_graph_paths] == [p.name for p in graphs] != []
            assert all(
                a.read_bytes() == b.read_bytes()
                for a, b in zip(bundle.scene_graph_paths, graphs, strict=True)
            )
            assert load_graph(bundle.scene_graph_paths[0]).objects  # the codec reads them


def test_the_metrics_describe_the_bundle(smoke_run):
    metrics = json.loads((smoke_run.root / "metrics" / "bundle.json").read_text())
    assert set(metrics) == METRICS
    manifest = (smoke_run.root / SMOKE.paths.bundle / MANIFEST_FILE).read_bytes()
    assert metrics["manifest_sha256"] == hashlib.sha256(manifest).hexdigest()
    tar = smoke_run.root / f"{SMOKE.paths.bundle}.tar"
    assert metrics["tar_bytes"] == tar.stat().st_size > metrics["bytes"] > 0
    assert metrics["n_files"] == len(json.loads(manifest)["files"])
    assert metrics["n_scene_graphs"] == len(SMOKE.mission.families) * SMOKE.mission.seeds_per_family
    assert metrics["verify_seconds"] >= 0


def test_the_stage_is_a_child_run_with_the_manifest_as_an_artifact(smoke_run):
    run = runs_of(smoke_run.uri, smoke_run.run_key)["bundle"]
    assert run.info.status == "FINISHED"
    assert run.data.params["robot.name"] == "uam"
    assert run.data.params["runtime.realization"] == SMOKE.runtime.realization
    assert run.data.metrics["n_files"] >= 7
    names = {
        a.path for a in MlflowClient(tracking_uri=smoke_run.uri).list_artifacts(run.info.run_id)
    }
    assert {MANIFEST_FILE, "bundle.json"} <= names
