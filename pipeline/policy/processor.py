"""The pre- and post-processor saved with every policy: quantile normalisation and decoding.

Quantile normalisation maps q01 -> -1 and q99 -> +1 per dimension (paper, Sec. IV;
LeRobot's ``NormalizationMode.QUANTILES``), with the statistics the export stage
computed exactly over the trained representation (``meta/stats.json``:
``observation.state`` and ``target.action_chunk.per_action``, the chunk's non-padded
entries per action dimension; the processor's own JSON keeps them as
``target.action_chunk``).  Values outside [q01, q99] map outside [-1, 1]; nothing is
clipped.  A dimension whose q99 - q01 is below
:data:`MIN_RANGE` (e.g. a constant one) uses that range instead, so a tiny
spread never turns into a huge scale.

``decode`` turns a normalised chunk back into absolute whole-body targets:
unnormalise, then :func:`pipeline.data.encoding.decode_chunk` against the
measured anchor pose and theta_t (delta decoding of the joints, anchor-relative
base offsets to the world frame).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline import constants as C
from pipeline.data.encoding import decode_chunk
from pipeline.infra.atomic import write_json
from pipeline.policy.base import PROCESSOR_FILE

MIN_RANGE = 1e-3
_VERSION = 1


def _vec(stats: dict, feature: str, key: str, dim: int, where: str) -> np.ndarray:
    try:
        v = np.asarray(stats[feature][key], dtype=np.float64).reshape(-1)
    except (KeyError, TypeError):
        raise ValueError(f"{where}: stats have no {feature!r} {key!r}") from None
    except ValueError:
        raise ValueError(f"{where}: {feature!r} {key!r} is not numeric") from None
    if v.shape != (dim,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{where}: {feature!r} {key!r} must be {dim} finite values, got {v}")
    return v


@dataclass(frozen=True)
class ChunkProcessor:
    """Normalisation statistics and image size of one dataset (module doc)."""

    state_q01: np.ndarray
    state_q99: np.ndarray
    chunk_q01: np.ndarray
    chunk_q99: np.ndarray
    image_size: tuple[int, int]  # (H, W) of both cameras

    def __post_init__(self) -> None:
        pairs = (
            ("state", self.state_q01, self.state_q99),
            ("chunk", self.chunk_q01, self.chunk_q99),
        )
        for name, lo, hi in pairs:
            if np.any(hi < lo):
                bad = np.flatnonzero(hi < lo).tolist()
                raise ValueError(f"{name} quantiles: q99 < q01 in dimensions {bad}")
        size = self.image_size
        if len(size) != 2 or any(isinstance(v, bool) or int(v) != v or v < 1 for v in size):
            raise ValueError(f"image_size must be two positive ints (H, W), got {size}")

    @classmethod
    def from_stats(
        cls, stats: dict, image_size, where: str = "stats", chunk_key: str = C.TARGET_CHUNK
    ) -> ChunkProcessor:
        """From a mapping feature -> stat -> list: the processor's own JSON, or with
        ``chunk_key=TARGET_CHUNK_STATS`` a dataset's ``meta/stats.json``."""
        try:
            size = (int(image_size[0]), int(image_size[1]))
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"{where}: image_size must be (H, W), got {image_size!r}") from None
        return cls(
            _vec(stats, C.OBS_STATE, "q01", C.STATE_DIM, where),
            _vec(stats, C.OBS_STATE, "q99", C.STATE_DIM, where),
            _vec(stats, chunk_key, "q01", C.ACTION_DIM, where),
            _vec(stats, chunk_key, "q99", C.ACTION_DIM, where),
            size,
        )

    @classmethod
    def from_dataset(cls, root: str | Path) -> ChunkProcessor:
        """From a LeRobot dataset folder written by the export stage."""
        root = Path(root)
        stats_path, info_path = root / "meta" / "stats.json", root / "meta" / "info.json"
        for p in (stats_path, info_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p} not found: is {root} a dataset of the export stage?")
        stats = json.loads(stats_path.read_text(encoding="utf-8"))
        info = json.loads(info_path.read_text(encoding="utf-8"))
        try:
            h, w = info["features"][C.OBS_IMAGE_BASE]["shape"][:2]
        except KeyError:
            raise ValueError(f"{info_path}: no {C.OBS_IMAGE_BASE!r} feature") from None
        if C.TARGET_CHUNK_STATS not in stats:
            raise ValueError(
                f"{stats_path}: no {C.TARGET_CHUNK_STATS!r} statistics (a stock LeRobot tool "
                f"rewrote the file?): restore them with `uam-stats {root}`"
            )
        return cls.from_stats(stats, (h, w), str(stats_path), C.TARGET_CHUNK_STATS)

    # -- normalisation (numpy or torch, any leading shape) ---------------------------
    @staticmethod
    def _scale(q01, q99, like):
        lo = np.asarray(q01)
        span = np.maximum(np.asarray(q99) - lo, MIN_RANGE)
        if isinstance(like, torch.Tensor):
            return (
                torch.as_tensor(lo, dtype=like.dtype, device=like.device),
                torch.as_tensor(span, dtype=like.dtype, device=like.device),
            )
        return lo, span

    def normalize_state(self, x):
        lo, span = self._scale(self.state_q01, self.state_q99, x)
        return 2.0 * (x - lo) / span - 1.0

    def normalize_chunk(self, x):
        lo, span = self._scale(self.chunk_q01, self.chunk_q99, x)
        return 2.0 * (x - lo) / span - 1.0

    def unnormalize_chunk(self, y):
        lo, span = self._scale(self.chunk_q01, self.chunk_q99, y)
        return (y + 1.0) * 0.5 * span + lo

    def __call__(self, batch: dict) -> dict:
        """A raw dataset batch -> the policy's batch (see ``pipeline/policy/base.py``)."""
        out = dict(batch)
        for key in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST):
            if key not in batch:  # e.g. a batch carrying precomputed frozen features instead
                continue
            img = batch[key]
            if tuple(img.shape[-2:]) != self.image_size:
                raise ValueError(
                    f"{key}: images are {tuple(img.shape[-2:])}, the policy expects "
                    f"{self.image_size} (H, W)"
                )
        out[C.OBS_STATE] = self.normalize_state(batch[C.OBS_STATE])
        if C.TARGET_CHUNK in batch:
            out[C.TARGET_CHUNK] = self.normalize_chunk(batch[C.TARGET_CHUNK])
        task = batch["task"]
        out["task"] = [task] if isinstance(task, str) else list(task)
        return out

    def decode(self, chunk_norm, anchor_pose, theta) -> np.ndarray:
        """(…, 10, 8) normalised chunk -> world-frame targets [theta*, g, p, psi] (float64)."""
        if isinstance(chunk_norm, torch.Tensor):
            chunk_norm = chunk_norm.detach().cpu().double().numpy()
        return decode_chunk(self.unnormalize_chunk(np.asarray(chunk_norm)), anchor_pose, theta)

    # -- persistence ----------------------------------------------------------------
    def to_json(self) -> dict:
        return {
            "version": _VERSION,
            "image_size": list(self.image_size),
            "stats": {
                C.OBS_STATE: {"q01": self.state_q01.tolist(), "q99": self.state_q99.tolist()},
                C.TARGET_CHUNK: {"q01": self.chunk_q01.tolist(), "q99": self.chunk_q99.tolist()},
            },
        }

    @classmethod
    def from_json(cls, data: dict, where: str = PROCESSOR_FILE) -> ChunkProcessor:
        if not isinstance(data, dict) or data.get("version") != _VERSION:
            found = data.get("version") if isinstance(data, dict) else type(data).__name__
            raise ValueError(f"{where}: processor version {found!r} != {_VERSION}")
        missing = [k for k in ("stats", "image_size") if k not in data]
        if missing:
            raise ValueError(f"{where}: processor has no {missing}")
        return cls.from_stats(data["stats"], data["image_size"], where=where)

    def save(self, directory: str | Path) -> Path:
        return write_json(Path(directory) / PROCESSOR_FILE, self.to_json())

    @classmethod
    def load(cls, directory: str | Path) -> ChunkProcessor:
        path = Path(directory) / PROCESSOR_FILE
        if not path.is_file():
            raise FileNotFoundError(f"{path} not found: not a policy checkpoint folder")
        return cls.from_json(json.loads(path.read_text(encoding="utf-8")), where=str(path))
