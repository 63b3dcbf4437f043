"""One smoke run of every stage (scenes -> ... -> bundle -> evaluate) for the stage tests."""

from __future__ import annotations

import uuid
from pathlib import Path
from types import SimpleNamespace

import pytest


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory, mlflow_db) -> SimpleNamespace:
    """Each stage's ``main`` run in turn on ``preset=smoke`` in one temporary folder.

    Returns the folder (``root``), the pipeline run id of its MLflow runs and
    the tracking URI.  Tests must not modify what is under ``root``: copy it.
    """
    from stages import (
        bundle,
        evaluate,
        export,
        missions,
        plan,
        render,
        scenes,
        train,
        whole_task,
        whole_task_train,
    )

    root = Path(tmp_path_factory.mktemp("smoke_stages"))
    run_id = f"test-{uuid.uuid4().hex[:10]}"
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(root)
        mp.setenv("MLFLOW_TRACKING_URI", mlflow_db)
        mp.setenv("MLFLOW_DISABLE_TELEMETRY", "true")
        mp.setenv("PIPELINE_RUN_ID", run_id)
        mp.setenv("HF_HUB_OFFLINE", "1")
        mp.delenv("DVC_EXP_NAME", raising=False)
        mp.delenv("DVC_ROOT", raising=False)
        for stage in (scenes, plan, render, export, train, missions, whole_task,
                      whole_task_train, bundle, evaluate):  # fmt: skip
            assert stage.main(["preset=smoke"]) == 0, stage.STAGE
    return SimpleNamespace(root=root, run_id=run_id, uri=mlflow_db)
