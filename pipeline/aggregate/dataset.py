"""The aggregated dataset: the expert's LeRobot dataset plus each round's relabelled rollouts.

Written with LeRobot's own API, one round at a time:

1. round 1 starts from the expert dataset, copied by LeRobot's ``add_features`` with a
   per-frame ``source`` feature of 0 (its parquet rewritten, its videos copied, the
   expert dataset itself untouched); a later round starts from a copy of the previous
   round's dataset;
2. ``LeRobotDataset.resume`` opens the copy for writing and every kept rollout becomes
   one more episode (:func:`pipeline.data.lerobot_export.add_episode`), ``source`` = the
   round;
3. ``meta/stats.json`` gets the exact statistics of the whole union (state, action, the
   chunk's non-padded entries, the anchor), as the export writes them.

The result is built in a hidden temporary sibling of ``out`` and renamed over it only
when complete, so ``out`` is always either absent, the previous one or the whole new one.
"""

from __future__ import annotations

import shutil
import uuid
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm.auto import tqdm

from pipeline import constants as C
from pipeline.data.frames import FramesShard
from pipeline.data.lerobot_export import add_episodes, quiet_encoders, write_exact_stats
from pipeline.data.lerobot_read import load_dataset, no_backend_fallback_warning
from pipeline.infra.atomic import replace_dir
from pipeline.infra.progress import quiet

SOURCE_FEATURE = {"dtype": "int64", "shape": (1,), "names": ["round"]}


def append_round(
    previous: str | Path,
    shards: Sequence[FramesShard],
    out: str | Path,
    *,
    repo_id: str,
    round_index: int,
    vcodec: str = "libsvtav1",
    progress: bool = True,
) -> dict:
    """``previous`` (the expert dataset, or the last round's) plus ``shards`` at ``out``.

    Returns the figures of the new dataset: episodes and frames in all and added.
    """
    from lerobot.configs import RGBEncoderConfig  # lazy: lerobot, only on this path
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.utils import SuppressProgressBars

    if round_index < 1:
        raise ValueError(f"append_round: round must be >= 1, got {round_index}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp-{uuid.uuid4().hex[:8]}"
    quiet_encoders()
    try:
        with SuppressProgressBars():
            _start_from(Path(previous), tmp, repo_id)
            ds = LeRobotDataset.resume(
                repo_id,
                root=tmp,
                video_backend="pyav",
                rgb_encoder=RGBEncoderConfig(vcodec=vcodec),
                streaming_encoding=True,
            )
            source = {C.SOURCE: np.array([round_index], dtype=np.int64)}
            total = sum(len(s) for s in shards)
            bar = tqdm(
                total=total,
                unit="window",
                desc=f"aggregate round {round_index}",
                disable=not progress or quiet(),
            )
            try:
                add_episodes(ds, shards, bar, extra=source)
            finally:
                bar.close()
        figures = write_union_stats(tmp, repo_id)
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {**figures, "added_episodes": len(shards), "added_frames": total}


def _start_from(previous: Path, tmp: Path, repo_id: str) -> None:
    """Copy ``previous`` to ``tmp``: with LeRobot's ``add_features`` if it has no source yet."""
    ds = load_dataset(previous, repo_id)
    if C.SOURCE in ds.meta.features:
        shutil.copytree(previous, tmp)
        return
    from lerobot.datasets.dataset_tools import add_features  # lazy: lerobot, only on this path

    zeros = np.zeros((int(ds.meta.total_frames), 1), dtype=np.int64)
    with no_backend_fallback_warning():  # add_features opens the copy with no backend
        add_features(ds, {C.SOURCE: (zeros, dict(SOURCE_FEATURE))}, output_dir=tmp, repo_id=repo_id)
    _add_source_episode_stats(tmp)


def _add_source_episode_stats(root: Path) -> None:
    """Give the copied episodes' metadata the per-episode stats of their ``source`` (all 0).

    LeRobot 0.6.1's ``add_features`` copies ``meta/episodes`` as it was, without the new
    feature's ``stats/<feature>/*`` columns, while every episode ``resume`` appends has
    them, and LeRobot then refuses to read the two files together.  The columns are the
    ones LeRobot writes for the other per-frame features (min, max, mean, std, count and
    the quantiles), for a constant 0.
    """
    for path in sorted((root / "meta" / "episodes").glob("*/*.parquet")):
        table = pq.read_table(path)
        lengths = table.column("length").to_pylist()
        prefix = f"stats/{C.OBS_STATE}/"
        for name in [c for c in table.column_names if c.startswith(prefix)]:
            stat = name[len(prefix) :]
            if stat == "count":
                values = pa.array([[int(n)] for n in lengths], pa.list_(pa.int64()))
            else:
                values = pa.array([[0.0] for _ in lengths], pa.list_(pa.float64()))
            table = table.append_column(f"stats/{C.SOURCE}/{stat}", values)
        pq.write_table(table, path)


def write_union_stats(root: Path, repo_id: str) -> dict:
    """Exact stats of every frame of the dataset at ``root`` into its ``meta/stats.json``."""
    ds = load_dataset(root, repo_id)
    write_exact_stats(ds)
    source = np.asarray(ds.hf_dataset.with_format("numpy")[C.SOURCE]).reshape(-1)
    return {
        "episodes": int(ds.meta.total_episodes),
        "frames": int(ds.meta.total_frames),
        "expert_frames": int((source == 0).sum()),
    }
