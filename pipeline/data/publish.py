"""Publishing an exported dataset: a local copy, a Hugging Face ``datasets`` table, the Hub.

* :func:`publish_local` copies the dataset folder atomically (temporary sibling, rename).
* :func:`export_hf_dataset` writes the whole dataset as one ``datasets`` table (the
  per-frame columns, task strings and both cameras' decoded frames as ``datasets.Image``)
  with ``datasets``' ``save_to_disk``.
* :func:`push_to_hub` loads the local dataset and calls LeRobot's own ``push_to_hub``;
  any network, HTTP or auth failure becomes a one-line :class:`PublishError`, and the
  local dataset is verified unchanged (a manifest of sizes and SHA-256 before and after).

The Hub endpoint is huggingface_hub's, which reads ``HF_ENDPOINT`` (and
``HF_HUB_OFFLINE``) once, at import; LeRobot's ``push_to_hub`` builds its own
``HfApi()`` and offers no endpoint argument, so set those variables before the process
starts (the CLI, ``uam-publish``, is such a process).  A token given here is passed to
huggingface_hub through ``HF_TOKEN`` for the duration of the push only.

CLI (:mod:`pipeline.cli.publish`): ``uam-publish ROOT (--to DIR | --hf-dataset DIR | --hub
REPO_ID [--token TOKEN]) [--overwrite]``, or ``python -m pipeline.cli.publish``; exit status
2 and a one-line error on failure.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pipeline.data.lerobot_read import (
    IMAGE_KEYS,
    dataset_columns,
    episode_frames,
    load_dataset,
    task_names,
)
from pipeline.infra.atomic import replace_dir


class PublishError(RuntimeError):
    """Publishing failed; the message is one line and says the local dataset is intact."""


def dataset_manifest(root: str | Path) -> dict[str, tuple[int, str]]:
    """relative path -> (size, sha256) of every file under ``root``."""
    root = Path(root)
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            out[p.relative_to(root).as_posix()] = (p.stat().st_size, _sha256(p))
    return out


def publish_local(root: str | Path, dest: str | Path, *, overwrite: bool = False) -> Path:
    """Copy the dataset at ``root`` to ``dest`` atomically; refuse an existing ``dest``."""
    root, dest = _check_root(root), Path(dest)
    with _atomic_dest(root, dest, overwrite) as tmp:
        shutil.copytree(root, tmp)
    return dest


def export_hf_dataset(
    root: str | Path, dest: str | Path, *, overwrite: bool = False, repo_id: str = "local/dataset"
) -> Path:
    """The whole dataset at ``root`` as one ``datasets.Dataset`` saved at ``dest``.

    A row per frame: every per-frame column (state, action, chunk, anchor, timestamp,
    indices), ``task`` (the frame's instruction) and each camera's frame as a
    ``datasets.Image`` (the video decoded with PyAV, as ``LeRobotDataset`` serves it, stored
    as PNG).  Written atomically.
    """
    import datasets  # lazy: datasets, only on this path

    root, dest = _check_root(root), Path(dest)
    ds = load_dataset(root, repo_id)
    cols, episode = dataset_columns(ds)
    names = task_names(ds)
    table = ds.hf_dataset.with_format(None)
    features = datasets.Features(
        {
            **table.features,
            "task": datasets.Value("string"),
            **{key: datasets.Image() for key in IMAGE_KEYS},
        }
    )

    def rows():
        frames = episode_frames(ds, cols, episode)
        for ep_frames, ep in zip(frames, np.unique(episode).tolist(), strict=True):
            for j, i in enumerate(np.flatnonzero(episode == ep).tolist()):
                row = table[i]
                row["task"] = names[int(row["task_index"])]
                for key, images in zip(IMAGE_KEYS, ep_frames, strict=True):
                    row[key] = images[j].permute(1, 2, 0).numpy()  # (H, W, 3) uint8
                yield row

    bars = datasets.utils.logging.is_progress_bar_enabled()
    datasets.utils.logging.disable_progress_bar()  # the "Generating" and "Saving" bars
    try:
        with _atomic_dest(root, dest, overwrite) as tmp:
            cache = tmp.with_name(tmp.name + ".cache")
            try:
                out = datasets.Dataset.from_generator(rows, features=features, cache_dir=str(cache))
                out.save_to_disk(str(tmp))
            finally:
                shutil.rmtree(cache, ignore_errors=True)
    finally:
        if bars:
            datasets.utils.logging.enable_progress_bar()
    return dest


def push_to_hub(
    root: str | Path, repo_id: str, token: str | None = None, *, private: bool | None = None
) -> str:
    """Push the local dataset at ``root`` to the Hub as ``repo_id`` with LeRobot's API.

    Returns the dataset's Hub URL.  Raises :class:`PublishError` (one line: the repo,
    that the Hub could not be reached or refused, the cause, and that the local dataset
    at ``root`` is intact) on any network, HTTP or auth failure.
    """
    import httpx  # lazy: only a hub push needs the HTTP stack
    import requests  # lazy: only a hub push needs the HTTP stack
    from huggingface_hub import constants  # lazy: huggingface_hub, only on this path
    from huggingface_hub.errors import HfHubHTTPError, LocalTokenNotFoundError  # lazy: huggingface_hub, only on this path

    root = _check_root(root)
    before = dataset_manifest(root)
    failure = None
    try:
        ds = load_dataset(root, repo_id)
        with _token_env(token):
            ds.push_to_hub(private=private)
    except (HfHubHTTPError, httpx.HTTPStatusError, LocalTokenNotFoundError) as exc:
        failure = ("refused the push", exc)  # reached, but HTTP 4xx/5xx, or no credentials
    except (httpx.HTTPError, requests.RequestException, ConnectionError, TimeoutError) as exc:
        failure = ("could not be reached", exc)  # includes huggingface_hub's offline mode
    intact = dataset_manifest(root) == before
    if not intact:  # never expected: LeRobot's push only reads the folder
        raise PublishError(f"push of {root} to {repo_id} MODIFIED the local dataset at {root}")
    if failure is not None:
        what, exc = failure
        cause = " ".join(f"{type(exc).__name__}: {exc}".split())[:300]
        raise PublishError(
            f"push to the Hub dataset repo {repo_id!r} failed: the Hub at {constants.ENDPOINT} "
            f"{what} ({cause}); the local dataset at {root} is intact"
        ) from exc
    return f"{constants.ENDPOINT}/datasets/{repo_id}"


def _check_root(root: str | Path) -> Path:
    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    return root


@contextlib.contextmanager
def _atomic_dest(root: Path, dest: Path, overwrite: bool) -> Iterator[Path]:
    """A temporary sibling of ``dest`` to fill (must not exist yet), renamed to ``dest`` after."""
    if dest.exists() and not overwrite:
        raise FileExistsError(f"{dest} exists (pass overwrite=True / --overwrite to replace it)")
    r, d = root.resolve(), dest.resolve()
    if d == r or r in d.parents or d in r.parents:
        raise ValueError(f"{dest} overlaps the dataset at {root}")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.parent / f".{dest.name}.tmp-{uuid.uuid4().hex[:8]}"
    try:
        yield tmp
        replace_dir(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def _token_env(token: str | None) -> Iterator[None]:
    """Expose ``token`` to huggingface_hub as ``HF_TOKEN`` (read per call) while pushing."""
    if token is None:
        yield
        return
    old = os.environ.get("HF_TOKEN")
    os.environ["HF_TOKEN"] = token
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("HF_TOKEN", None)
        else:
            os.environ["HF_TOKEN"] = old


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
