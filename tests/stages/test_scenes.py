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


def _one_scene(root: Path):
    report = batch.build_scene_set(SMOKE.scene, ("store_block",), root, SerialExecutor())
    shard = root / report.index[0]["stage"]
    return report, shard


@pytest.mark.parametrize(
    "damage",
    ["truncated", "nan", "extra file", "deleted asset", "old marker"],
)
def test_a_damaged_shard_is_rebuilt_not_reused(tmp_path, damage):
    """The marker lists every file's sha256: any difference rebuilds the shard (and says
    so), where the hash of its inputs alone had it reused."""
    root = tmp_path / "scenes"
    first, stage = _one_scene(root)
    good = {p: p.read_bytes() for p in stage.parent.rglob("*") if p.is_file()}
    marker = json.loads((stage.parent / MARKER).read_text())
    assert set(marker["files"]) == {p.relative_to(stage.parent).as_posix() for p in good} - {MARKER}
    if damage == "truncated":
        stage.write_bytes(stage.read_bytes()[:200])
    elif damage == "nan":
        text = stage.read_text()
        stage.write_text(
            text.replace("double3 xformOp:translate = (", "double3 xformOp:translate = (nan, ", 1)
        )
    elif damage == "extra file":
        (stage.parent / "stray.txt").write_text("x")
    elif damage == "deleted asset":
        next((stage.parent / "assets").iterdir()).unlink()
    else:  # a marker written before the digests existed
        del marker["files"]
        (stage.parent / MARKER).write_text(json.dumps(marker))
    report = batch.build_scene_set(SMOKE.scene, ("store_block",), root, SerialExecutor())
    assert (report.built, report.cached, report.repaired) == (1, 0, 1)
    now = {p: p.read_bytes() for p in stage.parent.rglob("*") if p.is_file()}
    assert now == good  # rebuilt to the same bytes
    assert report.index == first.index
    again = batch.build_scene_set(SMOKE.scene, ("store_block",), root, SerialExecutor())
    assert (again.built, again.cached, again.repaired) == (0, 1, 0)


def test_a_forced_run_rebuilds_every_shard_of_its_stage(tmp_path, monkeypatch):
    from pipeline.infra import shards

    root = tmp_path / "scenes"
    _one_scene(root)
    monkeypatch.setenv(shards.REBUILD_ENV, "plan,render")  # other stages: reused here
    assert batch.build_scene_set(SMOKE.scene, ("store_block",), root, SerialExecutor()).built == 0
    monkeypatch.setenv(shards.REBUILD_ENV, "render,scenes")
    assert batch.build_scene_set(SMOKE.scene, ("store_block",), root, SerialExecutor()).built == 1
    monkeypatch.delenv(shards.REBUILD_ENV)
    monkeypatch.setattr(shards, "dvc_ancestor", lambda: (1, "0", ["dvc", "repro", "--force"]))
    assert shards.forced_rebuild("scenes")
    assert batch.build_scene_set(SMOKE.scene, ("store_block",), root, SerialExecutor()).built == 1
    monkeypatch.setattr(shards, "dvc_ancestor", lambda: (1, "0", ["dvc", "repro", "plan"]))
    assert not shards.forced_rebuild("scenes")
    monkeypatch.setattr(shards, "dvc_ancestor", lambda: None)
    assert not shards.forced_rebuild("scenes")


def test_the_plan_stage_keys_on_the_scene_files_not_on_their_inputs(tmp_path):
    """Two scene shards with the same inputs but other bytes give other plan keys."""
    from pipeline.sim.rollouts import rollout_jobs

    root = tmp_path / "scenes"
    report, _ = _one_scene(root)
    planner = SMOKE.planner
    key = rollout_jobs(report.index, root, tmp_path / "r", planner)[0].hash
    entry = dict(report.index[0])
    assert rollout_jobs([entry], root, tmp_path / "r", planner)[0].hash == key
    entry["content"] = "0" * 16  # other scene bytes, same inputs and input hash
    assert rollout_jobs([entry], root, tmp_path / "r", planner)[0].hash != key
