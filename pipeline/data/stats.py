"""Exact global statistics in LeRobot's ``meta/stats.json`` schema.

LeRobot 0.6.1 estimates quantiles per episode from 5000-bin histograms and merges
them across episodes as a count-weighted average of the per-episode quantiles,
which is not the global quantile.  Quantile normalisation (q01/q99 -> [-1, 1],
``NormalizationMode.QUANTILES`` in ``lerobot/processor/normalize_processor.py``)
must be computed on exactly the representation the policy trains on, so the
export overwrites those entries with the exact values computed here: numpy's
default (linear) quantiles in float64 over all N rows at once.

Schema (as LeRobot writes it): per feature a dict of ``min``, ``max``, ``mean``,
``std`` (population, ddof=0), ``q01``, ``q10``, ``q50``, ``q90``, ``q99`` of shape
(D,) — the trailing axis of the rows given — and ``count`` of shape (1,).
LeRobot's own count is the number of frames; here it is the number of rows the
statistics were taken over (for the chunk's per-action entry: the non-padded
(window, k) entries, :func:`pipeline.data.lerobot_export.window_stats`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from pipeline.infra.atomic import write_json

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
STAT_KEYS = ("min", "max", "mean", "std", "count", *QUANTILES)
STATS_PATH = Path("meta") / "stats.json"


def exact_stats(values, name: str = "feature") -> dict[str, np.ndarray]:
    """Exact statistics over the rows of ``values`` (N, D), in float64.

    Leading axes are flattened into N when ``values.ndim > 2``; a 1-D array is one
    column.  Raises ValueError naming ``name`` on empty or non-finite input.
    """
    try:
        a = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"stats of {name!r}: not numeric ({exc})") from exc
    if a.ndim == 0:
        raise ValueError(f"stats of {name!r}: a scalar, expected an (N, D) array")
    a = a.reshape(-1, 1) if a.ndim == 1 else a.reshape(-1, a.shape[-1])
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"stats of {name!r}: empty input of shape {np.shape(values)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"stats of {name!r}: input contains NaN or inf")
    out = {
        "min": a.min(axis=0),
        "max": a.max(axis=0),
        "mean": a.mean(axis=0),
        "std": a.std(axis=0),
        "count": np.array([a.shape[0]], dtype=np.int64),
    }
    qs = np.quantile(a, list(QUANTILES.values()), axis=0)
    out.update({key: qs[j] for j, key in enumerate(QUANTILES)})
    return out


def stats_to_json(stats: Mapping[str, np.ndarray]) -> dict[str, list]:
    """One feature's statistics as JSON lists (floats; ``count`` as a list of int)."""
    out = {}
    for key, value in stats.items():
        arr = np.asarray(value)
        if key == "count":
            out[key] = [int(v) for v in arr.reshape(-1)]
        else:
            out[key] = np.asarray(arr, dtype=np.float64).tolist()
    return out


def read_stats_json(root: str | Path) -> dict:
    """The raw ``meta/stats.json`` of a dataset (empty dict when there is none)."""
    path = Path(root) / STATS_PATH
    if not path.is_file():
        return {}
    return json.loads(path.read_text(encoding="utf-8"))


def write_stats(root: str | Path, stats_by_feature: Mapping[str, Mapping[str, np.ndarray]]) -> Path:
    """Merge ``stats_by_feature`` into ``root/meta/stats.json``, atomically.

    Entries of the given features are replaced whole; every other feature's entry
    (e.g. LeRobot's image statistics) is kept as it was.
    """
    merged = read_stats_json(root)
    for feature, stats in stats_by_feature.items():
        missing = set(STAT_KEYS) - set(stats)
        if missing:
            raise ValueError(f"stats of {feature!r}: missing {sorted(missing)}")
        merged[feature] = stats_to_json(stats)
    return write_json(Path(root) / STATS_PATH, merged)
