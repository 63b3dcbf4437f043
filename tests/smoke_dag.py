"""The smoke DAG, reproduced once per test session through DVC in a temporary repository.

The repository holds a copy of this working tree (what a fresh clone would have,
uncommitted changes included) with ``params.yaml`` regenerated for the smoke
preset; ``dvc repro`` runs every stage there as a user's ``make repro`` would.
The stage tests read its outputs and MLflow runs, and the DVC tests edit and
re-run it (restoring what they change): one build serves both.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

REPO = Path(__file__).resolve().parent.parent
DVC = Path(sys.executable).with_name("dvc")


def env() -> dict[str, str]:
    """The environment of a user's shell: none of the test process's DVC, MLflow or run ids."""
    out = {
        k: v for k, v in os.environ.items() if not k.startswith(("DVC_", "MLFLOW_", "PIPELINE_"))
    }
    out.update(DVC_NO_ANALYTICS="1", MLFLOW_DISABLE_TELEMETRY="true", CI="1", HF_HUB_OFFLINE="1")
    out["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{out.get('PATH', '')}"
    return out


def sh(repo: Path, *cmd: str) -> str:
    """Run a command in ``repo``; its stdout (fails with stderr on a non-zero exit)."""
    p = subprocess.run(cmd, cwd=repo, env=env(), capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, f"{' '.join(cmd)} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def dvc(repo: Path, *args: str) -> str:
    return sh(repo, str(DVC), *args)


def dvc_status(repo: Path) -> dict:
    """What ``dvc status --json`` prints in ``repo``, through DVC's own API in this process:
    the same ``Repo.status`` the command calls, under the same repository lock, without the
    command's 2 s of start-up.  In ``repo`` as the command is (DVC names a stage from the
    working directory: ``scenes`` there, ``../repo/dvc.yaml:scenes`` from beside it)."""
    from dvc.repo import Repo, lock_repo  # lazy: DVC, only for the tests that read status

    with contextlib.chdir(repo), Repo(".") as r, lock_repo(r):
        return r.status()


# fixed dates: the same tree and message give the same commit id in every copy, so two
# copies' outputs that record the commit (the bundle's manifest) can be compared
GIT_DATES = {
    "GIT_AUTHOR_DATE": "2026-01-01T00:00:00Z",
    "GIT_COMMITTER_DATE": "2026-01-01T00:00:00Z",
}


def git_commit(repo: Path, message: str) -> None:
    sh(repo, "git", "add", "-A")
    sh(
        repo,
        "env",
        *(f"{k}={v}" for k, v in GIT_DATES.items()),
        "git",
        "-c",
        "user.name=test",
        "-c",
        "user.email=t@example.com",
        "commit",
        "-qm",
        message,
    )


def copy_working_tree(dst: Path) -> None:
    """The files git tracks or would track (untracked, not ignored), as they are now.

    Numba's on-disk kernels compiled so far in this session come along: they are keyed
    by the source's size and modification time, which the copy keeps, so the stages in
    the copy load them instead of compiling again (about 25 s on smoke).  DVC does not
    hash them (``.dvcignore`` leaves ``__pycache__`` out).
    """
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"],
        cwd=REPO,
        capture_output=True,
        check=True,
    ).stdout.decode()
    for rel in filter(None, listed.split("\0")):
        if (REPO / rel).is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, dst / rel)
    for kernel in REPO.glob("pipeline/**/__pycache__/*.nb[ic]"):
        (dst / kernel.relative_to(REPO)).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(kernel, dst / kernel.relative_to(REPO))


def pipeline_run_key(uri: str) -> str:
    """The run key of the one pipeline (parent) run in the backend ``uri``."""
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name("uam-pipeline")
    parents = client.search_runs([exp.experiment_id], "tags.`pipeline.role` = 'pipeline'")
    assert len(parents) == 1, [p.data.tags for p in parents]
    return parents[0].data.tags["pipeline.run_key"]


def build(repo: Path) -> SimpleNamespace:
    """Copy, commit, ``dvc repro`` on smoke, commit again; the repository and its MLflow run.

    ``root`` is the repository, ``uri`` its MLflow backend, ``run_key`` the key of
    the pipeline run that ``dvc repro`` made, ``commit`` the commit it ran at.
    """
    copy_working_tree(repo)
    sh(repo, "git", "init", "-q")
    sh(repo, sys.executable, "-m", "pipeline.config", "--write-params", "preset=smoke")
    git_commit(repo, "smoke copy")
    commit = sh(repo, "git", "rev-parse", "HEAD").strip()
    dvc(repo, "repro")
    git_commit(repo, "reproduced")
    uri = f"sqlite:///{repo / 'mlruns.db'}"
    return SimpleNamespace(root=repo, uri=uri, run_key=pipeline_run_key(uri), commit=commit)


RESULT = "smoke_dag.json"  # beside the repository: what a background build returns
FAILED = "smoke_dag.failed"  # written instead when the build raised
LOG = "smoke_dag.log"
CLAIM = "claimed"  # the first test process to create it starts the build


def start(folder: Path) -> subprocess.Popen | None:
    """:func:`build` into ``folder/repo`` in a background process (``python -m
    tests.smoke_dag``), so the tests that do not need the DAG run meanwhile.  Only the
    first caller for ``folder`` starts it (the pytest-xdist workers share the folder);
    the others get None and wait with :func:`finish` all the same."""
    try:
        (folder / CLAIM).mkdir()
    except FileExistsError:
        return None
    cmd = [sys.executable, "-m", "tests.smoke_dag", str(folder)]
    with (folder / LOG).open("w") as log:
        return subprocess.Popen(cmd, cwd=REPO, env=env(), stdout=log, stderr=subprocess.STDOUT)


def finish(folder: Path, timeout_s: float = 3600.0) -> SimpleNamespace:
    """Wait for the build :func:`start` began in ``folder``; its result, or its log's end
    as the error."""
    end = time.monotonic() + timeout_s
    while not (folder / RESULT).is_file():
        if (folder / FAILED).is_file() or time.monotonic() > end:
            tail = (folder / LOG).read_text(errors="replace")[-6000:]
            raise RuntimeError(f"the smoke DAG's build failed or timed out:\n{tail}")
        time.sleep(1.0)
    done = json.loads((folder / RESULT).read_text())
    return SimpleNamespace(**{**done, "root": Path(done["root"])})


if __name__ == "__main__":
    out = Path(sys.argv[1])
    try:
        built = build(out / "repo")
    except BaseException:
        (out / FAILED).touch()
        raise
    record = {**vars(built), "root": str(built.root)}
    (out / f".{RESULT}.tmp").write_text(json.dumps(record))
    (out / f".{RESULT}.tmp").rename(out / RESULT)
