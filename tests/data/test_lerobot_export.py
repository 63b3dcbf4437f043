"""The LeRobot export: stock loading, the stock chunk, exact stats, determinism, atomicity."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.data.encoding import chunk_from_stock
from pipeline.data.frames import png_path, read_frames_shard
from pipeline.data.lerobot_export import (
    dataset_features,
    export_dataset,
    export_frame_set,
    round_robin,
    select_episodes,
)
from pipeline.data.lerobot_read import chunk_of, load_dataset
from tests.data.test_frames import make_shard

REPO = "local/uam-test"
LENGTHS = (8, 6, 11)
SIZE = 32


@pytest.fixture(autouse=True)
def _offline(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """Three synthetic shards (folders, windows, images) of different lengths."""
    parent = tmp_path_factory.mktemp("shards")
    tasks = ("grasp_bottle", "water_plant", "store_block")
    return [
        make_shard(parent, task=task, seed=seed, n=n, size=SIZE)
        for seed, (task, n) in enumerate(zip(tasks, LENGTHS, strict=True))
    ]


@pytest.fixture(scope="module")
def exported(source, tmp_path_factory):
    root = tmp_path_factory.mktemp("export") / "dataset"
    report = export_dataset([s[0] for s in source], root, repo_id=REPO, progress=False)
    return root, report


def _cat(source, field):
    return np.concatenate([getattr(s[1], field) for s in source])


def test_report_and_info(exported):
    root, report = exported
    assert (report.n_episodes, report.n_windows) == (3, sum(LENGTHS))
    assert report.episodes == ("grasp_bottle/0", "water_plant/1", "store_block/2")
    assert report.n_bytes == sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == C.ROBOT_TYPE and info["codebase_version"] == "v3.0"
    assert info["fps"] == 4 and info["total_episodes"] == 3 and info["total_frames"] == 25
    for key, ft in dataset_features(SIZE, SIZE).items():
        assert info["features"][key]["dtype"] == ft["dtype"]
        assert tuple(info["features"][key]["shape"]) == ft["shape"]
    assert not [p for p in root.parent.iterdir() if p.name.startswith(".")]  # no temp left


def test_stock_dataset_gives_the_windows(exported, source):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = exported
    ds = LeRobotDataset(REPO, root=root, video_backend="pyav")
    assert len(ds) == 25 and ds.num_episodes == 3
    i = 0
    for ep, (folder, w, base, wrist) in enumerate(source):
        instruction = read_frames_shard(folder).instruction
        for k in range(len(w)):
            s = ds[i]
            assert int(s["episode_index"]) == ep and int(s["frame_index"]) == k
            assert s["task"] == instruction
            for key, src in ((C.OBS_IMAGE_BASE, base[k]), (C.OBS_IMAGE_WRIST, wrist[k])):
                img = s[key].numpy()
                assert img.shape == (3, SIZE, SIZE) and img.dtype == np.float32
                assert 0.0 <= img.min() and img.max() <= 1.0
                err = np.abs(img.transpose(1, 2, 0) - src / 255.0).mean()
                assert err < 0.08, (key, ep, k, err)
            for key, field in (
                (C.OBS_STATE, "state"),
                (C.ACTION, "action"),
                (C.TARGET_CHUNK, "chunk"),
                (C.TARGET_CHUNK_PAD, "chunk_is_pad"),
                (C.ANCHOR_POSE, "base_pose"),
            ):
                got, want = s[key].numpy(), getattr(w, field)[k]
                got = chunk_of(got) if key == C.TARGET_CHUNK else got  # stored flat
                assert got.dtype == want.dtype and np.array_equal(got, want), (key, ep, k)
            i += 1


def test_stock_chunk_through_the_processor_is_the_target_chunk(exported):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = exported
    fps = 4
    delta = {C.ACTION: [k / fps for k in range(C.CHUNK_LEN)]}
    ds = LeRobotDataset(REPO, root=root, video_backend="pyav", delta_timestamps=delta)
    mine = load_dataset(root, REPO, chunk=True)
    assert mine.delta_timestamps == delta
    n_pad = 0
    for i in range(len(ds)):
        s = ds[i]
        chunk = chunk_from_stock(
            s[C.ACTION].numpy(), s[C.ANCHOR_POSE].numpy(), s[C.OBS_STATE].numpy()
        )
        assert np.array_equal(chunk, chunk_of(s[C.TARGET_CHUNK].numpy())), i
        assert np.array_equal(s["action_is_pad"].numpy(), s[C.TARGET_CHUNK_PAD].numpy()), i
        n_pad += int(s["action_is_pad"].sum())
    expected = sum(max(0, i + C.CHUNK_LEN - n) for n in LENGTHS for i in range(n))
    assert n_pad == expected > 0  # LeRobot clamps to the episode end and flags the padding


def test_stats_are_exact(exported, source):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, report = exported
    stats = json.loads((root / "meta" / "stats.json").read_text())
    chunk, pad = _cat(source, "chunk"), _cat(source, "chunk_is_pad")
    arrays = {
        C.OBS_STATE: _cat(source, "state"),
        C.ACTION: _cat(source, "action"),
        C.TARGET_CHUNK: chunk.reshape(len(chunk), -1),  # the stored (flat) feature's
        C.TARGET_CHUNK_STATS: chunk[~pad],  # per action dimension, non-padded entries
        C.ANCHOR_POSE: _cat(source, "base_pose"),
    }
    assert arrays[C.TARGET_CHUNK_STATS].shape == (int((~pad).sum()), 8) and pad.any()
    for key, x in arrays.items():
        x = x.astype(np.float64)
        st = {k: np.array(v) for k, v in stats[key].items()}
        assert st["q99"].shape == (x.shape[1],) and st["count"].tolist() == [x.shape[0]]
        for q in (1, 10, 50, 90, 99):
            assert np.array_equal(st[f"q{q:02d}"], np.quantile(x, q / 100, axis=0)), (key, q)
        assert np.array_equal(st["min"], x.min(0)) and np.array_equal(st["max"], x.max(0))
        assert np.array_equal(st["mean"], x.mean(0)) and np.array_equal(st["std"], x.std(0))
        assert all(np.array_equal(st[k], report.stats[key][k]) for k in st)
    assert np.array(stats[C.OBS_IMAGE_BASE]["mean"]).shape == (3, 1, 1)  # LeRobot's, kept
    ds = LeRobotDataset(REPO, root=root, video_backend="pyav")  # the stats LeRobot serves
    for key in (C.TARGET_CHUNK, C.TARGET_CHUNK_STATS):
        assert np.array_equal(ds.meta.stats[key]["q01"], report.stats[key]["q01"])


def test_export_is_deterministic(exported, source, tmp_path):
    root, _ = exported
    again = tmp_path / "again"
    export_dataset([s[0] for s in source], again, repo_id=REPO, progress=False)
    files = sorted(p.relative_to(root) for p in (root / "data").rglob("*.parquet"))
    assert files and files == sorted(
        p.relative_to(again) for p in (again / "data").rglob("*.parquet")
    )
    for rel in files:
        assert (root / rel).read_bytes() == (again / rel).read_bytes(), rel
    stats = "meta/stats.json"
    assert (root / stats).read_bytes() == (again / stats).read_bytes()


def _broken_second(source, tmp_path):
    """Shards whose second one loses a PNG after validation: the export fails midway."""
    shards = [read_frames_shard(s[0]) for s in source]
    copy = tmp_path / "broken"
    shutil.copytree(shards[1].folder, copy)
    broken = read_frames_shard(copy)
    png_path(copy, "wrist", 3).unlink()
    return [shards[0], broken, shards[2]]


def test_failed_export_leaves_no_root_and_no_temp(source, tmp_path):
    root = tmp_path / "out" / "dataset"
    with pytest.raises(ValueError, match=r"water_plant/1: missing image file wrist/00003.png"):
        export_dataset(_broken_second(source, tmp_path), root, repo_id=REPO, progress=False)
    assert not root.exists()
    assert list(root.parent.iterdir()) == []


def test_failed_export_keeps_the_previous_root(exported, source, tmp_path):
    root = tmp_path / "dataset"
    export_dataset([source[0][0]], root, repo_id=REPO, progress=False)
    before = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    with pytest.raises(ValueError, match=r"water_plant/1"):
        export_dataset(_broken_second(source, tmp_path), root, repo_id=REPO, progress=False)
    after = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken", "dataset"]
    assert len(load_dataset(root, REPO)) == LENGTHS[0]


def test_max_windows_takes_whole_episodes(source, tmp_path):
    shards = [read_frames_shard(s[0]) for s in source]
    assert [len(s) for s in select_episodes(shards, 14)] == [8, 6]
    assert [len(s) for s in select_episodes(shards, 13)] == [8]
    assert [len(s) for s in select_episodes(shards, None)] == list(LENGTHS)
    with pytest.raises(ValueError, match="max_windows=5"):
        select_episodes(shards, 5)
    report = export_dataset(shards, tmp_path / "ds", repo_id=REPO, max_windows=24, progress=False)
    assert (report.n_episodes, report.n_windows) == (2, 14)
    info = json.loads((tmp_path / "ds" / "meta" / "info.json").read_text())
    assert (info["total_episodes"], info["total_frames"]) == (2, 14)
    stats = json.loads((tmp_path / "ds" / "meta" / "stats.json").read_text())
    assert stats[C.OBS_STATE]["count"] == [14]


def test_images_of_another_size_are_refused(source, tmp_path):
    other, *_ = make_shard(tmp_path, task="discard_bottle", seed=9, n=6, size=2 * SIZE)
    root = tmp_path / "ds"
    with pytest.raises(ValueError, match=r"discard_bottle/9: images are 64x64.*grasp_bottle/0"):
        export_dataset([source[0][0], other], root, repo_id=REPO, progress=False)
    assert not root.exists()


# ``lerobot-train`` with a stock ACT policy on an export, its checkpoint's features and the
# runtime serving it: tests/runtime/serving/test_lerobot_stock.py (one training serves both).


def test_round_robin_interleaves_skills_so_a_budget_thins_each_alike(tmp_path):
    shards = [
        read_frames_shard(make_shard(tmp_path, task=task, seed=seed, n=4)[0])
        for task, seeds in (("grasp_bottle", (0, 1, 2)), ("water_plant", (10, 11)))
        for seed in seeds
    ]
    order = [s.name for s in round_robin(shards)]
    assert order == [
        "grasp_bottle/0",
        "water_plant/10",
        "grasp_bottle/1",
        "water_plant/11",
        "grasp_bottle/2",
    ]
    kept = select_episodes(round_robin(shards), 8)
    assert [s.name for s in kept] == ["grasp_bottle/0", "water_plant/10"]


def test_a_frame_set_exports_its_indexed_episodes_skills_interleaved(tmp_path):
    frames = tmp_path / "frames"
    keys = ["grasp_bottle/0", "grasp_bottle/1", "water_plant/10"]  # the index: skill by skill
    for key in keys:
        task, seed = key.split("/")
        make_shard(frames, task=task, seed=int(seed), n=4)
    (frames / "index.json").write_text(json.dumps({"episodes": [{"key": k} for k in keys]}))
    report = export_frame_set(frames, tmp_path / "ds", repo_id=REPO, max_windows=8, progress=False)
    assert report.episodes == ("grasp_bottle/0", "water_plant/10")  # each skill thinned alike
    assert load_dataset(tmp_path / "ds", REPO).meta.total_episodes == 2
    with pytest.raises(FileNotFoundError, match="run the render stage first"):
        export_frame_set(tmp_path / "none", tmp_path / "ds2", repo_id=REPO, progress=False)


def test_the_encoder_prints_no_info_lines_and_the_logged_codec_is_the_files(
    source, tmp_path, capfd, caplog
):
    """SVT-AV1 writes an info line per setting to the process's stderr (C stdio), and FFmpeg's
    MP4 muxer one per video; the export keeps both to errors, and what LeRobot logs as the
    codec is the one in the videos."""
    with caplog.at_level("INFO"):
        export_dataset([s[0] for s in source], tmp_path / "d", repo_id=REPO, progress=False)
    err = capfd.readouterr().err
    assert "Svt[info]" not in err and "moov atom" not in err, err[:500]
    codecs = [r.getMessage() for r in caplog.records if "video codec" in r.getMessage()]
    info = json.loads((tmp_path / "d" / "meta" / "info.json").read_text())
    video = info["features"][C.OBS_IMAGE_BASE]["info"]["video.codec"]
    assert video == "av1" and all("libsvtav1" in c for c in codecs), codecs


def test_lerobots_pyav_fallback_warning_is_dropped_only_inside(caplog):
    import logging

    from pipeline.data.lerobot_read import no_backend_fallback_warning

    logger = logging.getLogger("lerobot.utils.import_utils")
    text = "'torchcodec' is installed but cannot be loaded. Falling back to 'pyav' as a default"
    with caplog.at_level("WARNING", logger=logger.name):
        with no_backend_fallback_warning():
            logger.warning(text)
            logger.warning("another warning")
        logger.warning(text)
    said = [r.getMessage() for r in caplog.records]
    assert said == ["another warning", text]


def test_the_docs_give_the_pyav_backend_beside_the_stock_commands():
    root = Path(__file__).resolve().parents[2]
    readme = (root / "README.md").read_text()
    assert "--dataset.video_backend=pyav" in readme and "libtorchcodec" in readme
    stock = (root / "docs" / "stock_lerobot.md").read_text()
    for policy in ("act", "diffusion"):
        command = stock.split(f"--policy.type={policy}", 1)[1].split("```", 1)[0]
        assert "--dataset.video_backend=pyav" in command, policy
