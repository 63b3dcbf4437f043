"""The render stage on smoke: frames from the recorded states, determinism, bad input, caching."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from safetensors import safe_open
from safetensors.numpy import save_file

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.data.frames import load_frame_index, read_frames_shard
from pipeline.data.lerobot_export import export_dataset
from pipeline.infra.executor import SerialExecutor
from pipeline.scene.compiler import compile_stage
from pipeline.sim import replay
from pipeline.sim.synthesis import load_record
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke", "executor=serial"])


def _frames(smoke_run) -> Path:
    return smoke_run.root / SMOKE.paths.frames


def test_every_kept_rollout_is_rendered_at_every_window(smoke_run):
    rollouts = json.loads((smoke_run.root / SMOKE.paths.rollouts / "index.json").read_text())
    kept = [e for e in rollouts["episodes"] if e["kept"]]
    index = load_frame_index(_frames(smoke_run))
    assert [e["key"] for e in index] == [e["key"] for e in kept]
    for entry, rollout in zip(index, kept, strict=True):
        shard = read_frames_shard(_frames(smoke_run) / entry["key"])  # validates while reading
        assert len(shard) == entry["n_windows"] and shard.instruction == rollout["instruction"]
        assert shard.size == (64, 64)
        base, wrist = shard.images(len(shard) // 2)
        assert base.shape == wrist.shape == (64, 64, 3) and base.dtype == np.uint8
        assert base.std() > 10 and wrist.std() > 10  # a scene, not a blank frame
        assert np.abs(base.astype(int) - wrist.astype(int)).mean() > 10  # two viewpoints
    sheet = Image.open(_frames(smoke_run) / replay.PREVIEW_FILE)
    assert sheet.size == (4 * 2 * 64, len({e["task"] for e in index}) * (64 + replay.LABEL_BAND_PX))
    metrics = json.loads((smoke_run.root / "metrics" / "render.json").read_text())
    assert metrics["n_windows"] == sum(e["n_windows"] for e in index)
    run = runs_of(smoke_run.uri, smoke_run.run_key)["render"]
    assert run.data.params["render.width"] == "64"
    assert run.data.metrics["n_windows"] == float(metrics["n_windows"])


def _job(smoke_run, key: str):
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(smoke_run.root)
        index = replay.load_rollout_index(Path(SMOKE.paths.rollouts))
        jobs = replay.frame_jobs(index, Path(SMOKE.paths.rollouts), Path("x"), SMOKE.render)
    [job] = [j for j in jobs if j.key == key]
    for k in ("rollout", "stage"):
        job.inputs[k] = str(smoke_run.root / job.inputs[k])
    return job


def test_rendering_is_deterministic_and_uses_the_recorded_state(smoke_run, tmp_path):
    key = load_frame_index(_frames(smoke_run))[0]["key"]
    job = _job(smoke_run, key)
    replay.render_episode(tmp_path, job.inputs)
    ours, theirs = tmp_path, _frames(smoke_run) / key
    files = sorted(p.relative_to(theirs) for p in theirs.rglob("*.png"))
    assert files and all((ours / f).read_bytes() == (theirs / f).read_bytes() for f in files)
    shard = read_frames_shard(ours)
    _, record = load_record(Path(job.inputs["rollout"]))
    assert np.array_equal(record["t"][shard.windows.record_index], shard.windows.times)
    # a different recorded state renders a different image
    nq = record["qpos"].shape[1]
    moved = np.array(record["qpos"][shard.windows.record_index[:1]])
    moved[0, 2] += 0.3  # the base 30 cm higher
    scene = compile_stage(Path(job.inputs["stage"]), offscreen=(64, 64))
    assert scene.model.nq == nq
    base, _ = replay.render_states(scene.model, moved, 64, 64, "fast")
    assert not np.array_equal(base[0], shard.images(0)[0])


def _corrupt(src: Path, dst: Path, field: str, value) -> Path:
    with safe_open(str(src), framework="numpy") as f:
        meta = f.metadata()
        arrays = {k: f.get_tensor(k) for k in f.keys()}
    if value is None:
        del arrays[field]
    else:
        arrays[field] = value(arrays[field])
    save_file(arrays, str(dst), metadata=meta)
    return dst


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("base_vel", lambda a: np.where(np.arange(len(a))[:, None] == 3, np.nan, a), "base_vel"),
        ("qpos", None, "qpos"),
        ("ref_pos", lambda a: a[:-2], "ref_pos"),
    ],
)
def test_a_corrupted_rollout_is_refused_naming_episode_and_field(
    smoke_run, tmp_path, field, value, message
):
    key = load_frame_index(_frames(smoke_run))[0]["key"]
    job = _job(smoke_run, key)
    job.inputs["rollout"] = str(
        _corrupt(Path(job.inputs["rollout"]), tmp_path / "r.st", field, value)
    )
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(ValueError, match=message) as info:
        replay.render_episode(out, job.inputs)
    assert key in str(info.value)


def test_a_render_setting_rebuilds_and_an_unchanged_one_reuses(smoke_run, tmp_path):
    work = tmp_path / "w"
    shutil.copytree(smoke_run.root / "data", work / "data")
    rollouts, frames = work / SMOKE.paths.rollouts, work / SMOKE.paths.frames
    for marker in rollouts.rglob("shard.json"):  # the markers name cwd-relative scene paths
        data = json.loads(marker.read_text())
        data["inputs"]["stage"] = str(work / data["inputs"]["stage"])
        marker.write_text(json.dumps(data))
    same = replay.build_frame_set(rollouts, frames, SMOKE.render, SerialExecutor())
    assert same.built == 0 and same.cached == len(same.index)
    small = replace(SMOKE.render, width=48, height=32)  # not square: (h, w) stay in order
    keys = [e["key"] for e in same.index]
    one = [e for e in json.loads((rollouts / "index.json").read_text())["episodes"] if e["kept"]][
        :1
    ]
    (rollouts / "index.json").write_text(json.dumps({"episodes": one}))
    report = replay.build_frame_set(rollouts, frames, small, SerialExecutor())
    assert (report.built, report.cached, report.pruned) == (1, 0, len(keys) - 1)
    shard = frames / report.index[0]["key"]
    assert read_frames_shard(shard).size == (32, 48)
    # the export takes the rendered size: the dataset's videos are 32 x 48; and it removes
    # what a killed earlier export left beside its output
    (work / ".dataset.tmp-deadbeef" / "meta").mkdir(parents=True)
    export_dataset([shard], work / "dataset", repo_id=SMOKE.dataset.repo_id, progress=False)
    assert not (work / ".dataset.tmp-deadbeef").exists()
    info = json.loads((work / "dataset/meta/info.json").read_text())
    for key in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST):
        assert info["features"][key]["shape"][:2] == [32, 48]


def test_a_missing_rollout_index_names_the_stage_to_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="run the plan stage first"):
        replay.build_frame_set(tmp_path, tmp_path / "f", SMOKE.render, SerialExecutor())
