"""The export stage's library: render shards -> a LeRobot v3.0 dataset, written with LeRobot's API.

One LeRobot episode per shard and one frame per window (fps = 1 / CHUNK_DT = 4, so the
frame timestamps are the window times).  Features (:func:`dataset_features`):

* ``observation.images.base`` / ``observation.images.wrist`` (video), ``observation.state``
  z_t and ``action`` (the per-frame world-frame target at t + CHUNK_DT): what a stock
  policy sees; it can chunk ``action`` with ``delta_timestamps`` and the project's
  processor (:func:`pipeline.data.encoding.chunk_from_stock`) re-anchors that chunk into
  ``target.action_chunk`` bit for bit;
* ``target.action_chunk``, ``target.action_chunk_is_pad``, ``anchor.base_pose``: the
  trained form, kept under prefixes that ``dataset_to_policy_features`` skips.  The chunk
  (CHUNK_LEN x ACTION_DIM) is stored flat, as CHUNK_LEN * ACTION_DIM named values
  ``k<k>.<action>`` in row-major order (:func:`pipeline.data.lerobot_read.chunk_of` gives
  it its shape back): a 2-D feature becomes a ``datasets`` Array2D, which pandas reads
  as an extension dtype that LeRobot's own dataset tools (``lerobot-edit-dataset``
  delete_episodes, split) cannot index.

``meta/stats.json`` gets exact statistics (:mod:`pipeline.data.stats`) for the state,
the action, the anchor and the chunk (over its non-padded entries only); LeRobot's
image statistics are kept.  The export is atomic: it is built in a hidden temporary
sibling of ``root`` and renamed over it only when complete.  LeRobot is imported
lazily (about 10 s), so importing this module is cheap.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from pipeline import constants as C
from pipeline.data.frames import FramesShard, load_frame_index, read_frames_shard
from pipeline.data.lerobot_read import chunk_of, dataset_columns
from pipeline.data.stats import exact_stats, write_stats
from pipeline.infra.atomic import replace_dir, temp_sibling
from pipeline.infra.progress import quiet

# the stored (flat) chunk's value names, entry k's ACTION_NAMES in turn (module doc)
CHUNK_NAMES = [f"k{k}.{a}" for k in range(C.CHUNK_LEN) for a in C.ACTION_NAMES]
# Streaming encodes during add_frame (no PNG round trip): measured faster on this CPU.
STREAMING_ENCODING = True


def dataset_features(width: int, height: int) -> dict:
    """The LeRobot feature spec of the datasets written here (module doc)."""
    image = {
        "dtype": "video",
        "shape": (height, width, 3),
        "names": ["height", "width", "channels"],
    }
    return {
        C.OBS_IMAGE_BASE: dict(image),
        C.OBS_IMAGE_WRIST: dict(image),
        C.OBS_STATE: {"dtype": "float32", "shape": (C.STATE_DIM,), "names": list(C.STATE_NAMES)},
        C.ACTION: {"dtype": "float32", "shape": (8,), "names": list(C.WORLD_ACTION_NAMES)},
        C.TARGET_CHUNK: {
            "dtype": "float32",
            "shape": (C.CHUNK_LEN * C.ACTION_DIM,),
            "names": CHUNK_NAMES,
        },
        C.TARGET_CHUNK_PAD: {
            "dtype": "bool",
            "shape": (C.CHUNK_LEN,),
            "names": [f"k{k}" for k in range(C.CHUNK_LEN)],
        },
        C.ANCHOR_POSE: {"dtype": "float32", "shape": (4,), "names": list(C.BASE_POSE_NAMES)},
    }


@dataclass(frozen=True)
class ExportReport:
    """What an export wrote: counts, size on disk, wall time and the exact stats it stored."""

    root: Path
    episodes: tuple[str, ...]  # task/seed of each exported episode, in order
    n_episodes: int
    n_windows: int
    n_bytes: int
    seconds: float  # wall time of the export itself (LeRobot's import excluded)
    stats: dict  # feature -> {stat -> np.ndarray}, as written to meta/stats.json

    def record(self) -> dict:
        """A small JSON-able summary (no stats arrays) for metrics files."""
        return {
            "n_episodes": self.n_episodes,
            "n_windows": self.n_windows,
            "n_bytes": self.n_bytes,
            "seconds": round(self.seconds, 3),
        }


def select_episodes(shards: Sequence[FramesShard], max_windows: int | None) -> list[FramesShard]:
    """Whole episodes in the given order while the window total stays <= ``max_windows``.

    Stops at the first episode that would exceed it (never splits or skips one);
    ``None`` takes all.  Raises ValueError when not even the first episode fits.
    """
    if max_windows is None:
        return list(shards)
    chosen, total = [], 0
    for shard in shards:
        if total + len(shard) > max_windows:
            break
        chosen.append(shard)
        total += len(shard)
    if not chosen:
        raise ValueError(f"max_windows={max_windows} is smaller than the first episode")
    return chosen


def round_robin(shards: Sequence[FramesShard]) -> list[FramesShard]:
    """Episode j of every task (in first-seen task order), then j + 1, ...; order kept within.

    So a window budget (:func:`select_episodes`) cuts every skill alike instead of
    dropping the last skills of a skill-by-skill index.
    """
    by_task: dict[str, list[FramesShard]] = {}
    for s in shards:
        by_task.setdefault(str(s.meta["task"]), []).append(s)
    depth = max((len(v) for v in by_task.values()), default=0)
    return [v[j] for j in range(depth) for v in by_task.values() if j < len(v)]


def exact_feature_stats(shards: Sequence[FramesShard]) -> dict[str, dict[str, np.ndarray]]:
    """Exact stats of the windows of ``shards`` (:func:`window_stats`)."""
    fields = ("state", "action", "base_pose", "chunk", "chunk_is_pad")
    cat = {f: np.concatenate([getattr(s.windows, f) for s in shards]) for f in fields}
    return window_stats(
        cat["state"], cat["action"], cat["chunk"], cat["chunk_is_pad"], cat["base_pose"]
    )


def window_stats(state, action, chunk, chunk_is_pad, base_pose) -> dict[str, dict[str, np.ndarray]]:
    """Exact stats of the per-frame features, chunks (N, CHUNK_LEN, ACTION_DIM) included.

    The stored chunk's entry is per stored value (CHUNK_LEN * ACTION_DIM, every frame, as
    LeRobot computes it for a flat feature, so LeRobot's own aggregation of per-episode
    stats stays consistent); :data:`~pipeline.constants.TARGET_CHUNK_STATS` is per action
    dimension over the non-padded entries only, the policy's normalisation.
    """
    chunk, pad = np.asarray(chunk), np.asarray(chunk_is_pad, dtype=bool)
    return {
        C.OBS_STATE: exact_stats(state, C.OBS_STATE),
        C.ACTION: exact_stats(action, C.ACTION),
        C.TARGET_CHUNK: exact_stats(chunk.reshape(len(chunk), -1), C.TARGET_CHUNK),
        C.TARGET_CHUNK_STATS: exact_stats(chunk[~pad], C.TARGET_CHUNK_STATS),
        C.ANCHOR_POSE: exact_stats(base_pose, C.ANCHOR_POSE),
    }


def write_exact_stats(ds) -> Path:
    """Recompute :func:`window_stats` of every frame of the opened ``LeRobotDataset`` ``ds``
    into its ``meta/stats.json`` (other features' entries, the images', are kept): after an
    aggregation round, or after a stock LeRobot tool rewrote the statistics."""
    cols, _ = dataset_columns(ds)

    def col(key: str) -> np.ndarray:
        return np.stack(np.asarray(cols[key]))

    stats = window_stats(
        col(C.OBS_STATE),
        col(C.ACTION),
        chunk_of(col(C.TARGET_CHUNK)),
        col(C.TARGET_CHUNK_PAD),
        col(C.ANCHOR_POSE),
    )
    return write_stats(ds.root, stats)


def export_dataset(
    shards: Sequence[FramesShard | str | Path],
    root: str | Path,
    *,
    repo_id: str,
    fps: int = 4,
    vcodec: str = "libsvtav1",
    max_windows: int | None = None,
    progress: bool = True,
    streaming: bool = STREAMING_ENCODING,
) -> ExportReport:
    """Write ``shards`` (one episode each, in order) as a LeRobot v3.0 dataset at ``root``.

    Every shard is read and validated first; images must all have the first shard's size
    and window times must be i / fps.  On any error the temporary folder is removed and
    an existing ``root`` is left untouched.
    """
    importlib.import_module("lerobot.datasets.lerobot_dataset")  # ~10 s once: not timed
    t0 = time.perf_counter()
    root = Path(root)
    loaded = [s if isinstance(s, FramesShard) else read_frames_shard(s) for s in shards]
    if not loaded:
        raise ValueError("export_dataset: no shards given")
    _check_consistent(loaded, fps)
    chosen = select_episodes(loaded, max_windows)
    stats = exact_feature_stats(chosen)
    n_windows = sum(len(s) for s in chosen)
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(root)
    try:
        _write_lerobot(
            chosen,
            tmp,
            repo_id=repo_id,
            fps=fps,
            vcodec=vcodec,
            progress=progress,
            streaming=streaming,
        )
        write_stats(tmp, stats)
        with contextlib.suppress(OSError):
            (tmp / "images").rmdir()  # LeRobot leaves it behind, empty
        n_bytes = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
        replace_dir(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ExportReport(
        root=root,
        episodes=tuple(s.name for s in chosen),
        n_episodes=len(chosen),
        n_windows=n_windows,
        n_bytes=int(n_bytes),
        seconds=time.perf_counter() - t0,
        stats=stats,
    )


def export_frame_set(
    frames: str | Path, root: str | Path, *, repo_id: str, **options
) -> ExportReport:
    """A render stage's frame set ``frames`` (its ``index.json`` and shards) as a LeRobot
    dataset at ``root``: every indexed episode, skills interleaved (:func:`round_robin`, so
    ``max_windows`` thins each skill alike), through :func:`export_dataset` with its keyword
    ``options``."""
    frames = Path(frames)
    shards = round_robin([read_frames_shard(frames / e["key"]) for e in load_frame_index(frames)])
    return export_dataset(shards, root, repo_id=repo_id, **options)


def _check_consistent(shards: Sequence[FramesShard], fps: int) -> None:
    if not isinstance(fps, int) or fps < 1:
        raise ValueError(f"export_dataset: fps must be a positive int, got {fps!r}")
    first = shards[0]
    for s in shards:
        if s.size != first.size:
            raise ValueError(
                f"{s.name}: images are {s.size[1]}x{s.size[0]}, but the first episode "
                f"{first.name} has {first.size[1]}x{first.size[0]}"
            )
        expected = np.arange(len(s)) / fps
        if not np.allclose(s.windows.times, expected, rtol=0.0, atol=1e-6):
            raise ValueError(f"{s.name}: field 'times' is not i / fps for fps={fps}")


class _CodecLogFilter(logging.Filter):
    """Drops LeRobot's "Using video codec: X" for any X but the videos' own: it also checks
    its default depth-camera encoder (HEVC), which this dataset (no depth camera) never uses."""

    def __init__(self, vcodec: str):
        super().__init__()
        self.vcodec = vcodec

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        return not text.startswith("Using video codec:") or text.endswith(f": {self.vcodec}")


@contextlib.contextmanager
def _only_codec_logged(vcodec: str):
    logger = logging.getLogger("lerobot.configs.video")
    keep = _CodecLogFilter(vcodec)
    logger.addFilter(keep)
    try:
        yield
    finally:
        logger.removeFilter(keep)


SVT_LOG_LEVEL = "1"  # SVT-AV1's levels: 0 fatal, 1 error, 2 warning, 3 info (its default)


def quiet_encoders() -> None:
    """Keep the video encoders and muxer of this process to errors.

    SVT-AV1 reads ``SVT_LOG`` at each encoder's start: errors only, not an info line per
    setting and a warning per video (a user's own ``SVT_LOG`` wins).  LeRobot's encoder
    threads hand FFmpeg's log back to FFmpeg's own printer after each video, which then
    prints the MP4 muxer's "Starting second pass: moving the moov atom" twice an episode:
    FFmpeg's level goes to errors.
    """
    import av  # lazy: av, only on this path

    os.environ.setdefault("SVT_LOG", SVT_LOG_LEVEL)
    av.logging.set_libav_level(av.logging.ERROR)


def _write_lerobot(shards, tmp: Path, *, repo_id, fps, vcodec, progress, streaming) -> None:
    """Create, fill and finalize the LeRobot dataset in ``tmp`` (a path that must not exist)."""
    quiet_encoders()
    from lerobot.configs import RGBEncoderConfig  # lazy: lerobot, only on this path
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # lazy: lerobot, only on this path
    from lerobot.utils.utils import SuppressProgressBars  # lazy: lerobot, only on this path

    height, width = shards[0].size
    with _only_codec_logged(vcodec):
        ds = LeRobotDataset.create(
            repo_id,
            fps,
            dataset_features(width, height),
            root=tmp,
            robot_type=C.ROBOT_TYPE,
            use_videos=True,
            video_backend="pyav",
            rgb_encoder=RGBEncoderConfig(vcodec=vcodec),
            streaming_encoding=streaming,
        )
    total = sum(len(s) for s in shards)
    bar = tqdm(total=total, unit="window", desc="export", disable=not progress or quiet())
    try:
        with SuppressProgressBars():  # datasets' per-episode "Map" bars; ours counts windows
            add_episodes(ds, shards, bar)
    finally:
        bar.close()


def add_episodes(ds, shards, bar=None, extra: dict | None = None) -> None:
    """Every shard as one episode (:func:`add_episode`), then ``finalize``; on any error
    the half-written dataset's writers are stopped (:func:`abandon`) and it is raised."""
    try:
        for shard in shards:
            add_episode(ds, shard, bar, extra)
        ds.finalize()
    except BaseException:
        abandon(ds)
        raise


def add_episode(ds, shard: FramesShard, bar=None, extra: dict | None = None) -> None:
    """One shard as one LeRobot episode: a frame per window, then ``save_episode``.

    ``extra``: more features, the same value in every frame (the aggregation's source).
    """
    w = shard.windows
    for i, (base, wrist) in enumerate(shard.iter_images()):
        ds.add_frame(
            {
                C.OBS_IMAGE_BASE: base,
                C.OBS_IMAGE_WRIST: wrist,
                C.OBS_STATE: w.state[i],
                C.ACTION: w.action[i],
                C.TARGET_CHUNK: w.chunk[i].reshape(-1),  # stored flat (module doc)
                C.TARGET_CHUNK_PAD: w.chunk_is_pad[i],
                C.ANCHOR_POSE: w.base_pose[i],
                "task": shard.instruction,
                **(extra or {}),
            }
        )
        if bar is not None:
            bar.update(1)
    ds.save_episode()


def abandon(ds) -> None:
    """Stop a half-written dataset's encoders and writers, so nothing writes into it later."""
    with contextlib.suppress(Exception):
        ds.writer.cancel_pending_videos()
    with contextlib.suppress(Exception):
        ds.writer.clear_episode_buffer(delete_images=True)
    with contextlib.suppress(Exception):
        ds.finalize()  # idempotent; otherwise the writer's __del__ would do it at random later
