"""dvc.yaml against the config and the stage modules, and the whole DAG on smoke via DVC.

The DVC runs happen in a temporary git repository holding a copy of this
working tree (what a fresh clone would have, uncommitted changes included),
with ``params.yaml`` regenerated for the smoke preset.
"""

from __future__ import annotations

import ast
import importlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pipeline.config import flatten, load_params, select
from tests.imports import pipeline_imports
from tests.mlflow_query import runs_of

REPO = Path(__file__).resolve().parent.parent
DVC = Path(sys.executable).with_name("dvc")
DVC_YAML = yaml.safe_load((REPO / "dvc.yaml").read_text())
STAGES = DVC_YAML["stages"]


def _paths(entries) -> dict[str, dict]:
    """dvc.yaml deps/outs entries -> {path: options}."""
    out = {}
    for e in entries:
        path, opts = next(iter(e.items())) if isinstance(e, dict) else (e, {})
        out[path] = opts or {}
    return out


def test_every_stage_file_has_a_dvc_stage_of_at_most_100_lines():
    files = sorted(p.stem for p in (REPO / "stages").glob("*.py") if p.stem != "__init__")
    assert files == sorted(STAGES)
    for name in files:
        assert len((REPO / "stages" / f"{name}.py").read_text().splitlines()) <= 100


@pytest.mark.parametrize("name", sorted(STAGES))
def test_dvc_yaml_agrees_with_the_config_and_the_stage_module(name):
    cfg = load_params(REPO / "params.yaml")
    stage, module = STAGES[name], importlib.import_module(f"stages.{name}")
    assert stage["cmd"] == f"python -m stages.{name}"
    deps = set(_paths(stage["deps"]))
    assert deps == {f"stages/{name}.py", *module.CODE, *module.inputs(cfg)}
    produced = {o for s in STAGES.values() for o in _paths(s["outs"])}  # absent in a fresh clone
    assert all(
        (REPO / d).exists()
        for d in deps
        if not any(d == o or d.startswith(f"{o}/") for o in produced)
    )
    flat = flatten(yaml.safe_load((REPO / "params.yaml").read_text()))
    assert set(stage["params"]) == set(select(flat, module.PARAMS))
    outs = _paths(stage["outs"])
    metrics = cfg.paths.metrics_file(name)
    assert set(outs) == {*module.outputs(cfg), metrics}
    assert outs[metrics] == {"cache": False} and metrics in DVC_YAML["metrics"]


@pytest.mark.parametrize("name", sorted(STAGES))
def test_a_stage_depends_on_every_pipeline_module_it_imports(name):
    code = [Path(c) for c in importlib.import_module(f"stages.{name}").CODE]
    for f in pipeline_imports(f"stages.{name}"):
        if f.name == "__init__.py" and f.parent == Path("pipeline"):
            continue
        assert any(f == c or c in f.parents for c in code), f"stage {name}: CODE misses {f}"


def _code_strings(path: Path) -> list[str]:
    """String literals of a module, docstrings left out."""
    tree = ast.parse(path.read_text())
    docs = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
    }
    return [
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs
    ]


def test_no_code_hard_codes_a_path_that_dvc_yaml_names():
    named = {p for s in STAGES.values() for p in _paths(s["outs"])}
    named |= {str(Path(p).parent) + "/" for p in DVC_YAML["metrics"]}
    for src in [*REPO.glob("stages/*.py"), *REPO.glob("pipeline/**/*.py")]:
        for text in _code_strings(src):
            assert not any(text.startswith(p) for p in named), f"{src} hard-codes {text!r}"


# --- the DAG through DVC, in a temporary repository ---------------------------------------


def _env() -> dict[str, str]:
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("DVC_", "MLFLOW_", "PIPELINE_"))
    }
    env.update(DVC_NO_ANALYTICS="1", MLFLOW_DISABLE_TELEMETRY="true", CI="1")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def sh(repo: Path, *cmd: str) -> str:
    """Run a command in ``repo``; its stdout (the test fails with stderr on a non-zero exit)."""
    p = subprocess.run(cmd, cwd=repo, env=_env(), capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{' '.join(cmd)} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def dvc(repo: Path, *args: str) -> str:
    return sh(repo, str(DVC), *args)


def git_commit(repo: Path, message: str) -> None:
    sh(repo, "git", "add", "-A")
    sh(
        repo,
        "git",
        "-c",
        "user.name=test",
        "-c",
        "user.email=test@example.com",
        "commit",
        "-qm",
        message,
    )


@pytest.fixture(scope="module")
def smoke_repo(tmp_path_factory) -> Path:
    """A copy of the working tree as a git repository, reproduced once on smoke."""
    repo = tmp_path_factory.mktemp("repo")
    listed = (
        subprocess.run(
            ["git", "ls-files", "-co", "--exclude-standard", "-z"],
            cwd=REPO,
            capture_output=True,
            check=True,
        )
        .stdout.decode()
        .split("\0")
    )
    for rel in filter(None, listed):
        if (REPO / rel).is_file():
            (repo / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, repo / rel)
    sh(repo, "git", "init", "-q")
    sh(repo, sys.executable, "-m", "pipeline.config", "--write-params", "preset=smoke")
    git_commit(repo, "smoke copy")
    dvc(repo, "repro")
    git_commit(repo, "reproduced")
    return repo


def test_the_whole_dag_runs_on_smoke_and_a_second_repro_does_nothing(smoke_repo):
    lock = yaml.safe_load((smoke_repo / "dvc.lock").read_text())
    assert set(lock["stages"]) == set(STAGES)
    for out in ("scenes", "rollouts", "frames"):
        assert (smoke_repo / "data" / out / "index.json").is_file()
    assert (smoke_repo / "data/dataset/meta/info.json").is_file()
    shown = json.loads(dvc(smoke_repo, "metrics", "show", "--json"))
    metrics = shown[""]["data"]["metrics/scenes.json"]["data"]
    assert metrics["n_scenes"] == 6
    again = dvc(smoke_repo, "repro")
    assert "Data and pipelines are up to date." in again
    assert "Running stage" not in again


def test_every_stage_is_a_child_run_of_one_pipeline_run(smoke_repo):
    uri = f"sqlite:///{smoke_repo / 'mlruns.db'}"
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("uam-pipeline")
    parents = client.search_runs([exp.experiment_id], "tags.`pipeline.role` = 'pipeline'")
    assert len(parents) == 1 and parents[0].data.tags["pipeline.run_key"].startswith("dvc:")
    runs = runs_of(uri, parents[0].data.tags["pipeline.run_key"])
    assert set(runs) == {"parent", *STAGES}
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD~1"], cwd=smoke_repo, capture_output=True, text=True
    ).stdout.strip()
    for name in STAGES:
        assert runs[name].data.tags["git.commit"] == commit
        assert runs[name].data.tags["mlflow.parentRunId"] == runs["parent"].info.run_id
    assert runs["parent"].data.metrics["plan.n_kept"] >= 5
    assert (
        runs["parent"].data.metrics["export.n_windows"] == runs["render"].data.metrics["n_windows"]
    )
    assert runs["scenes"].data.metrics["n_scenes"] == 6.0


def _changed_after(repo: Path, path: str, old: str, new: str) -> set[str]:
    """The stages ``dvc status`` reports once ``old`` is ``new`` in ``path`` (restored after)."""
    file = repo / path
    text = file.read_text()
    assert old in text
    file.write_text(text.replace(old, new, 1))
    try:
        return set(json.loads(dvc(repo, "status", "--json")))
    finally:
        file.write_text(text)


def test_a_change_reruns_exactly_the_stages_that_depend_on_it(smoke_repo):
    data = {"scenes", "plan", "render", "export"}
    assert _changed_after(smoke_repo, "params.yaml", "n_per_skill: 1", "n_per_skill: 2") == {
        "scenes"
    }
    assert _changed_after(smoke_repo, "params.yaml", "settle: 0.5", "settle: 0.6") == {"plan"}
    assert _changed_after(smoke_repo, "params.yaml", "width: 64", "width: 96") == {
        "render",
        "whole_task",  # the baseline's frames are rendered the same way
    }
    assert _changed_after(smoke_repo, "params.yaml", "vcodec: libsvtav1", "vcodec: h264") == {
        "export",
        "whole_task",  # the baseline's dataset is exported the same way
    }
    assert _changed_after(
        smoke_repo, "params.yaml", "train:\n  steps: 4", "train:\n  steps: 5"
    ) == {"train", "whole_task_train"}  # the same recipe for both policies
    trials = "trials_per_cell: 1"  # evaluation only: the trials, not the data or the policy
    assert _changed_after(smoke_repo, "params.yaml", trials, "trials_per_cell: 2") == {"evaluate"}
    doc = '"""Seeded scene randomiser'
    edited = '"""Seeded  scene randomiser'  # evaluation scenes are drawn with it too
    assert _changed_after(smoke_repo, "pipeline/scene/randomiser.py", doc, edited) == (
        data - {"export"}
    ) | {"missions", "whole_task", "evaluate"}
    seeds = "seeds_per_family: 1"  # mission scenes: their graphs go into the bundle
    assert _changed_after(smoke_repo, "params.yaml", seeds, "seeds_per_family: 2") == {"missions"}
    render = '"""Synchronized offscreen'  # rendering code: never a re-plan (evaluate renders)
    assert _changed_after(smoke_repo, "pipeline/sim/render.py", render, '"""Edited. ') == {
        "render",
        "whole_task",
        "evaluate",
    }
    assert json.loads(dvc(smoke_repo, "status", "--json")) == {}


def test_a_render_change_reruns_render_and_what_follows_and_reuses_scenes_and_plan(smoke_repo):
    file = smoke_repo / "params.yaml"
    text = file.read_text()
    file.write_text(text.replace("width: 64", "width: 48", 1))
    try:
        out = dvc(smoke_repo, "repro")
        ran = {s for s in STAGES if f"Running stage '{s}'" in out}
        assert ran == {"render", "export", "train", "bundle", "whole_task", "whole_task_train",
                       "evaluate"}  # fmt: skip
        info = json.loads((smoke_repo / "data/dataset/meta/info.json").read_text())
        assert info["features"]["observation.images.base"]["shape"][:2] == [64, 48]
    finally:
        file.write_text(text)
        dvc(smoke_repo, "repro")  # back to the committed state (cached outputs are restored)


def test_dvc_exp_run_recomposes_params_with_s_overrides_and_tags_the_experiment(smoke_repo):
    out = dvc(
        smoke_repo, "exp", "run", "-S", "preset=smoke", "-S", "scene.n_per_skill=2", "-n", "two"
    )
    assert "Running stage 'scenes'" in out and "Running stage 'export'" in out
    assert load_params(smoke_repo / "params.yaml").scene.n_per_skill == 2
    shown = json.loads(dvc(smoke_repo, "exp", "show", "--json"))
    exps = [e for rev in shown for e in (rev.get("experiments") or [])]
    [exp] = [e for e in exps if e.get("name") == "two"]
    data = exp["revs"][0]["data"]
    assert data["metrics"]["metrics/scenes.json"]["data"]["n_scenes"] == 12
    uri = f"sqlite:///{smoke_repo / 'mlruns.db'}"
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp_id = client.get_experiment_by_name("uam-pipeline").experiment_id
    [run] = client.search_runs(
        [exp_id], "tags.`dvc.exp_name` = 'two' and tags.`dvc.stage` = 'scenes'"
    )
    assert run.data.params["scene.n_per_skill"] == "2" and run.data.metrics["n_cached"] == 6.0
