"""Reading an exported LeRobot dataset: open it, its per-frame columns, its frames, its chunk.

* :func:`load_dataset`: a stock ``LeRobotDataset`` with PyAV decoding (torchcodec's FFmpeg
  libraries are not a dependency), optionally with the action chunked by
  ``delta_timestamps``;
* :func:`dataset_columns`, :func:`task_names` and :func:`episode_frames`: every per-frame
  column at once, the instructions by task index, and
  each episode's frames in one PyAV pass per camera (what the training cache, the feature
  store and the ``datasets`` copy read);
* :func:`chunk_of`: the stored (flat) ``target.action_chunk`` with its (CHUNK_LEN,
  ACTION_DIM) shape back (:mod:`pipeline.data.lerobot_export` says why it is flat);
* :func:`no_backend_fallback_warning`: around a LeRobot tool that opens a dataset without
  a ``video_backend`` (``dataset_tools.add_features``), LeRobot's warning that torchcodec
  cannot load and it falls back to PyAV (a 40-line FFmpeg traceback) is dropped: PyAV is
  what this project decodes with anyway.

LeRobot is imported inside the functions (about 10 s), so importing this module is cheap.
"""

from __future__ import annotations

import contextlib
import json
import logging
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pipeline import constants as C

IMAGE_KEYS = (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST)
_BACKEND_LOGGER = "lerobot.utils.import_utils"  # get_safe_default_video_backend's logger


class _DropBackendFallback(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "back to 'pyav'" not in record.getMessage()


@contextlib.contextmanager
def no_backend_fallback_warning() -> Iterator[None]:
    """Drop LeRobot's torchcodec-to-PyAV fallback warning while inside (module doc)."""
    logger, drop = logging.getLogger(_BACKEND_LOGGER), _DropBackendFallback()
    logger.addFilter(drop)
    try:
        yield
    finally:
        logger.removeFilter(drop)


def read_info(root: str | Path) -> dict:
    """``meta/info.json`` of a dataset."""
    return json.loads((Path(root) / "meta" / "info.json").read_text(encoding="utf-8"))


def load_dataset(root: str | Path, repo_id: str, chunk: bool = False, **kwargs):
    """A stock ``LeRobotDataset`` of the local dataset at ``root`` (PyAV video decoding).

    With ``chunk=True``, ``action`` is gathered at k / fps for k = 0..CHUNK_LEN-1 (with
    LeRobot's ``action_is_pad``), the input of ``encoding.chunk_from_stock``.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot, only on this path

    if chunk:
        fps = read_info(root)["fps"]
        kwargs.setdefault("delta_timestamps", {C.ACTION: [k / fps for k in range(C.CHUNK_LEN)]})
    kwargs.setdefault("video_backend", "pyav")
    return LeRobotDataset(repo_id, root=Path(root), **kwargs)


def chunk_of(stored):
    """The stored (flat) ``target.action_chunk`` values ``(..., CHUNK_LEN * ACTION_DIM)``
    as chunks ``(..., CHUNK_LEN, ACTION_DIM)`` (numpy or torch; a view, no copy)."""
    if stored.shape[-1:] != (C.CHUNK_LEN * C.ACTION_DIM,):
        raise ValueError(
            f"{C.TARGET_CHUNK}: expected a last axis of {C.CHUNK_LEN * C.ACTION_DIM} "
            f"(the flat chunk), got shape {tuple(stored.shape)}"
        )
    return stored.reshape(*stored.shape[:-1], C.CHUNK_LEN, C.ACTION_DIM)


def task_names(ds) -> dict[int, str]:
    """task_index -> instruction text of a ``LeRobotDataset``."""
    return {int(v): str(k) for k, v in ds.meta.tasks["task_index"].items()}


def dataset_columns(ds) -> tuple[dict, np.ndarray]:
    """(every per-frame column as numpy, the (N,) int64 episode index) of a ``LeRobotDataset``."""
    cols = ds.hf_dataset.with_format("numpy")[:]
    episode = np.asarray(cols["episode_index"], dtype=np.int64)
    if np.any(np.diff(episode) < 0):
        raise ValueError(f"{ds.root}: frames are not grouped by episode")
    return cols, episode


def episode_frames(ds, cols: dict, episode, episodes=None):
    """Per episode in dataset order (or of ``episodes``), its (base, wrist) frames: (n, 3,
    H, W) uint8 torch tensors each.

    One PyAV pass per episode and camera through LeRobot's ``decode_video_frames`` at
    the frames' timestamps; nothing is kept between episodes.
    """
    from lerobot.datasets.video_utils import decode_video_frames  # lazy: lerobot, only on this path

    episode = np.asarray(episode)
    timestamps = np.asarray(cols["timestamp"])
    for ep in np.unique(episode).tolist() if episodes is None else episodes:
        rows = np.flatnonzero(episode == ep)
        out = []
        for key in IMAGE_KEYS:
            start = float(ds.meta.episodes[ep][f"videos/{key}/from_timestamp"])
            ts = [start + float(t) for t in timestamps[rows]]
            path = Path(ds.root) / ds.meta.get_video_file_path(ep, key)
            frames = decode_video_frames(path, ts, ds.tolerance_s, "pyav", return_uint8=True)
            out.append(frames.reshape(len(rows), *frames.shape[-3:]))
        yield tuple(out)
