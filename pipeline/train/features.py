"""Frozen vision features of a dataset, on disk: computed once per frame, read back by row.

A policy whose vision backbone is frozen (:func:`pipeline.train.data.feature_hook`)
sees a frame only through the backbone's features, so training needs the features and
never the images.  :func:`build_feature_store` decodes the dataset's videos one episode
at a time (:func:`pipeline.data.lerobot_read.episode_frames`, the frame cache's decoder), runs
the hook on batches of ``batch_size`` consecutive frames in dataset order (the batches
:meth:`~pipeline.train.data.FrameCache.attach_features` forms in memory, so the
features are the same bit for bit) and appends them to ``features.npy``; no frame
outlives its batch.  :class:`FeatureStore` reads rows back with ``os.preadv`` rather
than a memory map, so a training run's resident memory does not grow with the file
(the kernel's page cache keeps what fits).

The store folder (``paths.features``, the ``features`` stage's output):

* ``features.npy``: (N, ...) float32, row i = dataset row i (numpy's ``.npy`` format);
* ``features.json``: the format, ``frozen``, the policy's ``vision_fingerprint``, N, the
  row shape and the dataset's identity (:func:`dataset_identity`).

A store made by another backbone, image size or grid, or for another dataset, is
refused with both identities named.  A policy without frozen vision gets a store with
``frozen: false`` and no array: it trains from the decoded images.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from pipeline.data.lerobot_read import dataset_columns, episode_frames, load_dataset
from pipeline.infra.atomic import replace_dir, temp_sibling
from pipeline.policy.settings import policy_kwargs

FORMAT = "uam-feature-store/1"
ARRAY_FILE = "features.npy"
META_FILE = "features.json"


def dataset_identity(root: str | Path) -> str:
    """sha256 of the dataset's ``meta/info.json`` and the names and sizes of its files.

    Cheap (no file is read but info.json) and enough to tell a store's dataset from
    another export: a re-export with other episodes, frames or videos changes it.
    """
    root = Path(root)
    h = hashlib.sha256((root / "meta" / "info.json").read_bytes())
    for f in sorted(p for p in root.rglob("*") if p.is_file()):
        h.update(f"{f.relative_to(root).as_posix()}:{f.stat().st_size}\n".encode())
    return h.hexdigest()


def policy_fingerprint(policy) -> str:
    """The policy's ``vision_fingerprint`` (what its frozen features depend on)."""
    fp = getattr(policy, "vision_fingerprint", None)
    if not isinstance(fp, str) or not fp:
        raise ValueError(
            f"{type(policy).__name__} has frozen vision but no vision_fingerprint: its "
            "features cannot be stored (nothing would tell a stale store from a good one)"
        )
    return fp


class FeatureStore:
    """Read-only rows of ``features.npy`` (module doc); ``rows(idx)`` is a float32 tensor."""

    def __init__(self, folder: str | Path, meta: dict) -> None:
        self.folder, self.meta = Path(folder), meta
        self.fingerprint = str(meta["fingerprint"])
        path = self.folder / ARRAY_FILE
        with path.open("rb") as f:
            major, _ = np.lib.format.read_magic(f)
            read = (
                np.lib.format.read_array_header_1_0
                if major == 1
                else (np.lib.format.read_array_header_2_0)
            )
            shape, fortran, dtype = read(f)
            self._offset = f.tell()
        if fortran or dtype != np.float32 or list(shape) != [meta["n_frames"], *meta["row"]]:
            raise ValueError(
                f"{path}: array {shape} {dtype} does not match {META_FILE} "
                f"({meta['n_frames']} rows of {meta['row']} float32)"
            )
        self.shape = tuple(int(s) for s in shape)
        self._row_bytes = int(np.prod(self.shape[1:])) * 4
        self._fd = os.open(path, os.O_RDONLY)

    def __len__(self) -> int:
        return self.shape[0]

    def __del__(self) -> None:
        fd = getattr(self, "_fd", None)
        if fd is not None:
            os.close(fd)

    def rows(self, idx) -> torch.Tensor:
        """The rows ``idx`` (any order, repeats allowed) as a (len(idx), ...) tensor."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(f"{self.folder}: rows {idx.min()}..{idx.max()} of {len(self)}")
        out = np.empty((idx.size, *self.shape[1:]), dtype=np.float32)
        for j, i in enumerate(idx.tolist()):
            got = os.preadv(
                self._fd, [memoryview(out[j]).cast("B")], self._offset + i * self._row_bytes
            )
            if got != self._row_bytes:
                raise OSError(f"{self.folder / ARRAY_FILE}: row {i} is truncated")
        return torch.from_numpy(out)


def read_meta(folder: str | Path) -> dict:
    path = Path(folder) / META_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no feature store here (run the features stage)")
    meta = json.loads(path.read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    return meta


def store_id(meta: dict) -> str:
    """A store's identity: sha256 of its ``features.json`` content (what a chain links by)."""
    return hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()


def open_store(folder, dataset_root: str | Path) -> FeatureStore | StoreChain | None:
    """The store at ``folder`` for the dataset at ``dataset_root``; None if not frozen.

    ``folder`` may be a list: a chain of stores (:class:`StoreChain`), the first of the
    first rows, each later one of the rows appended after it (its ``extends`` names the
    ones before); the last one must be of ``dataset_root``.
    """
    folders = [Path(f) for f in folder] if isinstance(folder, list | tuple) else [Path(folder)]
    metas = [read_meta(f) for f in folders]
    ident = dataset_identity(dataset_root)
    if metas[-1]["dataset"] != ident:
        raise ValueError(
            f"{folders[-1]}: features of another dataset (identity "
            f"{metas[-1]['dataset'][:12]}, {dataset_root} is {ident[:12]}): rerun the "
            "features stage"
        )
    for i, (f, meta) in enumerate(zip(folders, metas, strict=True)):
        want = [store_id(m) for m in metas[:i]]
        if meta.get("extends", []) != want:
            raise ValueError(
                f"{f}: extends {meta.get('extends', [])}, the stores before it are "
                f"{want}: give the chain in order, from the first store"
            )
    if not metas[-1]["frozen"]:
        return None
    stores = [FeatureStore(f, m) for f, m in zip(folders, metas, strict=True)]
    return stores[0] if len(stores) == 1 else StoreChain(stores)


class StoreChain:
    """Stores of consecutive row ranges read as one (:func:`open_store`)."""

    def __init__(self, stores: list[FeatureStore]) -> None:
        self.stores = stores
        self.folder = stores[-1].folder
        self.fingerprint = stores[0].fingerprint
        for st in stores[1:]:
            if st.fingerprint != self.fingerprint or st.shape[1:] != stores[0].shape[1:]:
                raise ValueError(
                    f"{st.folder}: features of {st.fingerprint!r} {st.shape[1:]}, "
                    f"{stores[0].folder} has {self.fingerprint!r} "
                    f"{stores[0].shape[1:]}"
                )
        self.offsets = np.cumsum([0] + [len(st) for st in stores])
        self.shape = (int(self.offsets[-1]), *stores[0].shape[1:])

    def __len__(self) -> int:
        return self.shape[0]

    def rows(self, idx) -> torch.Tensor:
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= len(self)):
            raise IndexError(f"{self.folder}: rows {idx.min()}..{idx.max()} of {len(self)}")
        out = torch.empty((idx.size, *self.shape[1:]), dtype=torch.float32)
        part = np.searchsorted(self.offsets, idx, side="right") - 1
        for k in np.unique(part).tolist():
            sel = np.flatnonzero(part == k)
            out[torch.as_tensor(sel)] = self.stores[k].rows(idx[sel] - self.offsets[k])
        return out


def check_fingerprint(store: FeatureStore, policy) -> None:
    """Refuse a store whose features another backbone, image size or grid made."""
    mine = policy_fingerprint(policy)
    if store.fingerprint != mine:
        raise ValueError(
            f"{store.folder}: features of {store.fingerprint!r}, the policy's vision is "
            f"{mine!r}: rerun the features stage"
        )


def _write_meta(folder: Path, meta: dict) -> None:
    (folder / META_FILE).write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")


class _Writer:
    """Appends float32 rows to a ``.npy`` whose row count is known and row shape is not yet."""

    def __init__(self, path: Path, n_rows: int) -> None:
        self.path, self.n_rows, self.row, self.written = path, n_rows, None, 0
        self._f = path.open("wb")

    def append(self, rows: np.ndarray) -> None:
        rows = np.ascontiguousarray(rows, dtype=np.float32)
        if self.row is None:
            self.row = tuple(rows.shape[1:])
            header = {"descr": "<f4", "fortran_order": False, "shape": (self.n_rows, *self.row)}
            np.lib.format.write_array_header_1_0(self._f, header)
        elif tuple(rows.shape[1:]) != self.row:
            raise ValueError(f"feature rows {rows.shape[1:]} after rows of {self.row}")
        self._f.write(rows.tobytes())
        self.written += len(rows)

    def close(self) -> None:
        self._f.close()
        if self.written != self.n_rows:
            raise ValueError(f"{self.path}: wrote {self.written} of {self.n_rows} rows")


def build_feature_store(
    dataset_root: str | Path,
    repo_id: str,
    policy,
    out: str | Path,
    *,
    batch_size: int = 64,
    progress: bool = True,
    extends: list[str | Path] | tuple = (),
) -> dict:
    """Write the store of ``policy``'s frozen features at ``out`` (module doc); its figures.

    ``extends``: a chain of stores of this dataset's first rows (an aggregated dataset
    appends episodes to the one they were made for); the new store then holds only the
    rows after them and names them in ``extends`` (:func:`open_store` reads the chain).
    Written into a temporary sibling and renamed into place, so ``out`` is always
    either the previous store or the whole new one.
    """
    from pipeline.train.data import feature_hook  # it imports this module

    t0 = time.perf_counter()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(out)
    tmp.mkdir()
    try:
        before = [read_meta(f) for f in extends]
        first_row = sum(int(m["n_frames"]) for m in before)
        meta = {"format": FORMAT, "dataset": dataset_identity(dataset_root)}
        if before:  # a whole-dataset store keeps the format it had before chains existed
            meta.update(extends=[store_id(m) for m in before], first_row=first_row)
        fn = feature_hook(policy)
        if fn is None:
            _write_meta(tmp, {**meta, "frozen": False})
            replace_dir(tmp, out)
            return {"frozen": 0, "n_frames": 0, "seconds": round(time.perf_counter() - t0, 3)}
        fingerprint = policy_fingerprint(policy)
        ds = load_dataset(dataset_root, repo_id)
        cols, episode = dataset_columns(ds)
        episode = torch.as_tensor(episode)
        if first_row and (
            first_row >= len(episode) or episode[first_row] == episode[first_row - 1]
        ):
            raise ValueError(
                f"{dataset_root}: row {first_row}, after the stores it extends, is "
                "not the first row of an appended episode"
            )
        episodes = torch.unique(episode[first_row:]).tolist()
        writer = _Writer(tmp / ARRAY_FILE, len(episode) - first_row)
        device = next(iter(policy.parameters())).device
        pending: list[tuple[torch.Tensor, torch.Tensor]] = []
        n_pending = 0

        def flush(n: int) -> None:
            nonlocal pending, n_pending
            base = torch.cat([b for b, _ in pending])
            wrist = torch.cat([w for _, w in pending])
            with torch.no_grad():
                feats = fn(
                    base[:n].to(device).float() / 255.0, wrist[:n].to(device).float() / 255.0
                )
            writer.append(feats.detach().float().cpu().numpy())
            pending = [(base[n:], wrist[n:])] if n < len(base) else []
            n_pending = len(base) - n

        for images in tqdm(
            episode_frames(ds, cols, episode, episodes),
            total=len(episodes),
            desc="features",
            unit="episode",
            disable=not progress,
        ):
            base, wrist = images
            pending.append((base, wrist))
            n_pending += len(base)
            while n_pending >= batch_size:
                flush(batch_size)
        if n_pending:
            flush(n_pending)
        writer.close()
        _write_meta(
            tmp,
            {
                **meta,
                "frozen": True,
                "fingerprint": fingerprint,
                "n_frames": writer.written,
                "row": list(writer.row),
            },
        )
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    seconds = time.perf_counter() - t0
    return {
        "frozen": 1,
        "n_frames": writer.written,
        "bytes": (out / ARRAY_FILE).stat().st_size,
        "seconds": round(seconds, 3),
        "frames_per_s": round(writer.written / max(seconds, 1e-9), 3),
    }


def features_stage(
    dataset: str | Path,
    out: str | Path,
    *,
    repo_id: str,
    policy_cfg,
    extends: list[str | Path] | tuple = (),
) -> dict:
    """The ``features`` stage: the store of the ``policy`` group ``policy_cfg``'s frozen
    vision for the LeRobot dataset ``dataset`` (``repo_id``; ``extends``: as
    :func:`build_feature_store`, for an aggregated dataset's new rows).

    The policy is built as the train stage builds it (its pretrained backbones; the
    trained parts' initialisation does not touch the features).
    """
    from pipeline.policy.processor import ChunkProcessor  # lazy: loads torch
    from pipeline.policy.registry import make_policy  # lazy: loads torch

    processor = ChunkProcessor.from_dataset(dataset)
    name, kwargs = policy_kwargs(policy_cfg)
    policy = make_policy(name, kwargs, processor)
    return build_feature_store(dataset, repo_id, policy, out, extends=extends)
