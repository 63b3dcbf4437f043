"""The render stage's per-episode shard: the windows plus a base and a wrist image per window.

Layout of one shard folder (written by :func:`write_frames_shard`, read back and
validated by :func:`read_frames_shard`)::

    windows.safetensors   every EpisodeWindows array by field name (bool stays bool),
                          metadata {"meta_json": JSON of the shard's meta + n_windows}
    base/00000.png ...    uint8 RGB, one per window, (height, width) of the meta
    wrist/00000.png ...

The meta holds at least ``task``, ``seed``, ``instruction``, ``width``, ``height`` and
``preset``; an episode is named ``task/seed`` in every error message.  No pickle.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from safetensors import SafetensorError, safe_open
from safetensors.numpy import save_file

from pipeline import constants as C
from pipeline.data.windows import EpisodeWindows
from pipeline.infra.shards import read_index
from pipeline.infra.tensorfile import write_safetensors

WINDOWS_FILE = "windows.safetensors"
FRAME_INDEX = "index.json"  # the render stage's list of episodes, beside the shards
CAMERAS = (C.CAMERA_BASE, C.CAMERA_WRIST)  # image sub-folders, in (base, wrist) order
META_KEYS = {
    "task": str,
    "seed": int,
    "instruction": str,
    "width": int,
    "height": int,
    "preset": str,
}
# field -> (dtype, per-window shape)
FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "times": (np.dtype(np.float64), ()),
    "record_index": (np.dtype(np.int64), ()),
    "state": (np.dtype(np.float32), (C.STATE_DIM,)),
    "base_pose": (np.dtype(np.float32), (4,)),
    "action": (np.dtype(np.float32), (C.ACTION_DIM,)),
    "chunk": (np.dtype(np.float32), (C.CHUNK_LEN, C.ACTION_DIM)),
    "chunk_is_pad": (np.dtype(np.bool_), (C.CHUNK_LEN,)),
}
assert set(FIELDS) == {f.name for f in dataclasses.fields(EpisodeWindows)}


def episode_name(meta: Mapping[str, Any]) -> str:
    """The ``task/seed`` name of an episode, used in every error message."""
    return f"{meta.get('task', '?')}/{meta.get('seed', '?')}"


def png_path(folder: Path, camera: str, i: int) -> Path:
    """Path of window ``i``'s image of ``camera`` inside a shard folder."""
    return Path(folder) / camera / f"{i:05d}.png"


@dataclass(frozen=True)
class FramesShard:
    """One validated shard: its folder, meta (with ``n_windows``) and windows."""

    folder: Path
    meta: dict
    windows: EpisodeWindows

    @property
    def name(self) -> str:
        """``task/seed``."""
        return episode_name(self.meta)

    @property
    def instruction(self) -> str:
        """The language instruction of the episode (LeRobot's ``task`` string)."""
        return str(self.meta["instruction"])

    @property
    def size(self) -> tuple[int, int]:
        """(height, width) of every image."""
        return int(self.meta["height"]), int(self.meta["width"])

    def __len__(self) -> int:
        return len(self.windows)

    def images(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(base, wrist) uint8 (H, W, 3) of window ``i``; ValueError on a bad or missing PNG."""
        if not 0 <= i < len(self):
            raise IndexError(f"{self.name}: window {i} out of range 0..{len(self) - 1}")
        base, wrist = (self._load(cam, i) for cam in CAMERAS)
        return base, wrist

    def iter_images(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(base, wrist) of every window, in order."""
        for i in range(len(self)):
            yield self.images(i)

    def _load(self, camera: str, i: int) -> np.ndarray:
        path = png_path(self.folder, camera, i)
        with _open_png(path, self.name, self.size) as im:
            return np.asarray(im, dtype=np.uint8)


def write_frames_shard(
    folder: str | Path,
    windows: EpisodeWindows,
    base_images: np.ndarray,
    wrist_images: np.ndarray,
    meta: Mapping[str, Any],
) -> dict:
    """Write one episode's windows and images into ``folder`` (an existing temporary folder).

    Returns a small JSON-able record: ``n_windows``, ``instruction``, ``bytes``.
    Raises ValueError naming the episode when the inputs disagree with each other.
    """
    folder = Path(folder)
    meta = dict(meta)
    name = episode_name(meta)
    _check_meta(meta, name)
    n = len(windows)
    arrays = {f: np.ascontiguousarray(getattr(windows, f)) for f in FIELDS}
    _check_arrays(arrays, name)
    h, w = int(meta["height"]), int(meta["width"])
    for cam, imgs in zip(CAMERAS, (base_images, wrist_images), strict=True):
        imgs = np.asarray(imgs)
        if imgs.dtype != np.uint8 or imgs.shape != (n, h, w, 3):
            raise ValueError(
                f"{name}: {cam} images are {imgs.dtype} {imgs.shape}, expected uint8 {(n, h, w, 3)}"
            )
        (folder / cam).mkdir(parents=True, exist_ok=True)
        for i, img in enumerate(imgs):
            Image.fromarray(img).save(png_path(folder, cam, i), compress_level=1)
    meta["n_windows"] = n
    blob = {"meta_json": json.dumps(meta, sort_keys=True)}
    write_safetensors(folder / WINDOWS_FILE, save_file, arrays, blob)
    n_bytes = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    return {"n_windows": n, "instruction": str(meta["instruction"]), "bytes": int(n_bytes)}


def read_frames_shard(folder: str | Path) -> FramesShard:
    """Read and validate one shard folder (module doc).

    Raises ValueError naming the episode (``task/seed``) and the field or file on a
    missing file or field, a wrong dtype or shape, a NaN/inf, inconsistent lengths, a
    missing PNG or a PNG of the wrong size or mode.  Image pixels are decoded lazily.
    """
    folder = Path(folder)
    path = folder / WINDOWS_FILE
    where = "/".join(folder.parts[-2:])  # the name until the meta is read: task/seed folders
    if not path.is_file():
        raise ValueError(f"{where}: missing file {WINDOWS_FILE} in {folder}")
    try:
        with safe_open(str(path), framework="np") as f:
            header = f.metadata() or {}
            arrays = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise ValueError(f"{where}: unreadable {WINDOWS_FILE}: {exc}") from exc
    try:
        meta = json.loads(header["meta_json"])
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{where}: {WINDOWS_FILE} has no valid meta_json") from exc
    name = episode_name(meta)
    _check_meta(meta, name)
    _check_arrays(arrays, name)
    n = int(arrays["times"].shape[0])
    if meta.get("n_windows") != n:
        raise ValueError(f"{name}: meta n_windows={meta.get('n_windows')} but {n} windows stored")
    size = (int(meta["height"]), int(meta["width"]))
    for cam in CAMERAS:
        for i in range(n):
            with _open_png(png_path(folder, cam, i), name, size):
                pass  # header only: existence, size and mode
    windows = EpisodeWindows(**{f: arrays[f] for f in FIELDS})
    return FramesShard(folder=folder, meta=meta, windows=windows)


def _check_meta(meta: Mapping[str, Any], name: str) -> None:
    for key, typ in META_KEYS.items():
        if key not in meta:
            raise ValueError(f"{name}: meta has no field {key!r}")
        value = meta[key]
        if not isinstance(value, typ) or (typ is int and isinstance(value, bool)):
            raise ValueError(f"{name}: meta field {key!r} is {value!r}, expected {typ.__name__}")
    if meta["width"] < 1 or meta["height"] < 1:
        raise ValueError(f"{name}: meta image size {meta['width']}x{meta['height']} is empty")


def _check_arrays(arrays: Mapping[str, np.ndarray], name: str) -> None:
    """Every field present with its dtype, shape (n, ...), finite values and n >= 1."""
    n = None
    for field, (dtype, shape) in FIELDS.items():
        if field not in arrays:
            raise ValueError(f"{name}: field {field!r} is missing")
        a = arrays[field]
        if a.dtype != dtype:
            raise ValueError(f"{name}: field {field!r} has dtype {a.dtype}, expected {dtype}")
        if a.ndim != 1 + len(shape) or a.shape[1:] != shape:
            raise ValueError(f"{name}: field {field!r} has shape {a.shape}, expected (n, *{shape})")
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise ValueError(f"{name}: field {field!r} has {a.shape[0]} windows, 'times' has {n}")
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: field {field!r} contains NaN or inf")
    if not n:
        raise ValueError(f"{name}: the episode has no windows")


def _open_png(path: Path, name: str, size: tuple[int, int]) -> Image.Image:
    """Open ``path`` lazily, checking it exists, is PNG, RGB and (H, W) = ``size``."""
    rel = "/".join(path.parts[-2:])
    try:
        im = Image.open(path)
    except FileNotFoundError:
        raise ValueError(f"{name}: missing image file {rel}") from None
    except OSError as exc:
        raise ValueError(f"{name}: unreadable image file {rel}: {exc}") from exc
    if im.format != "PNG" or im.mode != "RGB" or im.size != (size[1], size[0]):
        got = f"{im.format} {im.mode} {im.size[0]}x{im.size[1]}"
        im.close()
        raise ValueError(f"{name}: image file {rel} is {got}, expected PNG RGB {size[1]}x{size[0]}")
    return im


def load_frame_index(frames_root: Path) -> list[dict]:
    """The render stage's index, with a clear error when the stage has not run."""
    return read_index(frames_root, "episodes", "render")
