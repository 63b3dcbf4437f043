"""Fixtures shared by the workflow tests (tracking, stages, DVC, compare); only the bundle
cache's location is autouse (a session folder, not the user's ``~/.cache``)."""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests import smoke_dag, warm_kernels

SMOKE_DIR = "UAM_TEST_SMOKE_DAG_DIR"  # the folder every test process of a run shares
_SMOKE: dict = {}  # this process's part: the build it started, whether it made the folder


def pytest_configure(config):
    """One folder for the run's smoke DAG, made by the first pytest process (the only one,
    or pytest-xdist's controller, whose workers inherit the variable).  With workers and a
    clean tree the numba kernels are compiled once first (:mod:`tests.warm_kernels`)."""
    if SMOKE_DIR not in os.environ:
        os.environ[SMOKE_DIR] = tempfile.mkdtemp(prefix="uam-smoke-dag-")
        _SMOKE["owner"] = True
        if getattr(config.option, "numprocesses", None) and not warm_kernels.cached():
            seconds = warm_kernels.warm_in_a_process()
            print(f"numba kernels compiled once for every test process ({seconds:.0f} s)")


def _needs_smoke(item) -> bool:
    return "smoke_repo" in getattr(item, "fixturenames", ())


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(items):
    """With pytest-xdist the tests that need the smoke DAG run on one worker, in order
    (some edit the repository and restore it); every other module's tests run together on
    one worker, so a module's fixtures (a demo run, a built bundle, paired episodes) are
    built once, not once on each worker that drew one of its tests."""
    for item in items:
        group = "smoke_dag" if _needs_smoke(item) else item.nodeid.split("::", 1)[0]
        item.add_marker(pytest.mark.xdist_group(group))


def pytest_collection_finish(session):
    """Start building the smoke DAG as soon as the collected tests are known, if one of
    them needs it: the tests that do not need it run on the other core meanwhile."""
    if any(map(_needs_smoke, session.items)):
        _SMOKE["proc"] = smoke_dag.start(Path(os.environ[SMOKE_DIR]))


def pytest_sessionfinish(session):
    """The build this process started is waited for (another worker may need it) unless
    the run was interrupted."""
    proc = _SMOKE.pop("proc", None)
    if proc is not None and proc.poll() is None:
        if session.shouldstop or session.shouldfail:
            proc.kill()
        proc.wait()


def pytest_unconfigure(config):
    """The folder goes with the process that made it."""
    if _SMOKE.pop("owner", False):
        shutil.rmtree(os.environ.pop(SMOKE_DIR), ignore_errors=True)


@pytest.fixture(scope="session", autouse=True)
def bundle_cache(tmp_path_factory):
    """Bundle tars are extracted into a folder of this test session."""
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
    folder = Path(os.environ[SMOKE_DIR])
    if not (folder / smoke_dag.CLAIM).is_dir():  # not started at collection
        return smoke_dag.build(tmp_path_factory.mktemp("smoke_repo"))
    return smoke_dag.finish(folder)
