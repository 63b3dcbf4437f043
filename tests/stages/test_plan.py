"""The plan stage on smoke: expert rollouts per scene, their records, caching and resume."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.data.windows import RECORD_FIELDS, build_windows
from pipeline.infra import blas
from pipeline.infra.executor import ProcessExecutor, SerialExecutor
from pipeline.sim import rollouts
from pipeline.sim.synthesis import load_record
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke", "executor=serial"])


def test_every_scene_is_planned_and_kept_rollouts_are_recorded_from_t0(smoke_run):
    root = smoke_run.root / SMOKE.paths.rollouts
    index = json.loads((root / "index.json").read_text())
    episodes = index["episodes"]
    assert [e["key"] for e in episodes] == [f"{s}/{SMOKE.scene.seeds(s)[0]}" for s in C.SKILLS]
    kept = [e for e in episodes if e["kept"]]
    assert len(kept) >= 5  # the expert's yield is >= 90 % per skill on larger sets
    for e in kept:
        meta, rec = load_record(root / e["key"] / e["file"])
        assert meta["task"] == e["task"] and meta["instruction"] == e["instruction"]
        assert set(RECORD_FIELDS) <= set(rec)
        assert rec["t"][0] == 0.0 and np.allclose(np.diff(rec["t"]), 0.05)
        assert rec["t"].size == e["n_records"]
        windows = build_windows(rec, name=e["key"])
        assert len(windows) == int(rec["t"][-1] / C.CHUNK_DT + 1e-9)
    for e in episodes:
        if not e["kept"]:
            assert e["file"] is None and e["reason"] and index["failures"][e["reason_key"]] >= 1
    metrics = json.loads((smoke_run.root / "metrics" / "plan.json").read_text())
    assert metrics["n_attempted"] == len(C.SKILLS) and metrics["n_kept"] == len(kept)
    assert metrics["yield"] == pytest.approx(len(kept) / len(C.SKILLS), abs=1e-4)
    assert 50 < metrics["peak_memory_mb"] < 20_000  # the stage and its planning workers
    run = runs_of(smoke_run.uri, smoke_run.run_key)["plan"]
    assert run.data.metrics["peak_memory_mb"] == metrics["peak_memory_mb"]
    assert run.data.params["planner.record_every"] == "25"
    assert run.data.metrics["n_kept"] == float(len(kept))


def test_a_second_run_reuses_every_shard_and_a_lost_one_is_replanned(
    smoke_run, tmp_path, monkeypatch
):
    work = tmp_path / "w"
    shutil.copytree(smoke_run.root / "data", work / "data")
    scenes, root = work / SMOKE.paths.scenes, work / SMOKE.paths.rollouts
    first = json.loads((root / "index.json").read_text())["episodes"]
    index = json.loads((scenes / "index.json").read_text())
    only = [e for e in index["scenes"] if e["skill"] == "grasp_bottle"]
    (scenes / "index.json").write_text(json.dumps({"scenes": only}))
    report = rollouts.build_rollout_set(scenes, root, SMOKE.planner, SerialExecutor())
    assert (report.built, report.cached, report.pruned) == (0, 1, len(C.SKILLS) - 1)
    assert report.index[0] == first[0]
    shutil.rmtree(root / report.index[0]["key"])  # lost, e.g. an interrupted run
    # replanned in a spawned worker, as the default preset plans (the smoke DAG plans in
    # process): the task and its inputs travel to a fresh process and give the same bytes,
    # with the BLAS variables a stage process hands its workers (pipeline.infra.blas: two
    # BLAS threads change this episode's last bits)
    for name, value in blas.worker_variables().items():
        monkeypatch.setenv(name, value)
    with ProcessExecutor(workers=1) as pool:
        again = rollouts.build_rollout_set(scenes, root, SMOKE.planner, pool)
    assert (again.built, again.cached) == (1, 0) and again.index[0] == first[0]
    name = f"{first[0]['key']}/{first[0]['file']}"
    original = smoke_run.root / SMOKE.paths.rollouts / name  # the smoke DAG's, in process
    assert (root / name).read_bytes() == original.read_bytes()  # replanning is deterministic


def test_a_missing_scene_index_names_the_stage_to_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="run the scenes stage first"):
        rollouts.build_rollout_set(tmp_path, tmp_path / "r", SMOKE.planner, SerialExecutor())
