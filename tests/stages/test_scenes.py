"""The scenes stage alone on smoke, and its sharded cache: resume, reuse, prune."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.infra.executor import SerialExecutor, TaskFailures
from pipeline.infra.shards import MARKER
from pipeline.scene import batch
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.stage import read_stage, write_stage
from stages import scenes
from tests.mlflow_query import runs_of

SMOKE = load_config(["preset=smoke", "executor=serial"])


def test_the_stage_alone_writes_every_scene_an_index_metrics_and_a_tracked_run(
    tmp_path, monkeypatch, tracked, mlflow_db
):
    monkeypatch.chdir(tmp_path)
    assert scenes.main(["preset=smoke"]) == 0  # smoke runs the two-process pool
    root = tmp_path / "data" / "scenes"
    index = json.loads((root / "index.json").read_text())["scenes"]
    assert [(e["skill"], e["seed"]) for e in index] == [
        (s, SMOKE.scene.seeds(s)[0]) for s in C.SKILLS
    ]
    for entry in index:
        layout = read_stage(root / entry["stage"])  # validates while reading
        assert (layout.task, layout.seed, layout.target_id) == (
            entry["skill"],
            entry["seed"],
            entry["target_id"],
        )
    metrics = json.loads((tmp_path / "metrics" / "scenes.json").read_text())
    assert metrics["n_scenes"] == metrics["n_built"] == len(C.SKILLS) and metrics["n_cached"] == 0
    assert not [p for p in root.rglob(".*")]  # no temporary leftovers
    run = runs_of(mlflow_db, f"run:{tracked}")["scenes"]
    assert run.data.params["scene.n_per_skill"] == "1"
    assert run.data.metrics == pytest.approx({k: float(v) for k, v in metrics.items()})


def test_a_scene_is_byte_identical_to_writing_its_layout_directly(tmp_path):
    report = batch.build_scene_set(SMOKE.scene, ("store_block",), tmp_path / "s", SerialExecutor())
    seed = report.index[0]["seed"]
    direct = write_stage(layout_for_seed("store_block", seed), tmp_path / "direct").parent
    shard = tmp_path / "s" / "store_block" / str(seed)
    files = sorted(p.relative_to(direct) for p in direct.rglob("*") if p.is_file())
    assert files and all((shard / f).read_bytes() == (direct / f).read_bytes() for f in files)


def _shards(root: Path) -> dict[Path, int]:
    return {p.parent: p.stat().st_mtime_ns for p in root.rglob(MARKER)}


def test_an_interrupted_run_resumes_and_recomputes_nothing_finished(tmp_path, monkeypatch):
    calls: list[tuple[str, int]] = []

    def flaky(task, seed, **kw):
        calls.append((task, seed))
        if len(calls) > 2:
            raise RuntimeError("interrupted")
        return layout_for_seed(task, seed, **kw)

    monkeypatch.setattr(batch, "layout_for_seed", flaky)
    root = tmp_path / "scenes"
    with pytest.raises(TaskFailures) as info:
        batch.build_scene_set(SMOKE.scene, C.SKILLS, root, SerialExecutor())
    failed = {f"{s}/{SMOKE.scene.seeds(s)[0]}" for s in C.SKILLS[2:]}
    assert {r.id for r in info.value.failures} == failed
    assert "RuntimeError: interrupted" in str(info.value)
    finished = _shards(root)
    assert len(finished) == 2 and not (root / "index.json").exists()
    assert not [p for p in root.rglob(".*")]

    def counted(task, seed, **kw):
        calls.append((task, seed))
        return layout_for_seed(task, seed, **kw)

    calls.clear()
    monkeypatch.setattr(batch, "layout_for_seed", counted)
    report = batch.build_scene_set(SMOKE.scene, C.SKILLS, root, SerialExecutor())
    assert (report.built, report.cached) == (4, 2)
    assert {f"{t}/{s}" for t, s in calls} == failed  # only what had not finished
    assert all(_shards(root)[p] == m for p, m in finished.items())  # untouched
    assert len(report.index) == len(C.SKILLS)


def test_a_killed_shard_leaves_nothing_half_written(tmp_path, monkeypatch):
    def killed(layout, folder):
        (Path(folder) / "scene.usda").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(batch, "write_stage", killed)
    with pytest.raises(KeyboardInterrupt):
        batch.build_scene_set(SMOKE.scene, ("grasp_bottle",), tmp_path, SerialExecutor())
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def test_changed_inputs_or_code_rebuild_and_dropped_scenes_are_pruned(tmp_path, monkeypatch):
    two = load_config(["preset=smoke", "scene.n_per_skill=2"]).scene
    root = tmp_path / "scenes"
    batch.build_scene_set(two, ("grasp_bottle",), root, SerialExecutor())
    (root / "grasp_bottle" / ".5.tmp-dead").mkdir()  # left by a hard kill
    report = batch.build_scene_set(SMOKE.scene, ("grasp_bottle",), root, SerialExecutor())
    assert (report.built, report.cached, report.pruned) == (0, 1, 2)
    assert [p.name for p in (root / "grasp_bottle").iterdir()] == ["0"]
    retry = load_config(["preset=smoke", "scene.max_retries=50"]).scene
    assert batch.build_scene_set(retry, ("grasp_bottle",), root, SerialExecutor()).built == 1
    monkeypatch.setattr(batch, "code_fingerprint", lambda paths: "changed-code")
    assert batch.build_scene_set(retry, ("grasp_bottle",), root, SerialExecutor()).built == 1
