"""The aggregated dataset: LeRobot's API appends the rollouts, the expert dataset untouched."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.aggregate.dataset import append_round
from pipeline.data.lerobot_read import chunk_of, load_dataset
from pipeline.data.stats import exact_stats, read_stats_json
from tests.aggregate.conftest import REPO


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _column(ds, key):
    col = np.stack(np.asarray(ds.hf_dataset.with_format("numpy")[:][key]))
    return chunk_of(col) if key == C.TARGET_CHUNK else col  # the chunk is stored flat


@pytest.fixture(scope="module")
def round1(expert_root, rollout_shards, tmp_path_factory):
    before = _files(expert_root)
    out = tmp_path_factory.mktemp("agg") / "round1"
    figures = append_round(
        expert_root, rollout_shards, out, repo_id=REPO, round_index=1, progress=False
    )
    assert _files(expert_root) == before  # the expert dataset is read, never written
    return out, figures


def test_round_one_is_the_expert_episodes_then_the_rollouts_with_their_source(
    expert_root, rollout_shards, round1
):
    out, figures = round1
    assert figures == {
        "episodes": 5,
        "frames": 26,
        "expert_frames": 18,
        "added_episodes": 2,
        "added_frames": 8,
    }
    ds, expert = load_dataset(out, REPO), load_dataset(expert_root, REPO)
    source = _column(ds, C.SOURCE).reshape(-1)
    assert source.tolist() == [0] * 18 + [1] * 8
    for key in (C.OBS_STATE, C.ACTION, C.TARGET_CHUNK, C.TARGET_CHUNK_PAD, C.ANCHOR_POSE):
        got = _column(ds, key)
        assert np.array_equal(got[:18], _column(expert, key)), key
        want = np.concatenate(
            [
                getattr(
                    s.windows,
                    {
                        C.OBS_STATE: "state",
                        C.ACTION: "action",
                        C.TARGET_CHUNK: "chunk",
                        C.TARGET_CHUNK_PAD: "chunk_is_pad",
                        C.ANCHOR_POSE: "base_pose",
                    }[key],
                )
                for s in rollout_shards
            ]
        )
        assert np.array_equal(got[18:], want), key
    frame = ds[18]  # the first appended frame decodes from the appended video
    assert frame[C.OBS_IMAGE_BASE].shape == (3, 32, 32)
    assert ds.meta.tasks is not None and rollout_shards[0].instruction in ds.meta.tasks.index


def test_the_union_holds_out_the_expert_datasets_own_episodes(expert_root, round1):
    from pipeline.train.data import TrainData

    out, _ = round1
    union = TrainData.load(out, REPO, holdout_every=2)
    expert = TrainData.load(expert_root, REPO, holdout_every=2)
    assert union.cache.expert_episodes() == [0, 1, 2] and expert.cache.expert_episodes() is None
    assert union.split.held_out == expert.split.held_out == (1,)
    assert union.split.train == (0, 2, 3, 4)  # every aggregated episode trains


def test_the_union_gets_exact_stats_of_every_frame(round1):
    out, _ = round1
    ds, stats = load_dataset(out, REPO), read_stats_json(out)
    chunk, pad = _column(ds, C.TARGET_CHUNK), _column(ds, C.TARGET_CHUNK_PAD).astype(bool)
    want = exact_stats(chunk[~pad])
    for stat in ("min", "max", "mean", "q50"):
        assert np.allclose(stats[C.TARGET_CHUNK_STATS][stat], want[stat]), stat
    assert np.allclose(stats[C.OBS_STATE]["q99"], exact_stats(_column(ds, C.OBS_STATE))["q99"])


def test_a_second_round_appends_to_the_first(round1, rollout_shards, tmp_path):
    out, _ = round1
    figures = append_round(
        out, rollout_shards[1:], tmp_path / "round2", repo_id=REPO, round_index=2, progress=False
    )
    assert figures["episodes"] == 6 and figures["frames"] == 29
    source = _column(load_dataset(tmp_path / "round2", REPO), C.SOURCE).reshape(-1)
    assert source.tolist() == [0] * 18 + [1] * 8 + [2] * 3


def test_a_failed_append_keeps_what_was_there(expert_root, rollout_shards, tmp_path):
    from pipeline.data.frames import read_frames_shard
    from tests.data.test_frames import make_shard

    out = tmp_path / "round1"
    out.mkdir()
    (out / "keep.txt").write_text("previous")
    wrong = read_frames_shard(make_shard(tmp_path / "s", seed=9, n=2, size=16)[0])
    with pytest.raises(ValueError):  # LeRobot refuses a 16 x 16 frame in a 32 x 32 dataset
        append_round(
            expert_root,
            [rollout_shards[0], wrong],
            out,
            repo_id=REPO,
            round_index=1,
            progress=False,
        )
    assert (out / "keep.txt").read_text() == "previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["round1", "s"]  # no temporary left
    with pytest.raises(ValueError, match="round must be >= 1"):
        append_round(expert_root, rollout_shards, out, repo_id=REPO, round_index=0)
