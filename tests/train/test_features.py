"""The feature store: the frame cache's features bit for bit, on disk, refused when stale."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.train import features as F
from pipeline.train.data import FEATURES_KEY, FrameCache, TrainData
from tests.train.conftest import REPO
from tests.train.toy import ToyFeaturePolicy, ToyPolicy


class Fingerprinted(ToyFeaturePolicy):
    """The toy with frozen vision and an identity of its frozen weights."""

    @property
    def vision_fingerprint(self) -> str:
        w = torch.cat([p.detach().flatten() for p in self.vision.parameters()])
        return "toy|" + str(hash(w.numpy().tobytes()))


def _policy(seed: int = 0) -> Fingerprinted:
    torch.manual_seed(seed)
    return Fingerprinted()


@pytest.fixture(scope="module")
def store(dataset_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("store") / "features"
    figures = F.build_feature_store(
        dataset_root, REPO, _policy(), out, batch_size=5, progress=False
    )
    return out, figures


def test_the_store_holds_the_frame_caches_features_bit_for_bit(train_data, store):
    out, figures = store
    c = train_data.cache
    cache = FrameCache(c.images, c.arrays, c.tasks, c.episode)
    assert cache.attach_features(_policy(), batch_size=5) is True  # in memory, as before
    disk = F.FeatureStore(out, F.read_meta(out))
    assert len(disk) == len(cache) == figures["n_frames"] and figures["frozen"] == 1
    assert torch.equal(disk.rows(np.arange(len(disk))), cache.features)
    assert figures["bytes"] == (out / F.ARRAY_FILE).stat().st_size
    assert np.load(out / F.ARRAY_FILE, mmap_mode="r").shape == tuple(cache.features.shape)


def test_training_data_from_the_store_decodes_no_frame_and_gives_the_same_batches(
    dataset_root, train_data, store
):
    out, _ = store
    data = TrainData.load(dataset_root, REPO, holdout_every=3, features=out)
    assert data.cache.images == {} and data.cache.image_size == train_data.cache.image_size
    assert data.cache.nbytes < train_data.cache.nbytes / 10  # no frame in memory
    assert data.split == train_data.split
    assert data.cache.attach_features(_policy()) is True
    c = train_data.cache
    mem = FrameCache(c.images, c.arrays, c.tasks, c.episode)
    mem.attach_features(_policy(), batch_size=5)
    rows = [7, 2, 2, 20]  # any order, repeats allowed
    got, want = data.cache.batch(rows), mem.batch(rows)
    assert C.OBS_IMAGE_BASE not in got and set(got) == set(want)
    for key in (FEATURES_KEY, C.OBS_STATE, C.TARGET_CHUNK, "episode_index", "index"):
        assert torch.equal(got[key], want[key]), key
    assert got["task"] == want["task"]


def test_a_store_of_another_backbone_or_dataset_is_refused_naming_it(dataset_root, tmp_path, store):
    out, _ = store
    data = TrainData.load(dataset_root, REPO, holdout_every=3, features=out)
    with pytest.raises(ValueError, match=r"features of 'toy\|.*the policy's vision is.*rerun"):
        data.cache.attach_features(_policy(seed=1))  # other frozen weights
    with pytest.raises(ValueError, match="has no frozen vision: it trains on the images"):
        data.cache.attach_features(ToyPolicy())
    other = tmp_path / "other"
    (other / "meta").mkdir(parents=True)
    (other / "meta" / "info.json").write_text("{}")
    with pytest.raises(ValueError, match=r"features of another dataset .*rerun the features"):
        F.open_store(out, other)
    with pytest.raises(FileNotFoundError, match="no feature store here"):
        F.open_store(tmp_path, dataset_root)


def test_a_policy_without_frozen_vision_gets_a_store_that_says_so(dataset_root, tmp_path):
    out = tmp_path / "features"
    figures = F.build_feature_store(dataset_root, REPO, ToyPolicy(), out, progress=False)
    assert figures["frozen"] == 0 and not (out / F.ARRAY_FILE).exists()
    assert json.loads((out / F.META_FILE).read_text())["frozen"] is False
    data = TrainData.load(dataset_root, REPO, holdout_every=3, features=out)
    assert set(data.cache.images) == {C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST}  # decoded
    assert data.cache.attach_features(ToyPolicy()) is False


def test_a_frozen_policy_without_a_fingerprint_is_refused(dataset_root, tmp_path):
    with pytest.raises(ValueError, match="no vision_fingerprint"):
        F.build_feature_store(
            dataset_root, REPO, ToyFeaturePolicy(), tmp_path / "f", progress=False
        )
    assert [p.name for p in tmp_path.iterdir()] == []  # no temporary folder left


def test_a_failed_build_keeps_the_previous_store(dataset_root, tmp_path):
    out = tmp_path / "features"
    F.build_feature_store(dataset_root, REPO, _policy(), out, batch_size=5, progress=False)
    before = (out / F.ARRAY_FILE).read_bytes()

    class Breaks(Fingerprinted):
        calls = 0

        def precompute_features(self, base, wrist):
            Breaks.calls += 1
            if Breaks.calls == 2:
                raise RuntimeError("backbone failed on the second batch")
            return super().precompute_features(base, wrist)

    torch.manual_seed(0)
    with pytest.raises(RuntimeError, match="second batch"):
        F.build_feature_store(dataset_root, REPO, Breaks(), out, batch_size=5, progress=False)
    assert (out / F.ARRAY_FILE).read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["features"]  # no temporary left


def test_rows_out_of_range_are_an_error(store):
    out, _ = store
    disk = F.FeatureStore(out, F.read_meta(out))
    with pytest.raises(IndexError, match=f"rows 0..{len(disk)} of {len(disk)}"):
        disk.rows([0, len(disk)])
    assert disk.rows([]).shape == (0, *disk.shape[1:])
