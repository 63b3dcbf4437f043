"""Whole-task demonstrations: one expert mission recorded as a plan-stage rollout, rendered,
exported, cached and reproduced (pipeline/baseline/whole_task.py)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.baseline import whole_task as W
from pipeline.config.compose import load_config
from pipeline.data.frames import load_frame_index, read_frames_shard
from pipeline.data.windows import RECORD_FIELDS, build_windows
from pipeline.infra.executor import SerialExecutor
from pipeline.sim import replay
from pipeline.sim.rollouts import ROLLOUT_FILE
from pipeline.sim.synthesis import load_record
from tests.imports import pipeline_imports

MISSION, SEED_BASE = "store_rect_block", 0
REPO_ID = "local/uam-whole-task"


def _build(root: Path):
    runtime = load_config([]).runtime  # the default composition, as the stage's params.yaml
    return W.build_whole_task_rollouts(
        [MISSION], 1, SEED_BASE, root, SerialExecutor(), runtime=runtime
    )


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = tmp_path_factory.mktemp("whole_task") / "rollouts"
    report = _build(root)
    [entry] = report.index
    meta, record = load_record(root / entry["key"] / entry["file"])
    return SimpleNamespace(root=root, report=report, entry=entry, meta=meta, record=record)


def test_the_mission_is_kept_in_the_plan_stages_index_format(built):
    entry, report = built.entry, built.report
    assert report.built == 1 and report.cached == 0 and len(report.kept) == 1
    assert entry["key"] == f"{MISSION}/{entry['seed']}" and entry["task"] == MISSION
    assert entry["kept"] and entry["kind"] == "kept" and entry["file"] == ROLLOUT_FILE
    assert entry["milestones"] == [True, True] and entry["n_records"] == built.record["t"].size
    assert entry["instruction"] and "storage box" in entry["instruction"]
    on_disk = json.loads((built.root / "index.json").read_text())
    assert on_disk == {"episodes": report.index, "failures": {}}
    marker = json.loads((built.root / entry["key"] / "shard.json").read_text())
    assert Path(marker["inputs"]["stage"]).is_file()  # the scene replay compiles
    mission = json.loads((built.root / entry["key"] / W.MISSION_FILE).read_text())
    assert mission["success"] and mission["instruction"] == entry["instruction"]
    assert built.meta["task"] == MISSION and built.meta["instruction"] == entry["instruction"]


def test_the_record_has_the_rollout_fields_and_gives_windows(built):
    rec = built.record
    n = rec["t"].size
    for field, shape in RECORD_FIELDS.items():
        assert rec[field].shape == (n, *shape), field
    assert rec["qpos"].shape[0] == rec["qvel"].shape[0] == n and rec["qpos"].shape[1] > 7
    assert np.all(np.diff(rec["t"]) > 0) and rec["t"][0] == 0.0
    assert np.allclose(np.diff(rec["t"]), 25 * C.PHYSICS_TIMESTEP)
    windows = build_windows(rec, name=built.entry["key"])
    assert len(windows) > 50
    # the commanded reference is tracked (no gaps between segments) and the base crosses the room
    assert np.max(np.linalg.norm(rec["ref_pos"] - rec["base_pos"], axis=1)) < 0.5
    assert np.ptp(rec["base_pos"][:, 0]) > 1.5
    # store: open at the start, closed on the block for the whole cross-site transfer (plan
    # step 3), open again after the release over the box
    closed, steps = rec["ref_grip"] > 0.5, rec["mission_step"]
    assert set(np.unique(rec["ref_grip"])) == {0.0, 1.0}
    assert not closed[steps <= 0].any() and closed[steps == 3].all() and not closed[-1]
    assert steps[0] == 0 and np.all(np.diff(steps) >= 0) and steps[-1] == 5  # the last retreat


def test_replay_and_export_consume_it_and_a_second_build_reuses_the_shard(
    built, tmp_path, monkeypatch
):
    render = replace(load_config(["preset=smoke"]).render, width=32, height=32)
    frames = tmp_path / "frames"
    report = replay.build_frame_set(built.root, frames, render, SerialExecutor())
    [entry] = load_frame_index(frames)
    shard = read_frames_shard(frames / entry["key"])
    assert entry["key"] == built.entry["key"] and report.built == 1
    assert len(shard) == len(build_windows(built.record)) and shard.size == (32, 32)
    assert shard.instruction == built.entry["instruction"] and shard.meta["task"] == MISSION
    base, wrist = shard.images(len(shard) // 2)
    assert base.std() > 5 and wrist.std() > 5
    again = _build(built.root)
    assert (again.built, again.cached) == (0, 1) and again.index == built.report.index
    export = pytest.importorskip("pipeline.data.lerobot_export")
    pytest.importorskip("lerobot")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    out = export.export_dataset([shard], tmp_path / "dataset", repo_id=REPO_ID, progress=False)
    assert out.n_episodes == 1 and out.n_windows == len(shard)
    from pipeline.data.lerobot_read import load_dataset

    ds = load_dataset(tmp_path / "dataset", REPO_ID)
    assert len(ds) == len(shard) and ds[len(shard) - 1]["task"] == built.entry["instruction"]


def test_the_same_seed_records_the_same_bytes(built, tmp_path):
    other = _build(tmp_path / "rollouts")
    assert [e["hash"] for e in other.index] == [built.entry["hash"]]
    _, record = load_record(tmp_path / "rollouts" / built.entry["key"] / ROLLOUT_FILE)
    assert record.keys() == built.record.keys()
    for k, v in built.record.items():
        assert v.dtype == record[k].dtype and v.tobytes() == record[k].tobytes(), k


def test_a_failed_mission_is_rejected_with_its_first_failure():
    from pipeline.scenegraph.mission.outcome import MissionResult, StageRecord

    res = MissionResult(MISSION, 0, None, "x", None, expected_milestones=2)
    res.records.append(StageRecord("transfer", 0, False, "planning: no region", 0.0, 0.0))
    res.terminated = "step 0: no route"
    out = W.mission_outcome(res)
    assert not out.kept and out.kind == "planning" and out.reason == "transfer: planning: no region"
    res.collision = True
    assert W.mission_outcome(res).kind == "collision"


def test_the_code_fingerprint_covers_every_module_it_imports():
    code = [Path(c) for c in W.WHOLE_TASK_CODE]
    for f in pipeline_imports("pipeline.baseline.whole_task"):
        assert any(f == c or c in f.parents for c in code), f"WHOLE_TASK_CODE misses {f}"
