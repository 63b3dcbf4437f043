"""A round's feature store holds only the appended rows; the chain reads as the whole store."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline.aggregate.dataset import append_round
from pipeline.train import features as F
from pipeline.train.data import TrainData
from tests.aggregate.conftest import REPO
from tests.train.test_features import _policy


@pytest.fixture(scope="module")
def chain(expert_root, rollout_shards, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("chain")
    union = tmp / "union"
    append_round(expert_root, rollout_shards, union, repo_id=REPO, round_index=1, progress=False)
    base = tmp / "base"
    F.build_feature_store(expert_root, REPO, _policy(), base, batch_size=5, progress=False)
    ext = tmp / "ext"
    figures = F.build_feature_store(
        union, REPO, _policy(), ext, batch_size=5, progress=False, extends=[base]
    )
    whole = tmp / "whole"
    F.build_feature_store(union, REPO, _policy(), whole, batch_size=5, progress=False)
    return union, base, ext, whole, figures


def test_the_extension_holds_the_appended_rows_and_names_the_store_it_extends(chain):
    _, base, ext, whole, figures = chain
    meta = F.read_meta(ext)
    assert figures["n_frames"] == 8 and meta["first_row"] == 18
    assert meta["extends"] == [F.store_id(F.read_meta(base))]
    assert "extends" not in F.read_meta(whole)  # a whole-dataset store keeps its old format


def test_the_chain_reads_the_same_rows_as_a_store_of_the_whole_union(chain):
    union, base, ext, whole, _ = chain
    got = F.open_store([base, ext], union)
    want = F.open_store(whole, union)
    assert isinstance(got, F.StoreChain) and len(got) == len(want) == 26
    rows = [25, 0, 17, 18, 18, 3]  # across both parts, any order, repeats
    assert torch.allclose(got.rows(rows), want.rows(rows), atol=1e-6)
    with pytest.raises(IndexError, match=r"rows 0\.\.26 of 26"):
        got.rows([0, 26])
    data = TrainData.load(union, REPO, holdout_every=0, features=[base, ext])
    assert data.cache.images == {} and len(data.cache) == 26


def test_a_chain_out_of_order_or_of_another_dataset_is_refused(chain, expert_root, tmp_path):
    union, base, ext, _, _ = chain
    with pytest.raises(ValueError, match="give the chain in order"):
        F.open_store([ext], union)
    with pytest.raises(ValueError, match="features of another dataset"):
        F.open_store([base, ext], expert_root)
    bad = tmp_path / "bad"
    with pytest.raises(ValueError, match="not the first row of an appended episode"):
        F.build_feature_store(expert_root, REPO, _policy(), bad, progress=False, extends=[base])
    meta = json.loads((ext / F.META_FILE).read_text())
    assert np.load(ext / F.ARRAY_FILE, mmap_mode="r").shape[0] == meta["n_frames"]
