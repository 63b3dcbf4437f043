"""Sharded, resumable stage outputs: one folder per shard, cached by the hash of its inputs.

A stage that produces many independent results (one scene, one episode)
writes each into ``<root>/<key>/`` with a ``shard.json`` marker holding the
shard's hash, inputs and a small result record.  The hash covers the inputs
and a fingerprint of the library code that computes them
(:func:`code_fingerprint`), so a finished shard is reused only while both are
unchanged.  Each shard is built in a hidden temporary sibling and renamed into
place with its marker already inside, so an interrupted stage leaves only
whole shards behind and the next run resumes where it stopped.  DVC declares
such outputs ``persist: true`` (otherwise it deletes them before a run);
:func:`prune` removes what the current plan no longer names.

**Reuse is verified.**  The marker also lists the sha256 of every file the shard holds
(``files``); a shard is reused only while its marker's hash matches *and* its files are
exactly those, byte for byte.  Any other shard (a truncated file, an edited one, a marker
from before ``files`` existed) is rebuilt and counted in ``ShardRun.repaired``.
``UAM_REBUILD_SHARDS`` (``1``/``all``, or a comma-separated list of stage names, the
``desc`` of :func:`run_shards`) and ``dvc repro --force`` rebuild every shard of a stage.
:func:`content_digest` of a marker is what a downstream shard's key should hold: the
content of what it reads, not the upstream's input hash.

**Nothing wall-clock in the outputs.**  A build may return a ``timing`` mapping in its
record (seconds of this build); :func:`build_shard` keeps it out of the marker and hands it
back, and :func:`run_shards` returns it per built shard (``ShardRun.timings``), for the
stage's metrics only, so identical inputs give identical shard folders.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.infra.atomic import replace_dir, temp_sibling, write_json
from pipeline.infra.executor import Task, TaskFailures
from pipeline.infra.proc import dvc_ancestor

log = logging.getLogger(__name__)

MARKER = "shard.json"
TIMING = "timing"  # a build record's wall-clock seconds: returned, never written
REBUILD_ENV = "UAM_REBUILD_SHARDS"
REPO_ROOT = Path(__file__).resolve().parents[2]


def code_fingerprint(paths: Iterable[str]) -> str:
    """Hash of the source files under ``paths`` (repository-relative files or folders)."""
    h = hashlib.sha256()
    for rel in sorted(paths):
        base = REPO_ROOT / rel
        if not base.exists():
            raise FileNotFoundError(f"code_fingerprint: {rel} does not exist under {REPO_ROOT}")
        files = [base] if base.is_file() else sorted(base.rglob("*"))
        for f in files:
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                h.update(f.relative_to(REPO_ROOT).as_posix().encode() + b"\0")
                h.update(f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def shard_hash(inputs: Mapping[str, Any], fingerprint: str, ignore: Iterable[str] = ()) -> str:
    """The cache key of one shard: its inputs (canonical JSON) and the code fingerprint.

    ``ignore`` names inputs left out of the key, such as the paths of upstream
    files whose content hash is already an input (moving a folder keeps the cache).
    """
    skip = set(ignore)
    kept = {k: v for k, v in inputs.items() if k not in skip}
    blob = json.dumps({"inputs": kept, "code": fingerprint}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ShardJob:
    """What a worker needs to build one shard: ``build(tmp_folder, inputs) -> record``."""

    root: str
    key: str
    hash: str
    inputs: Mapping[str, Any]
    build: Callable[[Path, Mapping[str, Any]], Mapping[str, Any]]


def read_marker(folder: Path) -> dict | None:
    """The marker of a finished shard folder, or None if there is none (or it is unreadable)."""
    try:
        return json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def file_digests(folder: Path) -> dict[str, str]:
    """``{relative posix path: sha256}`` of every file under ``folder`` but the marker."""
    out = {}
    for path in sorted(Path(folder).rglob("*")):
        rel = path.relative_to(folder).as_posix()
        if rel != MARKER and (path.is_file() or path.is_symlink()):
            h = hashlib.sha256()
            with path.open("rb") as f:
                while block := f.read(1 << 20):
                    h.update(block)
            out[rel] = h.hexdigest()
    return out


def content_digest(marker: Mapping) -> str:
    """One digest of a shard's files (its marker's ``files``): what downstream keys use."""
    files = marker.get("files")
    if not isinstance(files, Mapping):
        raise ValueError(f"shard {marker.get('key')!r}: its marker lists no file digests")
    blob = "".join(f"{rel}\0{sha}\n" for rel, sha in sorted(files.items()))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def verified(folder: Path, marker: Mapping) -> bool:
    """True if ``folder`` holds exactly the files its marker lists, byte for byte."""
    files = marker.get("files")
    return isinstance(files, Mapping) and file_digests(folder) == dict(files)


def forced_rebuild(stage: str) -> bool:
    """True when ``$UAM_REBUILD_SHARDS`` names ``stage`` (or is ``1``/``all``) or the stage
    runs under ``dvc repro --force`` / ``-f``."""
    wanted = {w.strip() for w in os.environ.get(REBUILD_ENV, "").split(",") if w.strip()}
    if wanted & {"1", "all", "true", stage}:
        return True
    dvc = dvc_ancestor()
    argv = dvc[2] if dvc else []
    return "repro" in argv and bool({"--force", "-f"} & set(argv))


def split_cached(
    jobs: Sequence[ShardJob], *, force: bool = False
) -> tuple[list[ShardJob], dict[str, dict], list[str]]:
    """(jobs still to build, key -> marker of the finished shards reused, keys of shards
    found with the same hash but files that do not match their marker: rebuilt)."""
    todo, cached, repaired = [], {}, []
    for job in jobs:
        folder = Path(job.root) / job.key
        marker = None if force else read_marker(folder)
        if marker is not None and marker.get("hash") == job.hash:
            if verified(folder, marker):
                cached[job.key] = marker
                continue
            repaired.append(job.key)
        todo.append(job)
    return todo, cached, repaired


def build_shard(job: ShardJob) -> dict:
    """Build one shard in a temporary sibling, add its marker (with the digests of its
    files), rename it into place; returns the marker plus the build's ``timing``."""
    final = Path(job.root) / job.key
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(final)
    tmp.mkdir()
    try:
        record = dict(job.build(tmp, job.inputs))
        timing = dict(record.pop(TIMING, None) or {})
        marker = {"key": job.key, "hash": job.hash, "inputs": dict(job.inputs), "result": record}
        marker["files"] = file_digests(tmp)
        write_json(tmp / MARKER, marker)
        replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {**marker, TIMING: timing}


def prune(root: Path, keys: Iterable[str], keep_files: Iterable[str] = ()) -> list[str]:
    """Remove everything under ``root`` that is not a shard in ``keys`` or in ``keep_files``.

    Also removes leftover temporary folders of an interrupted run.  Returns
    the removed paths (relative to ``root``).
    """
    keep = {Path(k) for k in keys}
    parents = {p for k in keep for p in k.parents}
    files = {Path(f) for f in keep_files}
    removed = []
    for dirpath, dirnames, filenames in os.walk(root, topdown=True):
        rel = Path(dirpath).relative_to(root)
        for name in list(dirnames):
            if rel / name in keep:
                dirnames.remove(name)  # a kept shard: do not look inside
            elif rel / name not in parents:
                shutil.rmtree(Path(dirpath) / name)
                dirnames.remove(name)
                removed.append(str(rel / name))
        for name in filenames:
            if rel / name not in files:
                (Path(dirpath) / name).unlink()
                removed.append(str(rel / name))
    return sorted(removed)


@dataclass(frozen=True)
class ShardRun:
    """What :func:`run_shards` did: the markers in job order and the counts."""

    markers: list[dict]
    built: int
    cached: int
    pruned: int
    repaired: int = 0  # reused shards whose files no longer matched: rebuilt
    timings: dict[str, dict] = field(default_factory=dict)  # key -> a built shard's seconds


def run_shards(
    jobs: Sequence[ShardJob], root: Path, executor, desc: str, keep_files: Iterable[str] = ()
) -> ShardRun:
    """Build the shards of ``jobs`` that are not finished with the same hash, on ``executor``.

    Removes everything under ``root`` that is neither a job's shard nor in
    ``keep_files`` (a stale index first of all: the caller writes a new one
    only after every shard has finished).  Raises the executor's
    ``TaskFailures`` naming the failed shards; finished ones are kept.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    keep = list(keep_files)
    for name in keep:
        (root / name).unlink(missing_ok=True)
    removed = prune(root, [j.key for j in jobs], keep_files=keep)
    todo, cached, repaired = split_cached(jobs, force=forced_rebuild(desc))
    if repaired:
        shown = ", ".join(repaired[:5]) + (", ..." if len(repaired) > 5 else "")
        log.warning(
            "%s: %d shards differ from their markers; rebuilt: %s", desc, len(repaired), shown
        )
    tasks = [Task(job.key, (job,)) for job in todo]
    built = dict(zip([j.key for j in todo], executor.run(build_shard, tasks, desc), strict=True))
    timings = {k: m.pop(TIMING, {}) for k, m in built.items()}
    markers = {**cached, **built}
    ordered = [markers[j.key] for j in jobs]
    return ShardRun(ordered, len(built), len(cached), len(removed), len(repaired), timings)


def collect_shards(
    jobs: Sequence[ShardJob],
    root: Path,
    executor,
    crashed,
    *,
    desc: str,
    key: str,
    index_file: str = "index.json",
):
    """Run (or reuse) every job's shard; a crashed or timed-out one becomes the entry
    ``crashed(job, reason)``, never dropped.  The index goes to ``<root>/<index_file>``
    under ``key``.  Returns (index entries in job order, built, cached, the ``timing`` of
    each shard built in this run by key); built and cached are None and the timings
    empty when some job failed.
    """
    failures: dict[str, str] = {}
    timings: dict[str, dict] = {}
    try:
        run = run_shards(jobs, root, executor, desc, [index_file])
        markers, built, cached, timings = run.markers, run.built, run.cached, run.timings
    except TaskFailures as exc:
        failures = {f.id: (f.error or "failed").splitlines()[0] for f in exc.failures}
        markers, built, cached = None, None, None
    index = []
    for k, job in enumerate(jobs):
        if markers is not None:
            entry = dict(markers[k]["result"])
        elif job.key in failures:
            entry = crashed(job, failures[job.key])
        else:
            marker = read_marker(Path(root) / job.key)
            ok = marker is not None and marker.get("hash") == job.hash
            entry = dict(marker["result"]) if ok else crashed(job, "no finished shard")
        index.append({"key": job.key, **entry})
    write_json(Path(root) / index_file, {key: index})
    return index, built, cached, timings


def crash_entry(job: ShardJob, keys: Sequence[str], **fields) -> dict:
    """The index entry of a shard that crashed: its inputs ``keys``, then ``fields``."""
    return {k: job.inputs[k] for k in keys} | fields


def read_index(root: Path, field: str, stage: str, name: str = "index.json") -> list[dict]:
    """``<root>/index.json[field]`` of a stage, with a clear error when ``stage`` has not run."""
    path = Path(root) / name
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} not found: run the {stage} stage first (dvc repro {stage})"
        )
    return json.loads(path.read_text(encoding="utf-8"))[field]
