"""Offline action-prediction error: zero for an oracle, positive for a random policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.train.data import TrainData
from pipeline.train.offline_eval import (
    chunk_errors,
    gripper_events,
    offline_eval,
    position_gain,
)
from tests.train.toy import OraclePolicy, ToyFeaturePolicy, ToyPolicy

METRICS = ("pos_l2_m", "yaw_err_rad", "joint_err_rad", "chunk_l2")


def test_an_oracle_scores_zero(train_data, processor):
    table = processor.normalize_chunk(train_data.cache.arrays[C.TARGET_CHUNK])
    out = offline_eval(OraclePolicy(table), processor, train_data)
    for key in METRICS:
        assert out[key] < 1e-5, (key, out[key])
    assert (
        out["gripper_acc"] == 1.0 and max(v for v in out["pos_l2_m_by_k"] if v is not None) < 1e-5
    )
    assert out["grip_event_false"] in (0.0, None) and out["grip_event_recall"] in (1.0, None)
    assert out["pos_gain"] is None or out["pos_gain"] == pytest.approx(1.0)
    assert out["episodes"] == [2] and out["n_windows"] == 8
    pad = train_data.cache.arrays[C.TARGET_CHUNK_PAD][train_data.held_out_rows]
    assert out["n_entries"] == int((~pad).sum())


def test_a_random_policy_scores_worse_and_is_reproducible(train_data, processor):
    torch.manual_seed(0)
    policy = ToyPolicy()
    a = offline_eval(policy, processor, train_data, seed=3)
    b = offline_eval(policy, processor, train_data, seed=3)
    c = offline_eval(policy, processor, train_data, seed=4)
    for key in METRICS:
        assert a[key] > 1e-3, key
        assert a[key] == b[key]
    assert a["pos_l2_m"] != c["pos_l2_m"]
    assert 0.0 <= a["gripper_acc"] <= 1.0


def test_the_errors_by_hand():
    expert = np.zeros((1, 2, 8))
    pred = expert.copy()
    pred[0, 0, 4:7] = [3.0, 4.0, 0.0]  # 5 m off
    pred[0, 0, 7] = 2 * np.pi - 0.1  # wraps to -0.1 rad
    pred[0, 0, 0:3] = [0.0, 0.3, 0.4]  # 0.5 rad
    pred[0, 0, 3] = 1.0  # closes where the expert opens
    pred[0, 1, 4] = 100.0  # padded: ignored
    out = chunk_errors(pred, expert, np.array([[False, True]]))
    assert out["pos_l2_m"] == pytest.approx(5.0) and out["yaw_err_rad"] == pytest.approx(0.1)
    assert out["joint_err_rad"] == pytest.approx(0.5) and out["gripper_acc"] == 0.0
    assert out["chunk_l2"] == pytest.approx(np.sqrt(25 + 0.01 + 0.25 + 1))
    assert out["n_entries"] == 1 and out["pos_l2_m_by_k"][1] is None
    with pytest.raises(ValueError, match="every entry is padding"):
        chunk_errors(pred, expert, np.ones((1, 2), dtype=bool))


def test_the_position_gain_by_hand():
    expert = np.zeros((3, 4, 8))
    expert[0, :, 4] = [0.0, 0.1, 0.2, 0.3]  # moves 0.3 m along x
    expert[1, :, 5] = [0.0, 0.2, 0.4, 9.0]  # 0.4 m along y to its last kept entry
    expert[2, :, 6] = [0.0, 0.01, 0.02, 0.03]  # 3 cm: too little to count
    pred = expert.copy()
    pred[0, :, 4] *= 0.5  # half the way
    pred[0, :, 5] = 1.0  # a constant offset moves nothing
    pred[1, :, 5] *= 0.8
    pred[1, 2, 6] = 0.3  # across the motion: no gain
    keep = np.ones((3, 4), dtype=bool)
    keep[1, 3] = False
    out = chunk_errors(pred, expert, ~keep)
    assert out["pos_gain_windows"] == 2 and out["pos_gain"] == pytest.approx(0.65)
    assert position_gain(pred, expert, keep, min_move=1.0) == {
        "pos_gain": None,
        "pos_gain_windows": 0,
    }


def _grips(*rows):
    out = np.zeros((len(rows), len(rows[0]), 8))
    out[..., 3] = rows
    return out


def test_gripper_events_by_hand():
    expert = _grips([0, 0, 1, 1, 1], [1, 1, 1, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0])
    pred = _grips([0, 0, 0, 1, 1], [1, 0, 0, 0, 0], [0, 1, 1, 1, 1], [0, 0, 0, 0, 0])
    # window 0: close at 2, predicted at 3 (hit, offset 1); window 1: release at 3, predicted
    # at 1 (offset 2: a miss); window 2 has a false close, window 3 none
    out = gripper_events(pred, expert, np.zeros((4, 5), dtype=bool))
    assert out["grip_event_windows"] == 2 and out["grip_event_recall"] == 0.5
    assert out["grip_event_k_err"] == 1.5 and out["grip_event_false"] == 0.5
    # a predicted event of the wrong direction does not match; padding hides an event
    pred[0, :, 3] = [1, 1, 0, 0, 0]
    pad = np.zeros((4, 5), dtype=bool)
    pad[1, 3:] = True
    out = gripper_events(pred, expert, pad)
    assert out["grip_event_windows"] == 1 and out["grip_event_recall"] == 0.0
    assert out["grip_event_k_err"] is None
    quiet = gripper_events(expert[2:], expert[2:], np.zeros((2, 5), dtype=bool))
    assert quiet["grip_event_recall"] is None and quiet["grip_event_false"] == 0.0


def test_features_policies_and_the_no_held_out_case(train_data, processor):
    torch.manual_seed(0)
    out = offline_eval(ToyFeaturePolicy(), processor, train_data)
    assert out["pos_l2_m"] > 0 and train_data.cache.features is not None
    train_data.cache.features = None
    with pytest.raises(ValueError, match="no held-out episodes"):
        offline_eval(
            ToyPolicy(),
            processor,
            TrainData(train_data.cache, train_data.split.__class__((0, 1, 2), ())),
        )


def test_blanking_a_camera_near_the_interaction(train_data, processor):
    table = processor.normalize_chunk(train_data.cache.arrays[C.TARGET_CHUNK])
    oracle = offline_eval(OraclePolicy(table), processor, train_data)  # blind: nothing changes
    if not oracle.get("near_windows"):
        pytest.skip("no held-out window with a gripper event in the test dataset")
    for name in ("near", "blank_base", "blank_wrist"):
        assert oracle[f"{name}_pos_l2_m"] < 1e-5
    torch.manual_seed(0)
    seeing = offline_eval(ToyPolicy(), processor, train_data, seed=3)
    assert seeing["near_windows"] == oracle["near_windows"]
    assert seeing["blank_base_pos_l2_m"] != seeing["near_pos_l2_m"]  # it looks at the images
    torch.manual_seed(0)
    frozen = offline_eval(ToyFeaturePolicy(), processor, train_data, seed=3)
    assert frozen["blank_wrist_pos_l2_m"] != frozen["near_pos_l2_m"]  # recomputed features
    train_data.cache.features = None
