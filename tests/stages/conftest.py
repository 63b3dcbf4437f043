"""The stage tests read the one smoke DAG of the session (``smoke_repo``, tests/conftest.py)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest


@pytest.fixture(scope="session")
def smoke_run(smoke_repo) -> SimpleNamespace:
    """Every stage run by ``dvc repro`` on ``preset=smoke`` in one temporary repository.

    ``root`` is the folder, ``run_key`` the pipeline run of its MLflow runs and
    ``uri`` the tracking URI.  Tests must not modify what is under ``root``: copy it.
    """
    return smoke_repo
