"""ChunkProcessor (pipeline/policy/processor.py): quantile normalisation, decoding, persistence."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.data.encoding import decode_chunk
from pipeline.policy.base import PROCESSOR_FILE
from pipeline.policy.processor import MIN_RANGE, ChunkProcessor


def _stats(seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    s_lo = rng.uniform(-2, 0, C.STATE_DIM)
    c_lo = rng.uniform(-1, 0, C.ACTION_DIM)
    s_hi = s_lo + rng.uniform(0.5, 3, C.STATE_DIM)
    c_hi = c_lo + rng.uniform(0.1, 2, C.ACTION_DIM)
    c_hi[3] = c_lo[3]  # a constant dimension (e.g. a gripper never used)
    c_hi[5] = c_lo[5] + 1e-6  # a tiny spread
    return {
        C.OBS_STATE: {"q01": s_lo.tolist(), "q99": s_hi.tolist(), "mean": [0.0] * 8},
        C.TARGET_CHUNK: {"q01": c_lo.tolist(), "q99": c_hi.tolist()},
    }


@pytest.fixture
def proc() -> ChunkProcessor:
    return ChunkProcessor.from_stats(_stats(), (64, 48))


def test_quantiles_map_to_plus_minus_one(proc):
    for norm, lo, hi in (
        (proc.normalize_state, proc.state_q01, proc.state_q99),
        (proc.normalize_chunk, proc.chunk_q01, proc.chunk_q99),
    ):
        wide = hi - lo >= MIN_RANGE
        np.testing.assert_allclose(norm(lo), -1.0, atol=1e-12)
        np.testing.assert_allclose(norm(hi)[wide], 1.0, atol=1e-12)
    # outside [q01, q99] is not clipped
    far = proc.chunk_q99 + (proc.chunk_q99 - proc.chunk_q01)
    assert np.all(proc.normalize_chunk(far)[[0, 1, 2, 4, 6, 7]] > 2.9)


def test_min_range_for_constant_and_tiny_spreads(proc):
    x = proc.chunk_q01.copy()
    x[3] += MIN_RANGE / 2
    x[5] += MIN_RANGE
    y = proc.normalize_chunk(x)
    assert y[3] == pytest.approx(0.0) and y[5] == pytest.approx(1.0)  # span = MIN_RANGE
    assert np.all(np.isfinite(proc.normalize_chunk(proc.chunk_q01 + 10.0)))


def test_normalize_unnormalize_round_trip_numpy_and_torch(proc):
    rng = np.random.default_rng(1)
    chunk = rng.normal(size=(5, C.CHUNK_LEN, C.ACTION_DIM))
    np.testing.assert_allclose(
        proc.unnormalize_chunk(proc.normalize_chunk(chunk)), chunk, atol=1e-12
    )
    t = torch.tensor(chunk, dtype=torch.float32)
    back = proc.unnormalize_chunk(proc.normalize_chunk(t))
    assert back.dtype == torch.float32 and torch.allclose(back, t, atol=1e-4)
    np.testing.assert_allclose(
        proc.normalize_chunk(t).numpy(), proc.normalize_chunk(chunk), atol=1e-3
    )


def test_call_normalises_a_raw_batch(proc):
    b = 2
    raw = {
        C.OBS_IMAGE_BASE: torch.rand(b, 3, 64, 48),
        C.OBS_IMAGE_WRIST: torch.rand(b, 3, 64, 48),
        C.OBS_STATE: torch.tensor(np.stack([proc.state_q01, proc.state_q99]), dtype=torch.float32),
        C.TARGET_CHUNK: torch.zeros(b, C.CHUNK_LEN, C.ACTION_DIM),
        "task": "water the plant pot",
    }
    out = proc(raw)
    assert torch.allclose(out[C.OBS_STATE][0], torch.full((8,), -1.0), atol=1e-5)
    assert torch.allclose(out[C.OBS_STATE][1], torch.full((8,), 1.0), atol=1e-5)
    assert torch.allclose(out[C.TARGET_CHUNK], proc.normalize_chunk(raw[C.TARGET_CHUNK]))
    assert out["task"] == ["water the plant pot"]
    assert out[C.OBS_IMAGE_BASE] is raw[C.OBS_IMAGE_BASE]
    assert torch.equal(raw[C.TARGET_CHUNK], torch.zeros(b, C.CHUNK_LEN, C.ACTION_DIM))  # untouched
    no_target = proc({k: v for k, v in raw.items() if k != C.TARGET_CHUNK})
    assert C.TARGET_CHUNK not in no_target
    # a batch with precomputed features instead of images (the training loop's cache)
    features = {k: v for k, v in raw.items() if "images" not in k}
    features["features.vision"] = torch.zeros(b, 2, 4, 1280)
    assert torch.equal(proc(features)["features.vision"], features["features.vision"])


def test_image_size_error(proc):
    raw = {
        C.OBS_IMAGE_BASE: torch.rand(1, 3, 64, 48),
        C.OBS_IMAGE_WRIST: torch.rand(1, 3, 48, 64),
        C.OBS_STATE: torch.zeros(1, 8),
        "task": ["x"],
    }
    with pytest.raises(ValueError, match=r"observation.images.wrist.*\(48, 64\).*\(64, 48\)"):
        proc(raw)


def test_decode_matches_encoding_decode_chunk(proc):
    rng = np.random.default_rng(2)
    norm = rng.normal(size=(3, C.CHUNK_LEN, C.ACTION_DIM))
    anchor = rng.normal(size=(3, 4))
    theta = rng.normal(size=(3, 3))
    want = decode_chunk(proc.unnormalize_chunk(norm), anchor, theta)
    np.testing.assert_array_equal(proc.decode(norm, anchor, theta), want)
    from_torch = proc.decode(torch.tensor(norm), anchor, theta)
    np.testing.assert_array_equal(from_torch, want)
    assert from_torch.dtype == np.float64 and from_torch.shape == (3, C.CHUNK_LEN, 8)


def _same(a: ChunkProcessor, b: ChunkProcessor) -> bool:
    arrays = ("state_q01", "state_q99", "chunk_q01", "chunk_q99")
    return a.image_size == b.image_size and all(
        np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays
    )


def test_save_load_round_trip(proc, tmp_path):
    path = proc.save(tmp_path)
    assert path.name == PROCESSOR_FILE and json.loads(path.read_text())["version"] == 1
    assert _same(ChunkProcessor.load(tmp_path), proc)
    with pytest.raises(FileNotFoundError):
        ChunkProcessor.load(tmp_path / "missing")
    data = json.loads(path.read_text())
    for broken, message in (
        ({**data, "version": 2}, "version"),
        ({k: v for k, v in data.items() if k != "stats"}, "stats"),
        ([1, 2], "version"),
    ):
        path.write_text(json.dumps(broken))
        with pytest.raises(ValueError, match=message):
            ChunkProcessor.load(tmp_path)


def test_bad_stats_are_named():
    stats = _stats()
    with pytest.raises(ValueError, match=r"no 'target\.action_chunk' 'q99'"):
        ChunkProcessor.from_stats(
            {C.OBS_STATE: stats[C.OBS_STATE], C.TARGET_CHUNK: {"q01": [0] * 8}}, (8, 8)
        )
    short = {**stats, C.OBS_STATE: {"q01": [0.0] * 7, "q99": [1.0] * 7}}
    with pytest.raises(ValueError, match="must be 8 finite values"):
        ChunkProcessor.from_stats(short, (8, 8))
    flipped = {**stats, C.OBS_STATE: {"q01": [1.0] * 8, "q99": [0.0] * 8}}
    with pytest.raises(ValueError, match="q99 < q01"):
        ChunkProcessor.from_stats(flipped, (8, 8))
    with pytest.raises(ValueError, match="image_size"):
        ChunkProcessor.from_stats(stats, (0, 8))
    with pytest.raises(ValueError, match="image_size"):
        ChunkProcessor.from_stats(stats, "big")


def test_from_dataset(tmp_path):
    meta = tmp_path / "meta"
    meta.mkdir()
    stats = _stats()  # a dataset's file: per-entry chunk stats, and the per-action ones
    dataset_stats = {
        C.OBS_STATE: stats[C.OBS_STATE],
        C.TARGET_CHUNK: {"q01": [0.0] * 80, "q99": [1.0] * 80},
        C.TARGET_CHUNK_STATS: stats[C.TARGET_CHUNK],
    }
    (meta / "stats.json").write_text(json.dumps(dataset_stats))
    info = {"features": {C.OBS_IMAGE_BASE: {"dtype": "video", "shape": [96, 128, 3]}}}
    (meta / "info.json").write_text(json.dumps(info))
    proc = ChunkProcessor.from_dataset(tmp_path)
    assert proc.image_size == (96, 128)
    assert _same(proc, ChunkProcessor.from_stats(_stats(), (96, 128)))
    del dataset_stats[C.TARGET_CHUNK_STATS]  # as after a stock tool's rewrite
    (meta / "stats.json").write_text(json.dumps(dataset_stats))
    with pytest.raises(ValueError, match=r"per_action.*uam-stats"):
        ChunkProcessor.from_dataset(tmp_path)
    with pytest.raises(FileNotFoundError, match="export stage"):
        ChunkProcessor.from_dataset(tmp_path / "nothing")
