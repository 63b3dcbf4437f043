"""Render-stage shards: round trip and validation (also the synthetic shards other tests use)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from safetensors.numpy import load_file, save_file

from pipeline.data.frames import (
    WINDOWS_FILE,
    FramesShard,
    png_path,
    read_frames_shard,
    write_frames_shard,
)
from pipeline.data.windows import EpisodeWindows, build_windows

RECORD_DT = 0.05


def make_record(seed: int, n_windows: int) -> dict[str, np.ndarray]:
    """A smooth synthetic rollout record of exactly ``n_windows`` windows."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_windows * 5 + 1) * RECORD_DT
    a, f = rng.uniform(0.2, 1.0, 8), rng.uniform(0.3, 1.5, 8)
    yaw = 3.0 + a[0] * np.sin(f[0] * t)  # crosses +pi: exercises the wrap
    half = yaw / 2
    quat = np.stack([np.cos(half), 0 * t, 0 * t, np.sin(half)], -1)
    pos = np.stack([a[i] * np.sin(f[i] * t + i) for i in range(3)], -1) + np.array([1.0, -2.0, 1.5])
    theta = np.stack([a[3 + i] * np.cos(f[3 + i] * t) for i in range(3)], -1)
    return {
        "t": t,
        "base_pos": pos,
        "base_quat": quat,
        "base_vel": np.gradient(pos, t, axis=0),
        "theta": theta,
        "ref_pos": pos + 0.05 * rng.normal(size=3),
        "ref_yaw": yaw + 0.1,
        "ref_theta": theta + 0.02,
        "ref_grip": (t > t[-1] / 2).astype(np.float64),
    }


def make_images(seed: int, n: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Blocky random-ish (n, size, size, 3) uint8 base and wrist images (video-friendly)."""
    rng = np.random.default_rng(1000 + seed)
    blocks = rng.integers(0, 256, (2, n, size // 8, size // 8, 3), dtype=np.uint8)
    imgs = np.repeat(np.repeat(blocks, 8, axis=2), 8, axis=3)
    return imgs[0], imgs[1]


def make_shard(
    parent: Path, task: str = "grasp_bottle", seed: int = 0, n: int = 8, size: int = 32
) -> tuple[Path, EpisodeWindows, np.ndarray, np.ndarray]:
    """Write one synthetic shard folder under ``parent``; returns (folder, windows, base, wrist)."""
    folder = Path(parent) / task / str(seed)
    folder.mkdir(parents=True)
    windows = build_windows(make_record(seed, n), name=f"{task}/{seed}")
    base, wrist = make_images(seed, n, size)
    meta = {
        "task": task,
        "seed": seed,
        "instruction": f"{task.replace('_', ' ')} number {seed}",
        "width": size,
        "height": size,
        "preset": "test",
    }
    write_frames_shard(folder, windows, base, wrist, meta)
    return folder, windows, base, wrist


def test_round_trip(tmp_path):
    folder, windows, base, wrist = make_shard(tmp_path, seed=3, n=7)
    shard = read_frames_shard(folder)
    assert isinstance(shard, FramesShard)
    assert shard.name == "grasp_bottle/3" and len(shard) == 7
    assert shard.meta["n_windows"] == 7 and shard.meta["preset"] == "test"
    for field in ("times", "record_index", "state", "base_pose", "action", "chunk"):
        got, want = getattr(shard.windows, field), getattr(windows, field)
        assert got.dtype == want.dtype and np.array_equal(got, want), field
    assert shard.windows.chunk_is_pad.dtype == np.bool_
    assert np.array_equal(shard.windows.chunk_is_pad, windows.chunk_is_pad)
    pairs = list(shard.iter_images())
    assert len(pairs) == 7
    for i, (b, w) in enumerate(pairs):
        assert b.dtype == np.uint8 and b.shape == (32, 32, 3)
        assert np.array_equal(b, base[i]) and np.array_equal(w, wrist[i])
    assert not list(folder.glob(".*.tmp"))


def test_write_record_and_input_checks(tmp_path):
    folder = tmp_path / "shard"
    folder.mkdir()
    windows = build_windows(make_record(0, 6))
    base, wrist = make_images(0, 6, 32)
    meta = {"task": "t", "seed": 1, "instruction": "do it", "width": 32, "height": 32}
    with pytest.raises(ValueError, match=r"t/1: meta has no field 'preset'"):
        write_frames_shard(folder, windows, base, wrist, meta)
    meta["preset"] = "p"
    with pytest.raises(ValueError, match=r"t/1: wrist images"):
        write_frames_shard(folder, windows, base, wrist[:5], meta)
    rec = write_frames_shard(folder, windows, base, wrist, meta)
    assert rec["n_windows"] == 6 and rec["instruction"] == "do it"
    assert rec["bytes"] == sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    json.dumps(rec)


def _rewrite_arrays(folder: Path, edit) -> None:
    path = folder / WINDOWS_FILE
    from safetensors import safe_open

    with safe_open(str(path), "np") as f:
        meta = f.metadata()
    arrays = load_file(str(path))
    edit(arrays)
    save_file(arrays, str(path), metadata=meta)


def _drop(key):
    return lambda a: a.pop(key)


def _nan_state(a):
    a["state"][2, 4] = np.nan


def _short_action(a):
    a["action"] = a["action"][:-1]


def _float_pad(a):
    a["chunk_is_pad"] = a["chunk_is_pad"].astype(np.float32)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (_drop("chunk"), r"grasp_bottle/5: field 'chunk' is missing"),
        (_nan_state, r"grasp_bottle/5: field 'state' contains NaN"),
        (_short_action, r"grasp_bottle/5: field 'action' has 7 windows"),
        (_float_pad, r"grasp_bottle/5: field 'chunk_is_pad' has dtype float32"),
    ],
)
def test_corrupt_arrays_are_refused(tmp_path, edit, message):
    folder, *_ = make_shard(tmp_path, seed=5)
    read_frames_shard(folder)  # valid before the edit
    _rewrite_arrays(folder, edit)
    with pytest.raises(ValueError, match=message):
        read_frames_shard(folder)


def test_missing_png_is_refused(tmp_path):
    folder, *_ = make_shard(tmp_path, seed=2)
    png_path(folder, "wrist", 4).unlink()
    with pytest.raises(ValueError, match=r"grasp_bottle/2: missing image file wrist/00004.png"):
        read_frames_shard(folder)


def test_png_of_wrong_size_or_mode_is_refused(tmp_path):
    folder, *_ = make_shard(tmp_path, seed=4)
    Image.new("RGB", (16, 32)).save(png_path(folder, "base", 1))
    with pytest.raises(
        ValueError, match=r"grasp_bottle/4: image file base/00001.png is PNG RGB 16x32"
    ):
        read_frames_shard(folder)
    Image.new("RGB", (32, 32)).save(png_path(folder, "base", 1))
    read_frames_shard(folder)
    Image.new("L", (32, 32)).save(png_path(folder, "wrist", 0))
    with pytest.raises(ValueError, match=r"grasp_bottle/4: image file wrist/00000.png is PNG L"):
        read_frames_shard(folder)


def test_png_corrupted_after_read_is_refused_on_load(tmp_path):
    folder, *_ = make_shard(tmp_path, seed=6)
    shard = read_frames_shard(folder)
    png_path(folder, "base", 3).unlink()
    shard.images(2)
    with pytest.raises(ValueError, match=r"grasp_bottle/6: missing image file base/00003.png"):
        shard.images(3)


def test_missing_windows_file_is_refused(tmp_path):
    folder, *_ = make_shard(tmp_path, seed=7)
    (folder / WINDOWS_FILE).unlink()
    with pytest.raises(ValueError, match=r"grasp_bottle/7: missing file windows.safetensors"):
        read_frames_shard(folder)
