"""Fixtures shared by the workflow tests (tracking, stages, DVC, compare); only the bundle
cache's location is autouse (a session folder, not the user's ``~/.cache``)."""

from __future__ import annotations

import shutil
import tempfile
import uuid
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests import smoke_dag

_SMOKE: dict = {}  # the background build of the smoke DAG: its process and folder


def pytest_collection_finish(session):
    """Start building the smoke DAG as soon as the collected tests are known, if one of
    them needs it: the tests that do not need it run on the other core meanwhile."""
    if any("smoke_repo" in getattr(item, "fixturenames", ()) for item in session.items):
        folder = Path(tempfile.mkdtemp(prefix="uam-smoke-dag-"))
        _SMOKE.update(folder=folder, proc=smoke_dag.start(folder))


def pytest_sessionfinish(session):
    proc, folder = _SMOKE.pop("proc", None), _SMOKE.pop("folder", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session", autouse=True)
def bundle_cache(tmp_path_factory):
    """Bundle tars are extracted into a folder of this test session."""
    import os

    folder = tmp_path_factory.mktemp("bundle_cache")
    old = os.environ.get("UAM_BUNDLE_CACHE")
    os.environ["UAM_BUNDLE_CACHE"] = str(folder)
    yield folder
    if old is None:
        os.environ.pop("UAM_BUNDLE_CACHE", None)
    else:
        os.environ["UAM_BUNDLE_CACHE"] = old


@pytest.fixture(scope="session")
def mlflow_db(tmp_path_factory) -> str:
    """One sqlite MLflow backend for the session (creating one costs about 2 s)."""
    return f"sqlite:///{tmp_path_factory.mktemp('mlflow') / 'mlruns.db'}"


@pytest.fixture
def tracked(monkeypatch, mlflow_db) -> str:
    """Point tracking at the session backend with a fresh pipeline run id; returns the id."""
    run_id = f"test-{uuid.uuid4().hex[:10]}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_db)
    monkeypatch.setenv("MLFLOW_DISABLE_TELEMETRY", "true")
    monkeypatch.setenv("PIPELINE_RUN_ID", run_id)
    monkeypatch.delenv("DVC_EXP_NAME", raising=False)
    monkeypatch.delenv("DVC_ROOT", raising=False)
    return run_id


@pytest.fixture(scope="session")
def smoke_repo(tmp_path_factory) -> SimpleNamespace:
    """The smoke DAG reproduced once through ``dvc repro`` (:mod:`tests.smoke_dag`).

    ``root`` (the repository), ``uri`` (its MLflow backend), ``run_key`` (the
    pipeline run of that ``dvc repro``), ``commit`` (the commit it ran at).  A test
    that edits the repository restores it before it ends; one that needs to keep
    its changes copies the repository first.  It was started in the background when the
    tests were collected (``pytest_collection_finish``); this waits for it.
    """
    if "proc" not in _SMOKE:
        return smoke_dag.build(tmp_path_factory.mktemp("smoke_repo"))
    return smoke_dag.finish(_SMOKE["proc"], _SMOKE["folder"])
