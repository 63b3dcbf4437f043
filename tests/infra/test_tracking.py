"""MLflow tracking, checked by querying the backend afterwards (not by trusting the calls)."""

from __future__ import annotations

import os

import pytest

from pipeline.config import config_hash, flatten, load_config, to_dict
from pipeline.infra import tracking
from tests.mlflow_query import runs_of

CFG = load_config(["preset=smoke"])


def test_one_parent_per_pipeline_run_and_one_tagged_child_per_stage(tracked, mlflow_db, tmp_path):
    with tracking.stage_run("scenes", CFG, ("scene", "task.skills")) as run:
        run.log_metrics({"n_scenes": 6, "ok": True, "label": "not a number"})
        (tmp_path / "stats.json").write_text("{}")
        run.log_artifact(tmp_path / "stats.json")
    with tracking.stage_run("demo", CFG, ("demo",)) as run:
        run.log_metrics({"tracking_rms_m": 0.08})
    runs = runs_of(mlflow_db, f"run:{tracked}")
    assert set(runs) == {"parent", "scenes", "demo"}
    parent, scenes = runs["parent"], runs["scenes"]
    for child in (scenes, runs["demo"]):
        assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
        assert child.info.status == "FINISHED"
    tags = scenes.data.tags
    assert tags["dvc.stage"] == "scenes" and tags["pipeline.role"] == "stage"
    assert tags["config.hash"] == config_hash(CFG) == parent.data.tags["config.hash"]
    assert len(tags["git.commit"]) == 40 and tags["preset"] == "smoke"
    assert "dvc.exp_name" not in tags
    assert scenes.data.params == {
        "scene.n_per_skill": "1",
        "scene.first_seed": "0",
        "scene.seed_stride": "100000",
        "scene.max_retries": "100",
        "task.skills": str(list(CFG.task.skills)),
    }
    assert scenes.data.metrics == {"n_scenes": 6.0, "ok": 1.0}
    ran = {k: v for k, v in parent.data.metrics.items() if k.startswith(("scenes.", "demo."))}
    assert ran == {  # the rest: this checkout's metrics files of stages that did not run
        "scenes.n_scenes": 6.0,
        "scenes.ok": 1.0,
        "demo.tracking_rms_m": 0.08,
    }
    assert parent.data.params["render.width"] == "64"  # the whole config on the parent
    assert parent.info.status == "FINISHED"
    from mlflow import MlflowClient

    client = MlflowClient(mlflow_db)
    names = [a.path for a in client.list_artifacts(scenes.info.run_id)]
    assert names == ["stats.json"]
    location = client.get_experiment(scenes.info.experiment_id).artifact_location
    assert location == tracking.artifact_location(mlflow_db, CFG)  # beside the database


def test_a_failing_stage_marks_its_run_and_the_pipeline_run_failed(tracked, mlflow_db):
    with pytest.raises(RuntimeError, match="boom"), tracking.stage_run("scenes", CFG, ()):
        raise RuntimeError("boom")
    runs = runs_of(mlflow_db, f"run:{tracked}")
    assert runs["scenes"].info.status == "FAILED" and runs["parent"].info.status == "FAILED"
    for run in (runs["scenes"], runs["parent"]):
        assert run.data.tags[tracking.ERROR_TAG] == "scenes: RuntimeError: boom"


def test_a_refused_params_file_is_a_failed_run_with_its_error(tracked, mlflow_db):
    import yaml

    from pipeline.config import params_text

    raw = yaml.safe_load(params_text(["preset=smoke"]))
    raw["train"]["steps"] = "abc"
    parent = tracking.record_refused_params("check_params", raw, "train.steps: expected int")
    runs = runs_of(mlflow_db, f"run:{tracked}")
    assert runs["parent"].info.run_id == parent
    for run in (runs["check_params"], runs["parent"]):
        assert run.info.status == "FAILED"
        assert run.data.tags[tracking.ERROR_TAG] == "check_params: train.steps: expected int"
    assert runs["parent"].data.params["train.steps"] == "abc"
    assert runs["parent"].data.tags["preset"] == "smoke"
    raw["tracking"]["enabled"] = False  # tracking off, or a bad tracking section: no run
    assert tracking.record_refused_params("check_params", raw, "x") is None
    raw["tracking"] = {"enabled": "yes"}
    assert tracking.record_refused_params("check_params", raw, "x") is None
    assert tracking.record_refused_params("check_params", ["not", "a", "mapping"], "x") is None


def test_the_dvc_experiment_name_is_a_tag_and_keys_the_pipeline_run(
    tracked, mlflow_db, monkeypatch
):
    monkeypatch.delenv("PIPELINE_RUN_ID")
    monkeypatch.setenv("DVC_EXP_NAME", f"exp-{tracked}")
    monkeypatch.setenv("DVC_EXP_BASELINE_REV", "abc")
    assert tracking.run_key() == f"exp:exp-{tracked}:abc"
    with tracking.stage_run("scenes", CFG, ()):
        pass
    runs = runs_of(mlflow_db, f"exp:exp-{tracked}:abc")
    assert runs["scenes"].data.tags["dvc.exp_name"] == f"exp-{tracked}"
    assert runs["parent"].info.run_name == f"exp-{tracked}"


def test_the_default_backend_is_sqlite_at_an_absolute_path_under_the_repo(monkeypatch, tmp_path):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    monkeypatch.setenv("DVC_ROOT", str(tmp_path))
    assert tracking.tracking_uri(CFG) == f"sqlite:///{tmp_path}/mlruns.db"
    uri = tracking.tracking_uri(CFG)
    assert tracking.artifact_location(uri, CFG) == (tmp_path / "mlartifacts").as_uri()
    assert tracking.artifact_location("http://127.0.0.1:5000", CFG) is None
    monkeypatch.delenv("DVC_ROOT")
    monkeypatch.chdir(tmp_path)
    assert tracking.tracking_uri(CFG).startswith("sqlite:////")


@pytest.mark.parametrize(
    ("uri", "message"),
    [
        ("./mlruns", "file store is refused"),
        ("file:///tmp/mlruns", "file store is refused"),
        ("sqlite:///mlruns.db", "must be absolute"),
    ],
)
def test_the_file_store_and_relative_sqlite_paths_are_refused(monkeypatch, uri, message):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    with pytest.raises(tracking.TrackingError, match=message):
        tracking.tracking_uri(CFG)


def test_the_run_key_prefers_the_explicit_id_then_the_experiment(monkeypatch):
    monkeypatch.setenv("PIPELINE_RUN_ID", "r1")
    monkeypatch.setenv("DVC_EXP_NAME", "e1")
    assert tracking.run_key() == "run:r1"
    monkeypatch.delenv("PIPELINE_RUN_ID")
    monkeypatch.delenv("DVC_EXP_NAME")
    assert tracking.run_key().startswith("solo:")  # pytest is not run by dvc


def test_tracking_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = load_config(["preset=smoke", "tracking.enabled=false"])
    with tracking.stage_run("scenes", cfg, ()) as run:
        run.log_metrics({"x": 1})
    assert not os.listdir(tmp_path)


def test_telemetry_and_analytics_are_off_once_tracking_starts(monkeypatch):
    monkeypatch.delenv("MLFLOW_DISABLE_TELEMETRY", raising=False)
    monkeypatch.delenv("DVC_NO_ANALYTICS", raising=False)
    tracking.set_env_defaults()
    assert (
        os.environ["MLFLOW_DISABLE_TELEMETRY"] == "true" and os.environ["DVC_NO_ANALYTICS"] == "1"
    )


def test_runs_of_a_killed_stage_are_set_killed_when_the_next_stage_starts(tracked, mlflow_db):
    """A stage killed with SIGKILL cannot end its run; the next stage on this host finds it
    RUNNING with a dead process and sets it and its pipeline run KILLED, no other run."""
    import signal
    import subprocess
    import sys
    import time

    from mlflow import MlflowClient

    script = (
        "import time\n"
        "from pipeline.config import load_config\n"
        "from pipeline.infra import tracking\n"
        "with tracking.stage_run('plan', load_config(['preset=smoke']), ()):\n"
        "    print('started', flush=True)\n"
        "    time.sleep(600)\n"
    )
    env = {**os.environ, "PIPELINE_RUN_ID": f"{tracked}-killed"}
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"started"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    time.sleep(0.1)
    killed = runs_of(mlflow_db, f"run:{tracked}-killed")
    assert {r.info.status for r in killed.values()} == {"RUNNING"}
    assert killed["plan"].data.tags[tracking.PID_TAG] == str(proc.pid)
    with tracking.stage_run("scenes", CFG, ()):
        pass
    client = MlflowClient(mlflow_db)
    for run in killed.values():
        assert client.get_run(run.info.run_id).info.status == "KILLED"
    mine = runs_of(mlflow_db, f"run:{tracked}")
    assert {r.info.status for r in mine.values()} == {"FINISHED"}
    assert mine["scenes"].data.tags[tracking.PID_TAG] == str(os.getpid())


def test_the_stages_dvc_skipped_have_their_metrics_files_logged_on_the_parent(
    tracked, mlflow_db, tmp_path, monkeypatch
):
    import json

    monkeypatch.chdir(tmp_path)
    (tmp_path / "metrics").mkdir()
    (tmp_path / "metrics" / "plan.json").write_text(json.dumps({"yield": 0.9, "note": "x"}))
    (tmp_path / "metrics" / "render.json").write_text(json.dumps({"n_windows": 40}))
    (tmp_path / "metrics" / "scenes.json").write_text(json.dumps({"n_scenes": 99}))
    (tmp_path / "metrics" / "broken.json").write_text("{")
    with tracking.stage_run("scenes", CFG, ()) as run:
        run.log_metrics({"n_scenes": 6})
    runs = runs_of(mlflow_db, f"run:{tracked}")
    parent = runs["parent"]
    assert parent.data.tags["pipeline.cached_stages"] == "plan,render"  # scenes ran
    assert parent.data.metrics == {
        "plan.yield": 0.9,
        "render.n_windows": 40.0,
        "scenes.n_scenes": 6.0,
    }


def test_params_changed_names_what_differs_from_the_committed_params(tmp_path):
    import subprocess

    import yaml

    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(to_dict(CFG)))
    env = {
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@x",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@x",
        "PATH": os.environ["PATH"],
    }
    subprocess.run(["git", "add", "params.yaml"], cwd=tmp_path, check=True)
    subprocess.run(["git", "commit", "-qm", "p"], cwd=tmp_path, check=True, env=env)
    assert tracking.changed_params(flatten(to_dict(CFG)), tmp_path) == ""
    other = flatten(to_dict(load_config(["preset=smoke", "train.steps=7", "scene.n_per_skill=2"])))
    assert tracking.changed_params(other, tmp_path) == "scene.n_per_skill=2; train.steps=7"
    assert tracking.changed_params(other, tmp_path / "nowhere") == ""
