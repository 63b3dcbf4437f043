"""Training data: episode split, the frame cache against LeRobot, the seeded sampler, the hook."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.policy.processor import ChunkProcessor
from pipeline.train.data import (
    FEATURES_KEY,
    BatchSampler,
    FrameCache,
    TrainData,
    split_episodes,
)
from tests.train.conftest import N_WINDOWS, REPO, SIZE, TASKS
from tests.train.toy import ToyFeaturePolicy, ToyPolicy


@pytest.mark.parametrize("n, k", [(3, 3), (60, 7), (10, 2), (5, 0), (100, 10)])
def test_held_out_episodes_never_overlap_training(n, k):
    split = split_episodes(n, k)
    assert not set(split.train) & set(split.held_out)
    assert sorted(split.train + split.held_out) == list(range(n))
    assert split.held_out == tuple(e for e in range(n) if k and e % k == k - 1)
    assert split_episodes(n, k) == split  # a fixed rule, no randomness


def test_seven_holds_out_every_one_of_six_round_robin_skills():
    held = split_episodes(60, 7).held_out
    assert {e % 6 for e in held} == set(range(6))


def test_only_the_candidates_are_held_out_ranked_in_order():
    split = split_episodes(12, 3, candidates=[0, 1, 2, 3, 4, 5, 6])  # 7..11: always train
    assert split.held_out == (2, 5)
    assert sorted(split.train + split.held_out) == list(range(12))
    assert split_episodes(7, 3).held_out == split.held_out  # the candidates' own split
    with pytest.raises(ValueError, match="outside the 5 episodes"):
        split_episodes(5, 2, candidates=[4, 5])


def test_bad_splits_are_refused():
    with pytest.raises(ValueError, match="holdout_every"):
        split_episodes(5, 1)
    with pytest.raises(ValueError, match="no training episode"):
        split_episodes(0, 2)


def test_the_train_data_rows_follow_the_split(train_data):
    assert train_data.split.train == (0, 1) and train_data.split.held_out == (2,)
    assert (
        len(train_data.train_rows) == 2 * N_WINDOWS and len(train_data.held_out_rows) == N_WINDOWS
    )
    assert set(train_data.cache.episode[train_data.held_out_rows].tolist()) == {2}
    assert not set(train_data.train_rows) & set(train_data.held_out_rows)


def test_the_frame_cache_is_what_lerobot_returns(train_data, dataset_root):
    from pipeline.data.lerobot_read import chunk_of, load_dataset

    ds = load_dataset(dataset_root, REPO)
    cache = train_data.cache
    assert len(cache) == len(ds) == len(TASKS) * N_WINDOWS
    assert cache.image_size == (SIZE, SIZE)
    rows = [0, 5, 9, 23]
    batch = cache.batch(rows)
    for j, i in enumerate(rows):
        item = ds[i]
        for key in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST):
            assert batch[key].dtype == torch.float32
            assert torch.equal(batch[key][j], item[key]), (key, i)  # bit for bit
        for key in (C.OBS_STATE, C.TARGET_CHUNK_PAD, C.ANCHOR_POSE):
            assert torch.equal(batch[key][j], item[key]), (key, i)
        assert torch.equal(batch[C.TARGET_CHUNK][j], chunk_of(item[C.TARGET_CHUNK]))  # stored flat
        assert batch["task"][j] == item["task"]
        assert int(batch["episode_index"][j]) == int(item["episode_index"])
        assert int(batch["index"][j]) == int(item["index"]) == i
    n = len(cache)
    images = 2 * n * 3 * SIZE * SIZE
    arrays = n * 4 * (C.STATE_DIM + C.CHUNK_LEN * C.ACTION_DIM + 4) + n * C.CHUNK_LEN
    assert cache.nbytes == images + arrays
    default_preset = 2500 * 2 * 128 * 128 * 3
    assert round(default_preset / 1e6) == 246  # the figure quoted in data.py


def test_the_sampler_is_seeded_covers_each_epoch_and_resumes():
    rows = np.arange(10, 30)
    a, b = BatchSampler(rows, 6, seed=3), BatchSampler(rows, 6, seed=3)
    seq_a = [a.next_batch() for _ in range(7)]
    seq_b = [b.next_batch() for _ in range(7)]
    assert all(np.array_equal(x, y) for x, y in zip(seq_a, seq_b, strict=True))
    flat = np.concatenate(seq_a)
    assert sorted(flat[:20].tolist()) == rows.tolist()  # epoch 0: each row once
    assert sorted(flat[20:40].tolist()) == rows.tolist()
    assert not np.array_equal(flat[:20], flat[20:40])  # a new permutation per epoch
    assert not np.array_equal(seq_a[0], BatchSampler(rows, 6, seed=4).next_batch())
    c = BatchSampler(rows, 6, seed=3)
    for _ in range(4):
        c.next_batch()
    state = c.state_dict()
    d = BatchSampler(rows, 6, seed=3)
    d.load_state_dict(state)
    assert all(np.array_equal(d.next_batch(), seq_a[i]) for i in range(4, 7))
    with pytest.raises(ValueError, match="seed"):
        BatchSampler(rows, 6, seed=9).load_state_dict(state)


def test_event_windows_are_repeated_in_each_epoch(train_data):
    """event_repeat r: a window whose chunk closes or releases the gripper between two kept
    entries comes r times per epoch, the others once; an event only into padding is none."""
    c = train_data.cache
    chunk, pad = c.arrays[C.TARGET_CHUNK].clone(), c.arrays[C.TARGET_CHUNK_PAD].clone()
    grip = C.ACTION_NAMES.index("gripper")
    chunk[..., grip], pad[:] = 0.0, False
    rows = train_data.train_rows
    chunk[rows[0], 4:, grip] = 1.0  # closes at entry 4
    chunk[rows[1], :7, grip] = 1.0  # releases at entry 7
    chunk[rows[2], 9:, grip], pad[rows[2], 9:] = 1.0, True  # "closes" into padding only
    arrays = {**c.arrays, C.TARGET_CHUNK: chunk, C.TARGET_CHUNK_PAD: pad}
    data = TrainData(FrameCache(c.images, arrays, c.tasks, c.episode), train_data.split)
    assert data.event_rows(rows).tolist() == [rows[0], rows[1]]
    n = len(rows)
    sampler = data.sampler(4, seed=0, event_repeat=3)
    epoch = np.concatenate([sampler.next_batch() for _ in range(-(-(n + 4) // 4))])[: n + 4]
    counts = {int(r): int((epoch == r).sum()) for r in rows}
    assert counts[rows[0]] == counts[rows[1]] == 3 and counts[rows[2]] == 1
    assert sum(counts.values()) == n + 4
    plain = data.sampler(4, seed=0)
    assert np.array_equal(plain.next_batch(), BatchSampler(rows, 4, seed=0).next_batch())
    with pytest.raises(ValueError, match="event_repeat"):
        data.sampler(4, seed=0, event_repeat=0)


def test_a_processor_of_another_image_size_is_refused(train_data, processor):
    train_data.check_processor(processor)
    other = ChunkProcessor.from_json({**processor.to_json(), "image_size": [64, 64]})
    with pytest.raises(ValueError, match=r"\(32, 32\).*expects \(64, 64\)"):
        train_data.check_processor(other)


def test_frozen_features_replace_the_images(train_data):
    c = train_data.cache
    cache = FrameCache(c.images, c.arrays, c.tasks, c.episode)  # not the shared one
    assert cache.attach_features(ToyPolicy()) is False and cache.features is None
    torch.manual_seed(0)
    policy = ToyFeaturePolicy()
    assert cache.attach_features(policy, batch_size=5) is True
    assert cache.features.shape == (len(cache), 16)
    batch = cache.batch([1, 2])
    assert FEATURES_KEY in batch and C.OBS_IMAGE_BASE not in batch
    want = policy.encode(*(c.batch([1, 2])[k] for k in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST)))
    torch.testing.assert_close(batch[FEATURES_KEY], want.detach())
    assert cache.nbytes == c.nbytes + cache.features.nelement() * 4
    assert cache.attach_features(ToyPolicy()) is False and cache.features is None
    TrainData(cache, train_data.split)  # usable as training data


def test_the_compact_policys_vision_features_count_as_the_hook(train_data):
    from types import SimpleNamespace

    class Compactish(torch.nn.Module):
        def __init__(self, frozen):
            super().__init__()
            self.w = torch.nn.Parameter(torch.ones(()))
            self.config = SimpleNamespace(freeze_vision=frozen)

        def vision_features(self, batch):
            imgs = torch.stack([batch[C.OBS_IMAGE_BASE], batch[C.OBS_IMAGE_WRIST]], 1)
            return imgs.mean((-1, -2))  # (B, 2, 3)

    c = train_data.cache
    cache = FrameCache(c.images, c.arrays, c.tasks, c.episode)
    assert cache.attach_features(Compactish(frozen=False)) is False  # trained vision: images
    assert cache.attach_features(Compactish(frozen=True), batch_size=7) is True
    assert cache.features.shape == (len(cache), 2, 3)
    img = c.batch([4])
    want = torch.stack([img[C.OBS_IMAGE_BASE], img[C.OBS_IMAGE_WRIST]], 1).mean((-1, -2))
    torch.testing.assert_close(cache.batch([4])[FEATURES_KEY], want)
