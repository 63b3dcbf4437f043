"""Checkpoints: round trip, atomicity, no pickle, and a clear error for each bad input."""

from __future__ import annotations

import dataclasses
import json
import random

import numpy as np
import pytest
import torch

from pipeline.policy.base import PROCESSOR_FILE, WEIGHTS_FILE
from pipeline.policy.processor import ChunkProcessor
from pipeline.train import checkpoint as ck
from pipeline.train.loop import train
from pipeline.train.settings import from_json, schedule
from tests.train.test_loop import SETTINGS, _policy
from tests.train.toy import OtherPolicy, ToyPolicy


@pytest.fixture(scope="module")
def trained(train_data, processor, tmp_path_factory):
    """A 4-update run (a checkpoint at step 3) to load, break and resume from."""
    out = tmp_path_factory.mktemp("ckpt-run")
    rep = train(_policy(), processor, train_data, SETTINGS, out_dir=out, stop_at=4)
    return out, rep


@pytest.fixture
def copy(trained, tmp_path):
    """A private copy of the step-3 checkpoint (to corrupt)."""
    import shutil

    src = ck.checkpoint_dir(trained[0], 3)
    dst = tmp_path / "checkpoints" / src.name
    shutil.copytree(src, dst)
    return dst


def test_the_checkpoint_holds_everything_and_round_trips(trained, processor):
    out, rep = trained
    path = ck.checkpoint_dir(out, 3)
    assert sorted(p.name for p in path.iterdir()) == sorted(ck.CHECKPOINT_FILES)
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]  # no temp left
    for p in path.iterdir():  # safetensors and JSON only: no pickle anywhere
        assert p.suffix in (".json", ".safetensors"), p
        assert b"\x80\x04" not in p.read_bytes()[:2]
    policy = ck.load_policy(path, ToyPolicy)
    for k, v in rep.policy.state_dict().items():
        assert torch.equal(policy.state_dict()[k], v), k
    assert ck.load_processor(path).to_json() == processor.to_json()
    state = ck.read_trainer_state(path)
    assert state["step"] == 3 and state["policy_type"] == "toy"
    assert state["next_lr"] == pytest.approx(schedule(SETTINGS)(4))
    assert state["sampler"] == {"epoch": 1, "position": 0, "seed": 7, "batch_size": 4, "n_rows": 16}
    assert from_json(state["settings"]) == SETTINGS
    assert state["history"]["step"] == [0, 1, 2, 3] and len(state["rng"]) == 1
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=SETTINGS.lr_peak)
    ck.load_optimizer_state(path, policy, opt)
    st = opt.state_dict()["state"]
    assert len(st) == len(policy.trainable_parameters()) and float(st[0]["step"]) == 4.0
    assert opt.param_groups[0]["betas"] == SETTINGS.betas


def test_optimizer_state_flattening_is_lossless():
    p = [torch.nn.Parameter(torch.randn(3, 2)), torch.nn.Parameter(torch.randn(4))]
    opt = torch.optim.AdamW(p, lr=1e-3, betas=(0.8, 0.9))
    sum(x.sum() for x in p).backward()
    opt.step()
    sd = opt.state_dict()
    tensors, meta = ck.flatten_optimizer(sd)
    json.dumps(meta)
    back = ck.unflatten_optimizer(tensors, json.loads(json.dumps(meta)))
    assert back["param_groups"] == sd["param_groups"]
    for pid, entry in sd["state"].items():
        for name, v in entry.items():
            assert torch.equal(back["state"][pid][name], v), (pid, name)


def test_rng_states_round_trip_through_json():
    state = json.loads(json.dumps(ck.rng_state()))
    a = (torch.rand(3), np.random.rand(3), random.random())  # noqa: NPY002 (the global states)
    ck.set_rng_state(state)
    b = (torch.rand(3), np.random.rand(3), random.random())  # noqa: NPY002
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_a_corrupted_safetensors_file_is_named(copy):
    (copy / WEIGHTS_FILE).write_bytes(b"\x10\x00\x00\x00not a header at all")
    with pytest.raises(ck.CheckpointError, match=r"model\.safetensors: corrupted safetensors"):
        ck.load_policy(copy, ToyPolicy)
    policy = ToyPolicy()
    raw = (copy / ck.OPTIM_TENSORS).read_bytes()
    (copy / ck.OPTIM_TENSORS).write_bytes(raw[: len(raw) // 2])  # truncated
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=1e-3)
    with pytest.raises(ck.CheckpointError, match=r"optimizer\.safetensors: corrupted"):
        ck.load_optimizer_state(copy, policy, opt)


def test_another_policy_type_is_refused(copy, train_data, processor, tmp_path):
    with pytest.raises(ck.CheckpointError, match=r"policy_type 'toy'.*trains 'other'"):
        ck.load_policy(copy, OtherPolicy)
    with pytest.raises(ck.CheckpointError, match=r"a 'toy' checkpoint, this run trains 'other'"):
        train(OtherPolicy(), processor, train_data, SETTINGS, out_dir=tmp_path, resume_from=copy)


def test_missing_files_are_named(copy, trained):
    (copy / PROCESSOR_FILE).unlink()
    with pytest.raises(ck.CheckpointError, match=r"processor\.json not found"):
        ck.load_processor(copy)
    (copy / ck.TRAINER_STATE).unlink()
    with pytest.raises(ck.CheckpointError, match=r"trainer_state\.json not found"):
        ck.read_trainer_state(copy)
    with pytest.raises(ck.CheckpointError, match="no such checkpoint folder"):
        ck.load_policy(copy.parent / "000999", ToyPolicy)
    with pytest.raises(ck.CheckpointError, match="not reached its final step"):
        ck.final_checkpoint(trained[0])  # stopped at 4 of 8 updates


def test_resuming_with_other_settings_or_stats_is_refused(copy, train_data, processor, tmp_path):
    other = dataclasses.replace(SETTINGS, lr_peak=1e-2)
    with pytest.raises(ck.CheckpointError, match=r"train settings differ.*lr_peak"):
        train(ToyPolicy(), processor, train_data, other, out_dir=tmp_path, resume_from=copy)
    stats = processor.to_json()
    stats["stats"]["observation.state"]["q99"] = [
        v + 1 for v in stats["stats"]["observation.state"]["q99"]
    ]
    shifted = ChunkProcessor.from_json(stats)
    with pytest.raises(ck.CheckpointError, match="not this dataset's"):
        train(ToyPolicy(), shifted, train_data, SETTINGS, out_dir=tmp_path, resume_from=copy)


def test_dataset_images_of_another_size_than_the_policy_are_refused(
    train_data, processor, tmp_path
):
    small = ChunkProcessor.from_json({**processor.to_json(), "image_size": [16, 16]})
    with pytest.raises(ValueError, match=r"\(32, 32\) \(H, W\) images.*expects \(16, 16\)"):
        train(ToyPolicy(), small, train_data, SETTINGS, out_dir=tmp_path)


def test_optimizer_state_of_other_parameters_is_refused(copy):
    class Wider(ToyPolicy):
        policy_type = "toy"

        def __init__(self):
            super().__init__(hidden=40)

    policy = Wider()
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=1e-3)
    with pytest.raises(ck.CheckpointError, match="other trainable parameters"):
        ck.load_optimizer_state(copy, policy, opt)
