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
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.infra.atomic import replace_dir, temp_sibling, write_json

MARKER = "shard.json"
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


def split_cached(jobs: Sequence[ShardJob]) -> tuple[list[ShardJob], dict[str, dict]]:
    """(jobs still to build, key -> marker of the shards already finished with the same hash)."""
    todo, cached = [], {}
    for job in jobs:
        marker = read_marker(Path(job.root) / job.key)
        if marker is not None and marker.get("hash") == job.hash:
            cached[job.key] = marker
        else:
            todo.append(job)
    return todo, cached


def build_shard(job: ShardJob) -> dict:
    """Build one shard in a temporary sibling, add its marker, rename it into place."""
    final = Path(job.root) / job.key
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(final)
    tmp.mkdir()
    try:
        record = dict(job.build(tmp, job.inputs))
        marker = {"key": job.key, "hash": job.hash, "inputs": dict(job.inputs), "result": record}
        write_json(tmp / MARKER, marker)
        replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return marker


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


def run_shards(
    jobs: Sequence[ShardJob], root: Path, executor, desc: str, keep_files: Iterable[str] = ()
) -> ShardRun:
    """Build the shards of ``jobs`` that are not finished with the same hash, on ``executor``.

    Removes everything under ``root`` that is neither a job's shard nor in
    ``keep_files`` (a stale index first of all: the caller writes a new one
    only after every shard has finished).  Raises the executor's
    ``TaskFailures`` naming the failed shards; finished ones are kept.
    """
    from pipeline.infra.executor import Task

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    keep = list(keep_files)
    for name in keep:
        (root / name).unlink(missing_ok=True)
    removed = prune(root, [j.key for j in jobs], keep_files=keep)
    todo, cached = split_cached(jobs)
    tasks = [Task(job.key, (job,)) for job in todo]
    built = dict(zip([j.key for j in todo], executor.run(build_shard, tasks, desc), strict=True))
    markers = {**cached, **built}
    return ShardRun([markers[j.key] for j in jobs], len(built), len(cached), len(removed))


def collect_shards(jobs: Sequence[ShardJob], root: Path, executor, crashed, *, desc: str,
                   key: str, index_file: str = "index.json"):  # fmt: skip
    """Run (or reuse) every job's shard; a crashed or timed-out one becomes the entry
    ``crashed(job, reason)``, never dropped.  The index goes to ``<root>/<index_file>``
    under ``key``.  Returns (index entries in job order, built, cached); built and cached
    are None when some job failed.
    """
    from pipeline.infra.executor import TaskFailures

    failures: dict[str, str] = {}
    try:
        run = run_shards(jobs, root, executor, desc, [index_file])
        markers, built, cached = run.markers, run.built, run.cached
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
    return index, built, cached


def read_index(root: Path, field: str, stage: str, name: str = "index.json") -> list[dict]:
    """``<root>/index.json[field]`` of a stage, with a clear error when ``stage`` has not run."""
    path = Path(root) / name
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} not found: run the {stage} stage first (dvc repro {stage})"
        )
    return json.loads(path.read_text(encoding="utf-8"))[field]
