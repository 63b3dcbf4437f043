"""MLflow tracking: one parent run per pipeline run, one child run per DVC stage.

The only module that imports ``mlflow`` (lazily, inside functions).

- Backend: ``MLFLOW_TRACKING_URI`` if set, else ``sqlite:///<root>/<tracking.db>``
  where ``<root>`` is ``DVC_ROOT`` (DVC sets it to the main repository even
  for ``dvc exp run --queue`` runs in a temporary copy) or the working folder.
  MLflow's file store and relative sqlite paths are refused.  Artifacts go
  beside the database, to ``<its folder>/<tracking.artifacts>/``.
- The parent run is found or created by a *pipeline run key*:
  ``PIPELINE_RUN_ID`` (``make repro`` sets one per invocation), else the DVC
  experiment (``DVC_EXP_NAME``), else the ``dvc`` process that runs the stage
  (its pid and start time, from ``/proc``), else a fresh id.
- Tags on both: ``pipeline.role`` (``pipeline`` or ``stage``), ``dvc.stage``
  (child), ``git.commit``, ``config.hash``, ``dvc.exp_name`` (when there is
  one), ``preset``, ``pipeline.run_key``.
  The child's params are the config keys the stage reads (``params``: dotted
  prefixes, expanding to the same keys as its ``params:`` in dvc.yaml); the
  parent's are the whole flattened config.  Stage metrics are also logged on
  the parent as ``<stage>.<metric>``.
- A stage DVC finds up to date runs no code and logs nothing, so when a stage ends, the
  metrics files of the stages without a child run in this pipeline run (``<metrics>/*.json``:
  what DVC kept) are logged on the parent as ``<stage>.<metric>`` and named in its tag
  ``pipeline.cached_stages``: a ``dvc exp run`` that reruns one stage has every figure.
  ``params.changed`` tags both runs with the params that differ from the committed
  ``params.yaml`` (``git show HEAD:params.yaml``; what an experiment changed).
- A failed stage ends both runs FAILED with the tag ``pipeline.error`` (``<stage>: <Type>:
  <message>``); a ``params.yaml`` the ``check_params`` gate refuses is recorded as a FAILED
  parent run with a FAILED ``check_params`` child (:func:`record_refused_params`), so a
  failed ``dvc exp run`` is in the experiment list too.
- Each stage run also records its process (``process.host``, ``process.pid``,
  ``process.start``: the start time from ``/proc``).  A killed stage cannot end its run, so
  at the start of every stage the RUNNING stage runs of this host whose process is gone are
  set KILLED, and so are their RUNNING parents.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlparse

import yaml

from pipeline.config import Config, ConfigError, config_hash, flatten, select, to_dict
from pipeline.config.schema import TrackingConfig
from pipeline.config.validate import build
from pipeline.infra.proc import dvc_ancestor, start_time

ENV_DEFAULTS = {"MLFLOW_DISABLE_TELEMETRY": "true", "DVC_NO_ANALYTICS": "1"}
RUN_KEY_TAG = "pipeline.run_key"
ROLE_TAG = "pipeline.role"  # "pipeline" on parent runs, "stage" on child runs
HOST_TAG, PID_TAG, START_TAG = "process.host", "process.pid", "process.start"
ERROR_TAG = "pipeline.error"  # on FAILED runs: "<stage>: <what failed>", one line


class TrackingError(RuntimeError):
    """A tracking set-up problem (backend URI, experiment)."""


def set_env_defaults() -> None:
    """Turn MLflow telemetry and DVC analytics off unless the caller chose otherwise."""
    for key, value in ENV_DEFAULTS.items():
        os.environ.setdefault(key, value)


def repo_root() -> Path:
    """The repository the pipeline runs for: ``DVC_ROOT`` or the working folder."""
    return Path(os.environ.get("DVC_ROOT") or os.getcwd()).resolve()


def tracking_uri(cfg: Config, root: Path | None = None) -> str:
    """The backend URI (see the module doc); raises :class:`TrackingError` for a refused one."""
    return _uri(cfg.tracking.db, root or repo_root())


def _uri(db: str, root: Path) -> str:
    uri = os.environ.get("MLFLOW_TRACKING_URI") or f"sqlite:///{(root / db).resolve()}"
    check_uri(uri)
    return uri


def check_uri(uri: str) -> None:
    """Refuse MLflow's file store and relative sqlite paths (they break under exp queues)."""
    scheme = urlparse(uri).scheme
    if scheme in ("", "file"):
        raise TrackingError(
            f"tracking URI {uri!r}: MLflow's file store is refused; use sqlite:///<absolute path>"
        )
    if scheme == "sqlite" and not uri.startswith("sqlite:////"):
        raise TrackingError(
            f"tracking URI {uri!r}: the sqlite path must be absolute (sqlite:////...)"
        )


def git_commit(root: Path) -> str:
    """``git rev-parse HEAD`` in ``root``, or ``"unknown"`` outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def run_key() -> str:
    """The pipeline run this process belongs to (see the module doc)."""
    if os.environ.get("PIPELINE_RUN_ID"):
        return f"run:{os.environ['PIPELINE_RUN_ID']}"
    if os.environ.get("DVC_EXP_NAME"):
        return f"exp:{os.environ['DVC_EXP_NAME']}:{os.environ.get('DVC_EXP_BASELINE_REV', '')}"
    dvc = dvc_ancestor()
    return f"dvc:{os.uname().nodename}:{dvc[0]}:{dvc[1]}" if dvc else f"solo:{uuid.uuid4().hex}"


@dataclass
class StageRun:
    """Logging handle of one stage's child run (and its parent)."""

    client: object
    run_id: str
    parent_id: str
    stage: str

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        """Numeric metrics on the child run, and as ``<stage>.<name>`` on the parent.

        With ``step`` (a training curve), only on the child run, at that step.
        """
        from mlflow.entities import Metric  # lazy: mlflow, only on this path

        now = _now_ms()
        numeric = {k: float(v) for k, v in metrics.items() if _is_number(v)}
        child = [Metric(k, v, now, step or 0) for k, v in numeric.items()]
        self.client.log_batch(self.run_id, metrics=child)
        if step is None:
            parent = [Metric(f"{self.stage}.{k}", v, now, 0) for k, v in numeric.items()]
            self.client.log_batch(self.parent_id, metrics=parent)

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        """A small file (stats, plots, sample images) on the child run."""
        self.client.log_artifact(self.run_id, str(path), artifact_path)


class NullRun:
    """Stand-in when ``tracking.enabled`` is false: every call is a no-op."""

    run_id = parent_id = ""

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        pass

    def log_artifact(self, path, artifact_path=None) -> None:
        pass


@contextlib.contextmanager
def stage_run(stage: str, cfg: Config, params: Sequence[str]) -> Iterator[StageRun | NullRun]:
    """A child run of the pipeline's parent run for ``stage``; FAILED if the body raises."""
    if not cfg.tracking.enabled:
        yield NullRun()
        return
    set_env_defaults()
    from mlflow import MlflowClient  # lazy: mlflow, only on this path

    root = repo_root()
    uri = tracking_uri(cfg, root)
    client = MlflowClient(tracking_uri=uri)
    exp_id = _experiment(client, cfg.tracking, uri)
    reap_stale_runs(client, exp_id)
    flat = flatten(to_dict(cfg))
    tags = _tags(flat, cfg.preset, cfg)
    parent = _parent(client, exp_id, tags, flat, cfg.preset)
    child_tags = {**tags, ROLE_TAG: "stage", "dvc.stage": stage, "mlflow.parentRunId": parent}
    child_tags.update(process_tags())
    stage_params = select(flat, params)
    child_tags["stage.config_hash"] = config_hash(stage_params)
    run = client.create_run(exp_id, tags=child_tags, run_name=stage).info.run_id
    _log_params(client, run, stage_params)
    client.update_run(parent, status="RUNNING")
    try:
        yield StageRun(client, run, parent, stage)
    except BaseException as exc:
        error = one_line(exc)
        for rid in (run, parent):
            client.set_tag(rid, ERROR_TAG, f"{stage}: {error}")
            client.set_terminated(rid, "FAILED")
        raise
    client.set_terminated(run, "FINISHED")
    log_cached_stages(client, exp_id, parent, Path(cfg.paths.metrics))
    client.set_terminated(parent, "FINISHED")


def record_refused_params(stage: str, raw, error: str) -> str | None:
    """A FAILED pipeline run (and ``stage``'s child run) for a params file the schema
    refused, so a failed ``dvc exp run`` shows in MLflow with its error; the parent's id.

    ``raw`` is the file's parsed YAML.  Its own ``tracking`` section says where to log,
    if it is valid and enabled; otherwise nothing is recorded (None).  The params logged
    are the file's, as strings; ``params.changed`` and the tags are as for any run.
    """
    from mlflow import MlflowClient  # lazy: mlflow, only on this path

    if not isinstance(raw, dict):
        return None
    try:
        settings = build(TrackingConfig, raw.get("tracking"), "tracking")
    except ConfigError:
        return None
    if not settings.enabled:
        return None
    set_env_defaults()
    uri = _uri(settings.db, repo_root())
    client = MlflowClient(tracking_uri=uri)
    exp_id = _experiment(client, settings, uri)
    flat = flatten(raw)
    preset = str(raw.get("preset", "unknown"))
    tags = _tags(flat, preset, raw)
    parent = _parent(client, exp_id, tags, flat, preset)
    child_tags = {**tags, ROLE_TAG: "stage", "dvc.stage": stage, "mlflow.parentRunId": parent}
    run = client.create_run(exp_id, tags={**child_tags, **process_tags()}, run_name=stage)
    for rid in (run.info.run_id, parent):
        client.set_tag(rid, ERROR_TAG, f"{stage}: {error}")
        client.set_terminated(rid, "FAILED")
    return parent


def one_line(exc: BaseException) -> str:
    """``Type: message`` on one line, at most 1,000 characters (the ``pipeline.error`` tag)."""
    return " ".join(f"{type(exc).__name__}: {exc}".split())[:1000]


def log_cached_stages(client, exp_id: str, parent: str, folder: Path) -> list[str]:
    """Log on ``parent`` the metrics files of the stages it has no child run of (module
    doc); returns those stages."""
    from mlflow.entities import Metric  # lazy: mlflow, only on this path

    query = f"tags.`mlflow.parentRunId` = '{parent}'"
    ran = {
        r.data.tags.get("dvc.stage") for r in client.search_runs([exp_id], query, max_results=5000)
    }
    now, cached, metrics = _now_ms(), [], []
    for path in sorted(Path(folder).glob("*.json")):
        if path.stem in ran:
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue  # not a metrics file of ours
        if not isinstance(data, dict):
            continue
        cached.append(path.stem)
        metrics += [
            Metric(f"{path.stem}.{k}", float(v), now, 0) for k, v in data.items() if _is_number(v)
        ]
    for i in range(0, len(metrics), 500):
        client.log_batch(parent, metrics=metrics[i : i + 500])
    client.set_tag(parent, "pipeline.cached_stages", ",".join(cached))
    return cached


def changed_params(now: Mapping, root: Path) -> str:
    """``key=value; ...`` of the flat params ``now`` that differ from the committed
    ``params.yaml`` ("" outside git, or when none differ); at most 5,000 characters."""
    try:
        out = subprocess.run(
            ["git", "show", "HEAD:params.yaml"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    if out.returncode != 0:
        return ""
    try:
        committed = flatten(yaml.safe_load(out.stdout) or {})
    except (yaml.YAMLError, AttributeError):
        return ""
    keys = sorted(k for k in set(now) | set(committed) if now.get(k) != committed.get(k))
    return "; ".join(f"{k}={now.get(k, '-')}" for k in keys)[:5000]


def process_tags() -> dict[str, str]:
    """This process's host, pid and start time (pids are reused; the pair is not)."""
    pid = os.getpid()
    return {HOST_TAG: socket.gethostname(), PID_TAG: str(pid), START_TAG: start_time(pid) or ""}


def _alive(tags: Mapping[str, str]) -> bool:
    try:
        pid = int(tags[PID_TAG])
    except (KeyError, ValueError):
        return True  # a run that does not say: leave it alone
    return start_time(pid) == tags.get(START_TAG)


def reap_stale_runs(client, exp_id: str) -> list[str]:
    """Set KILLED the RUNNING stage runs of this host whose process is gone, and their
    RUNNING parents; the ids set KILLED."""
    host = socket.gethostname().replace("'", "")
    query = (
        f"attributes.status = 'RUNNING' and tags.`{ROLE_TAG}` = 'stage' "
        f"and tags.`{HOST_TAG}` = '{host}'"
    )
    killed = []
    for run in client.search_runs([exp_id], query, max_results=1000):
        if _alive(run.data.tags):
            continue
        client.set_terminated(run.info.run_id, "KILLED")
        killed.append(run.info.run_id)
        parent = run.data.tags.get("mlflow.parentRunId")
        if parent and client.get_run(parent).info.status == "RUNNING":
            client.set_terminated(parent, "KILLED")
            killed.append(parent)
    return killed


@dataclass(frozen=True)
class RunRecord:
    """What :func:`find_runs` reports of one run (plain data, no MLflow types)."""

    run_id: str
    name: str
    status: str
    start_ms: int
    tags: dict[str, str]
    params: dict[str, str]
    metrics: dict[str, float]


def find_runs(
    uri: str, experiment: str, stage: str | None = None, max_results: int = 100
) -> list[RunRecord]:
    """Pipeline (parent) runs of ``experiment``, or the child runs of ``stage``; oldest first."""
    set_env_defaults()
    check_uri(uri)
    from mlflow import MlflowClient  # lazy: mlflow, only on this path

    client = MlflowClient(tracking_uri=uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        raise TrackingError(f"no MLflow experiment {experiment!r} at {uri}")
    query = f"tags.`dvc.stage` = '{stage}'" if stage else f"tags.`{ROLE_TAG}` = 'pipeline'"
    runs = client.search_runs(
        [exp.experiment_id], query, max_results=max_results, order_by=["attributes.start_time DESC"]
    )
    records = [
        RunRecord(
            r.info.run_id,
            r.info.run_name or r.info.run_id[:8],
            r.info.status,
            r.info.start_time or 0,
            dict(r.data.tags),
            dict(r.data.params),
            dict(r.data.metrics),
        )
        for r in runs
    ]
    return sorted(records, key=lambda r: r.start_ms)


def artifact_location(uri: str, cfg: Config) -> str | None:
    """``<folder of the sqlite database>/<tracking.artifacts>``; a server decides for itself."""
    return _artifacts(uri, cfg.tracking)


def _artifacts(uri: str, settings) -> str | None:
    if not uri.startswith("sqlite:///"):
        return None
    return (Path(uri[len("sqlite:///") :]).parent / settings.artifacts).as_uri()


def _experiment(client, settings, uri: str) -> str:
    """The id of the experiment ``settings.experiment`` (a ``TrackingConfig``), created if new."""
    name = settings.experiment
    exp = client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    location = _artifacts(uri, settings)
    try:
        return client.create_experiment(name, artifact_location=location)
    except Exception:  # created concurrently by another stage process
        exp = client.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


def _tags(flat: Mapping, preset: str, cfg: Config | dict) -> dict[str, str]:
    """The tags of both runs (module doc) for a configuration and its flat params."""
    commit = git_commit(Path.cwd())  # the checkout running the stage (a temp copy under --queue)
    tags = {
        RUN_KEY_TAG: run_key(),
        "git.commit": commit,
        "mlflow.source.git.commit": commit,
        "config.hash": config_hash(cfg),
        "preset": preset,
    }
    if os.environ.get("DVC_EXP_NAME"):
        tags["dvc.exp_name"] = os.environ["DVC_EXP_NAME"]
    changed = changed_params(flat, Path.cwd())
    if changed:
        tags["params.changed"] = changed
    return tags


def _parent(client, exp_id: str, tags: dict[str, str], flat: Mapping, preset: str) -> str:
    key = tags[RUN_KEY_TAG]
    query = f"tags.`{RUN_KEY_TAG}` = '{key}' and tags.`{ROLE_TAG}` = 'pipeline'"
    found = client.search_runs([exp_id], query, max_results=1)
    if found:
        return found[0].info.run_id
    name = tags.get("dvc.exp_name") or f"pipeline-{preset}"
    parent_tags = {**tags, ROLE_TAG: "pipeline"}
    parent = client.create_run(exp_id, tags=parent_tags, run_name=name).info.run_id
    _log_params(client, parent, flat)
    return parent


def _log_params(client, run_id: str, params: Mapping) -> None:
    from mlflow.entities import Param  # lazy: mlflow, only on this path

    items = [Param(k, str(v)[:6000]) for k, v in params.items()]
    for i in range(0, len(items), 100):
        client.log_batch(run_id, params=items[i : i + 100])


def _is_number(v) -> bool:
    return isinstance(v, int | float) and v == v  # bools count (as 0/1); NaN does not


def _now_ms() -> int:
    return int(time.time() * 1000)
