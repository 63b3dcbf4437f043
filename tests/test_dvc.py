"""dvc.yaml against the config and the stage modules, and the whole DAG on smoke via DVC.

The DVC runs happen in the session's smoke repository (``smoke_repo``,
:mod:`tests.smoke_dag`): a temporary git repository holding a copy of this
working tree, reproduced once on the smoke preset.  Tests that edit it restore it.
"""

from __future__ import annotations

import ast
import fnmatch
import importlib
import json
import shutil
from pathlib import Path

import pytest
import yaml

from pipeline.config import flatten, load_params, select
from tests.imports import pipeline_imports
from tests.mlflow_query import runs_of
from tests.smoke_dag import dvc, dvc_status

REPO = Path(__file__).resolve().parent.parent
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
    if getattr(module, "ALL_PARAMS", False):  # the gate: every parameter of the file
        assert stage["params"] == [{"params.yaml": None}]
    else:
        assert set(stage["params"]) == set(select(flat, module.PARAMS))
    outs = _paths(stage["outs"])
    metrics, headline = cfg.paths.metrics_file(name), cfg.paths.headline_file(name)
    assert set(outs) == {*module.outputs(cfg), metrics, headline}
    # the gate's file persists: DVC must not delete it before a run that may fail
    want = {"cache": False, "persist": True} if name == "check_params" else {"cache": False}
    assert outs[metrics] == outs[headline] == want
    assert headline in DVC_YAML["metrics"] and metrics not in DVC_YAML["metrics"]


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


# --- the DAG through DVC, in the session's smoke repository (tests/smoke_dag.py) ------------


def test_the_whole_dag_runs_on_smoke_and_a_second_repro_does_nothing(smoke_repo):
    lock = yaml.safe_load((smoke_repo.root / "dvc.lock").read_text())
    assert set(lock["stages"]) == set(STAGES)
    for out in ("scenes", "rollouts", "frames"):
        assert (smoke_repo.root / "data" / out / "index.json").is_file()
    assert (smoke_repo.root / "data/dataset/meta/info.json").is_file()
    shown = json.loads(dvc(smoke_repo.root, "metrics", "show", "--json"))
    files = shown[""]["data"]
    assert sorted(files) == sorted(DVC_YAML["metrics"])  # the headline files only
    assert files["metrics/headline/scenes.json"]["data"]["n_scenes"] == 6
    for name in STAGES:  # each headline file: its stage's HEADLINE figures, from the full file
        module = importlib.import_module(f"stages.{name}")
        full = json.loads((smoke_repo.root / f"metrics/{name}.json").read_text())
        short = files[f"metrics/headline/{name}.json"]["data"]
        assert short and all(full[k] == v for k, v in short.items()), name
        assert len(short) < len(full) or len(full) <= 3, name
        for pattern in getattr(module, "HEADLINE", ()):  # all that the stage computed
            if any(fnmatch.fnmatchcase(k, pattern) for k in full):
                assert any(fnmatch.fnmatchcase(k, pattern) for k in short), (name, pattern)
    again = dvc(smoke_repo.root, "repro")
    assert "Data and pipelines are up to date." in again
    assert "Running stage" not in again


def test_every_stage_is_a_child_run_of_one_pipeline_run(smoke_repo):
    assert smoke_repo.run_key.startswith("dvc:")  # found from the dvc process that ran them
    runs = runs_of(smoke_repo.uri, smoke_repo.run_key)
    tracked = set(STAGES) - {"check_params"}  # the gate only checks params.yaml: no run
    assert set(runs) == {"parent", *tracked}
    for name in tracked:
        assert runs[name].data.tags["git.commit"] == smoke_repo.commit
        assert runs[name].data.tags["mlflow.parentRunId"] == runs["parent"].info.run_id
    assert runs["parent"].data.metrics["plan.n_kept"] >= 5
    assert (
        runs["parent"].data.metrics["export.n_windows"] == runs["render"].data.metrics["n_windows"]
    )
    assert runs["scenes"].data.metrics["n_scenes"] == 6.0


def _changed_after(repo: Path, path: str, old: str, new: str, gate: bool = False) -> set[str]:
    """The stages ``dvc status`` reports once ``old`` is ``new`` in ``path`` (restored after);
    the ``check_params`` gate, which every params.yaml edit changes, only if ``gate``."""
    file = repo / path
    text = file.read_text()
    assert old in text
    file.write_text(text.replace(old, new, 1))
    try:
        changed = set(dvc_status(repo))
    finally:
        file.write_text(text)
    return changed if gate else changed - {"check_params"}


def test_a_change_reruns_exactly_the_stages_that_depend_on_it(smoke_repo):
    data = {"scenes", "plan", "render", "export"}
    assert _changed_after(smoke_repo.root, "params.yaml", "n_per_skill: 1", "n_per_skill: 2") == {
        "scenes"
    }
    assert _changed_after(smoke_repo.root, "params.yaml", "settle: 0.5", "settle: 0.6") == {"plan"}
    settle = _changed_after(smoke_repo.root, "params.yaml", "settle: 0.5", "settle: 0.6", gate=True)
    assert settle == {"check_params", "plan"}  # the gate first, then only what reads the key
    assert _changed_after(smoke_repo.root, "params.yaml", "width: 64", "width: 96") == {
        "render",
        "whole_task",  # the baseline's frames are rendered the same way
        "aggregate",  # and so are the aggregation's rollouts
    }
    assert _changed_after(smoke_repo.root, "params.yaml", "vcodec: libsvtav1", "vcodec: h264") == {
        "export",
        "whole_task",  # the baseline's dataset is exported the same way
        "aggregate",  # and the rollouts are appended the same way
    }
    assert _changed_after(
        smoke_repo.root, "params.yaml", "train:\n  steps: 4", "train:\n  steps: 5"
    ) == {"train", "whole_task_train", "aggregate"}  # one recipe for every policy
    trials = "trials_per_cell: 1"  # evaluation only: the trials, not the data or the policy
    assert _changed_after(smoke_repo.root, "params.yaml", trials, "trials_per_cell: 2") == {
        "evaluate"
    }
    doc = '"""Seeded scene randomiser'
    edited = '"""Seeded  scene randomiser'  # evaluation scenes are drawn with it too
    assert _changed_after(smoke_repo.root, "pipeline/scene/randomiser.py", doc, edited) == (
        data - {"export"}
    ) | {"missions", "whole_task", "aggregate", "evaluate"}
    seeds = "seeds_per_family: 1"  # mission scenes: their graphs go into the bundle
    assert _changed_after(smoke_repo.root, "params.yaml", seeds, "seeds_per_family: 2") == {
        "missions"
    }
    render = '"""Synchronized offscreen'  # rendering code: never a re-plan (evaluate renders)
    assert _changed_after(smoke_repo.root, "pipeline/sim/render.py", render, '"""Edited. ') == {
        "render",
        "whole_task",
        "aggregate",
        "evaluate",
    }
    assert dvc_status(smoke_repo.root) == {}


def _downstream(repo: Path, stages: set[str]) -> set[str]:
    """``stages`` and every stage after them in ``dvc dag``: what ``dvc repro`` would run."""
    edges = [
        tuple(part.strip().strip('"') for part in line.rstrip(";").split("->"))
        for line in dvc(repo, "dag", "--dot").splitlines()
        if "->" in line
    ]
    out, grew = set(stages), True
    while grew:
        new = {b for a, b in edges if a in out} - out
        out, grew = out | new, bool(new)
    return out


RENDER_AND_AFTER = {
    "render", "export", "features", "train", "aggregate", "bundle", "whole_task",
    "whole_task_train", "evaluate",
}  # fmt: skip


def test_a_render_change_reruns_render_and_what_follows_and_reuses_scenes_and_plan(smoke_repo):
    # what DVC finds changed, closed over the DAG's edges (which the dvc.yaml tests above
    # tie to each stage's inputs); the stage tests check a width reaches the dataset
    changed = _changed_after(smoke_repo.root, "params.yaml", "width: 64", "width: 48")
    assert _downstream(smoke_repo.root, changed) == RENDER_AND_AFTER


@pytest.mark.slow
def test_a_render_change_reruns_in_dvc_repro_and_the_dataset_takes_the_width(smoke_repo, tmp_path):
    """The cheap check above, end to end: ``dvc repro`` itself on a copy (about 2 minutes)."""
    repo = tmp_path / "repo"
    shutil.copytree(smoke_repo.root, repo, symlinks=True)
    file = repo / "params.yaml"
    file.write_text(file.read_text().replace("width: 64", "width: 48", 1))
    out = dvc(repo, "repro")
    assert {s for s in STAGES if f"Running stage '{s}'" in out} == {
        "check_params",
        *RENDER_AND_AFTER,
    }
    info = json.loads((repo / "data/dataset/meta/info.json").read_text())
    assert info["features"]["observation.images.base"]["shape"][:2] == [64, 48]


def test_dvc_exp_run_recomposes_params_with_s_overrides_and_tags_the_experiment(smoke_repo):
    # in the workspace, restored after (a --temp copy is a fresh checkout: the numba kernels'
    # caches are not in git, so its evaluate stage compiled them again, about 30 s); an
    # evaluation-only override of the one baseline mission keeps it to one stage and one
    # shard (the cheapest change DVC and the shards can be seen to handle)
    from tests import smoke_dag

    root = smoke_repo.root
    before = json.loads((root / "metrics/evaluate.json").read_text())
    try:
        overrides = ["-S", "preset=smoke", "-S", "eval.missions.baseline_timeout=3.5"]
        out = dvc(root, "exp", "run", *overrides, "-n", "longer")
        assert load_params(root / "params.yaml").eval.missions.baseline_timeout == 3.5
    finally:
        smoke_dag.sh(root, "git", "checkout", "--", ".")
        dvc(root, "checkout", "--force")
    assert "evaluate" not in dvc(root, "status")  # the restored workspace is as it was
    assert {s for s in STAGES if f"Running stage '{s}'" in out} == {"check_params", "evaluate"}
    shown = json.loads(dvc(root, "exp", "show", "--json"))
    exps = [e for rev in shown for e in (rev.get("experiments") or [])]
    [exp] = [e for e in exps if e.get("name") == "longer"]
    data = exp["revs"][0]["data"]
    assert data["params"]["params.yaml"]["data"]["eval"]["missions"]["baseline_timeout"] == 3.5
    after = data["metrics"]["metrics/headline/evaluate.json"]["data"]
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=smoke_repo.uri)
    exp_id = client.get_experiment_by_name("uam-pipeline").experiment_id
    [run] = client.search_runs(
        [exp_id], "tags.`dvc.exp_name` = 'longer' and tags.`dvc.stage` = 'evaluate'"
    )
    assert run.data.params["eval.missions.baseline_timeout"] == "3.5"
    assert after["seconds"] == run.data.metrics["seconds"]  # exp show has this run's metrics
    shards = before["n_built"] + before["n_cached"]  # every other committed shard reused
    assert run.data.metrics["n_built"] == before["n_whole_task"] == 1
    assert run.data.metrics["n_cached"] == shards - 1


def test_a_bad_value_stops_dvc_exp_run_at_the_gate_before_any_output_is_deleted(smoke_repo):
    """DVC deletes a stage's outputs just before running it; the gate runs first (every
    stage depends on it) and fails on the bad value with its one-line error, so the
    workspace keeps every output (train's ``metrics/train.json`` is not even cached)."""
    import subprocess

    from tests import smoke_dag

    root = smoke_repo.root
    kept = ["models/policy", "metrics/train.json", "data/dataset", "models/bundle.tar"]
    before = {rel: (root / rel).stat().st_mtime_ns for rel in kept}
    cmd = [str(smoke_dag.DVC), "exp", "run", "-S", "train.steps=abc"]
    done = subprocess.run(
        cmd, cwd=root, env=smoke_dag.env(), capture_output=True, text=True, timeout=600
    )
    try:
        said = done.stdout + done.stderr
        assert done.returncode != 0, said[-2000:]
        error = "stages.check_params: error: params.yaml: train.steps: expected int, got str 'abc'"
        assert error in said
        assert "Running stage 'train'" not in said
        assert {rel: (root / rel).stat().st_mtime_ns for rel in kept} == before
    finally:
        smoke_dag.sh(root, "git", "checkout", "--", "params.yaml")
    assert "train" not in dvc(root, "status")  # the restored workspace is as it was
    from mlflow import MlflowClient  # the failed experiment is in MLflow, FAILED, with why

    client = MlflowClient(tracking_uri=smoke_repo.uri)
    exp_id = client.get_experiment_by_name("uam-pipeline").experiment_id
    failed = client.search_runs([exp_id], "tags.`pipeline.error` LIKE '%train.steps%'")
    roles = sorted(r.data.tags["pipeline.role"] for r in failed)
    assert roles == ["pipeline", "stage"], [r.data.tags for r in failed]
    for r in failed:
        assert r.info.status == "FAILED" and r.data.tags.get("dvc.exp_name")
        assert r.data.tags["pipeline.error"].startswith("check_params: params.yaml: train.steps")
    parent = next(r for r in failed if r.data.tags["pipeline.role"] == "pipeline")
    assert parent.data.params["train.steps"] == "abc"
    assert "train.steps=abc" in parent.data.tags["params.changed"]


def test_a_misspelt_key_in_dvc_exp_run_gets_a_suggestion(smoke_repo):
    """DVC composes params.yaml with Hydra before any stage; hydra_plugins/uam_overrides
    turns Hydra's "not in struct" into the project's did-you-mean."""
    import subprocess

    from tests import smoke_dag

    root = smoke_repo.root
    before = (root / "params.yaml").read_bytes()
    cmd = [str(smoke_dag.DVC), "exp", "run", "-S", "scene.n_per_skil=3"]
    done = subprocess.run(
        cmd, cwd=root, env=smoke_dag.env(), capture_output=True, text=True, timeout=600
    )
    said = done.stdout + done.stderr
    assert done.returncode != 0, said[-2000:]
    assert "scene.n_per_skil: unknown key (did you mean 'n_per_skill'?)" in said, said[-2000:]
    assert "not in struct" not in said
    assert (root / "params.yaml").read_bytes() == before
