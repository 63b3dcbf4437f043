"""A stock LeRobot ACT checkpoint as the runtime's policy
(``pipeline.runtime.serving.lerobot_stock``).

The policy is a tiny real ``lerobot.policies.act`` ACT saved as lerobot-train saves it
(:mod:`tests.runtime.lerobot_support`); the reply is checked against an independent
recomputation with LeRobot's API and :func:`~pipeline.data.encoding.chunk_from_stock`.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.data.encoding import chunk_from_stock, decode_to_world, encode_chunk64
from pipeline.runtime.episode.sources import world_targets
from pipeline.runtime.serving import inference as I
from pipeline.runtime.serving.client import InProcessClient, PolicyClient, RemoteError
from pipeline.runtime.serving.lerobot_stock import (
    LeRobotInference,
    check_checkpoint,
    checkpoint_digest,
    stock_steps,
)
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)
from tests.runtime.lerobot_support import SIZE, observation, save_tiny_act
from tests.runtime.serving.test_inference import assert_reply

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return save_tiny_act(tmp_path_factory.mktemp("act") / "pretrained_model")


@pytest.fixture(scope="module")
def inference(ckpt):
    return LeRobotInference.from_pretrained(ckpt, seed=5)


def _stock_sequence(ckpt, obs) -> np.ndarray:
    """The raw stock output for ``obs``, with LeRobot's own API only (not the adapter's)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    cfg = PreTrainedConfig.from_pretrained(ckpt)
    policy = ACTPolicy.from_pretrained(ckpt, config=cfg)
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(ckpt))
    batch = {
        k: torch.tensor(obs[k]).permute(2, 0, 1)[None].float() / 255.0
        for k in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST)
    }
    batch[C.OBS_STATE] = torch.tensor(obs[C.OBS_STATE])[None]
    batch["task"] = [obs["prompt"]]
    with torch.no_grad():
        return post(policy.predict_action_chunk(pre(batch)))[0].double().numpy()


def test_reply_shapes_dtypes_and_metadata(inference):
    assert_reply(inference.infer(observation()))
    meta = inference.metadata
    assert meta["policy_type"] == "lerobot.act" and meta["image_size"] == [SIZE, SIZE]
    assert (meta["chunk_len"], meta["action_dim"], meta["chunk_dt"]) == (10, 8, 0.25)
    assert meta["stock_steps"] == list(range(10)) and meta["rtc"] == "post_hoc_blend"
    assert meta["action_names"] == list(C.WORLD_ACTION_NAMES)


def test_the_chunk_is_chunk_from_stock_of_the_raw_stock_output(inference, ckpt):
    obs = observation(1)
    out = inference.infer(obs)
    seq = _stock_sequence(ckpt, obs)
    assert seq.shape == (10, 8)  # chunk_size 10 at 4 fps: k * 0.25 s for k = 0..9
    trained = chunk_from_stock(seq, obs[C.ANCHOR_POSE], obs[C.OBS_STATE])
    want = world_targets(decode_to_world(trained, obs[C.ANCHOR_POSE], obs[C.OBS_STATE][:3]))
    np.testing.assert_array_equal(out[I.ACTIONS_TRAINED], trained)
    np.testing.assert_allclose(out[I.ACTIONS], want, rtol=0, atol=1e-12)
    # the stock policy predicts world targets: re-anchoring leaves them where they were
    yaw = (out[I.ACTIONS][:, 7] - seq[:, 7] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(out[I.ACTIONS][:, :7], seq[:, :7], atol=1e-5)
    np.testing.assert_allclose(yaw, 0.0, atol=1e-5)
    assert not np.allclose(out[I.ACTIONS], inference.infer(observation(2))[I.ACTIONS])


def test_same_seed_same_bytes_and_the_global_rng_untouched(ckpt, inference, monkeypatch):
    """Seeded per call (obs ``seed``, else constructor seed + counter), in a forked RNG."""
    real = inference.policy.predict_action_chunk

    def noisy(batch):  # a stochastic stock policy: the adapter's seeding decides its noise
        return real(batch) + 0.1 * torch.randn(1, 10, C.ACTION_DIM)

    monkeypatch.setattr(inference.policy, "predict_action_chunk", noisy)
    torch.manual_seed(123)
    before = torch.get_rng_state()
    a = inference.infer(observation(0, seed=7))[I.ACTIONS]
    assert torch.equal(torch.get_rng_state(), before)
    assert np.array_equal(a, inference.infer(observation(0, seed=7))[I.ACTIONS])
    assert not np.array_equal(a, inference.infer(observation(0, seed=8))[I.ACTIONS])
    other = LeRobotInference(inference.policy, inference.pre, inference.post, seed=5)
    inference.calls = 0
    first = [inference.infer(observation(0))[I.ACTIONS] for _ in range(2)]
    again = [other.infer(observation(0))[I.ACTIONS] for _ in range(2)]
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))
    assert not np.array_equal(*first)  # the counter moves the noise on


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({C.OBS_IMAGE_BASE: np.zeros((SIZE, SIZE + 1, 3), np.uint8)}, C.OBS_IMAGE_BASE),
        ({C.OBS_IMAGE_WRIST: np.zeros((3, SIZE, SIZE), np.uint8)}, "channels first"),
        ({C.OBS_STATE: np.zeros(7)}, C.OBS_STATE),
        ({C.ANCHOR_POSE: np.array([0.0, 0.0, np.nan, 0.0])}, C.ANCHOR_POSE),
        ({"prompt": ""}, "prompt"),
        ({"rtc.prefix": np.zeros((10, 8))}, "rtc.prefix_len: missing"),
        ({"seed": -1}, "seed"),
        ({"observation.state.extra": 1}, "unknown observation keys"),
    ],
)
def test_bad_observations_name_the_key(inference, change, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        inference.infer(observation(0, **change))
    with pytest.raises(RemoteError, match=message.replace(".", r"\.")):
        InProcessClient(inference).infer(observation(0, **change))


def test_missing_key_is_named(inference):
    obs = observation()
    del obs[C.ANCHOR_POSE]
    with pytest.raises(ValueError, match=r"anchor\.base_pose: missing"):
        inference.infer(obs)


def test_an_rtc_prefix_is_blended_in_after_the_stock_prediction(inference):
    obs = observation(3)
    fresh = inference.infer(observation(3, seed=1))
    prefix = fresh[I.ACTIONS] + np.array([0.1, -0.1, 0.05, 0.0, 0.2, -0.2, 0.1, 0.3])
    out = inference.infer(
        {**obs, "seed": 1, "rtc.prefix": prefix, "rtc.prefix_len": 3, "rtc.soft_len": 0}
    )
    np.testing.assert_allclose(out[I.ACTIONS][:3], prefix[:3], atol=1e-5)
    np.testing.assert_allclose(out[I.ACTIONS][3:], fresh[I.ACTIONS][3:], atol=1e-5)
    theta = obs[C.OBS_STATE][:3]
    trained = encode_chunk64(prefix, obs[C.ANCHOR_POSE], theta)
    np.testing.assert_allclose(out[I.ACTIONS_TRAINED][:3], trained[:3], atol=1e-5)


def test_checkpoint_checks_and_digest(ckpt, tmp_path):
    assert check_checkpoint(ckpt) == ckpt
    with pytest.raises(ValueError, match="no such folder"):
        check_checkpoint(tmp_path / "none")
    (tmp_path / "config.json").write_text(json.dumps({"type": "act"}))
    with pytest.raises(ValueError, match=r"not a LeRobot checkpoint.*model\.safetensors"):
        LeRobotInference.from_pretrained(tmp_path)
    digest = checkpoint_digest(ckpt)
    assert len(digest) == 64 and digest == checkpoint_digest(ckpt)


def test_policies_the_runtime_cannot_feed_are_refused(tmp_path):
    from lerobot.configs.types import FeatureType, PolicyFeature

    short = save_tiny_act(tmp_path / "short", chunk_size=5, n_action_steps=5)
    with pytest.raises(ValueError, match="predicts 5 actions, the chunk needs 10"):
        LeRobotInference.from_pretrained(short)
    from tests.runtime.lerobot_support import tiny_config

    feats = dict(tiny_config().input_features)
    feats["observation.environment_state"] = PolicyFeature(FeatureType.ENV, (3,))
    odd = save_tiny_act(tmp_path / "odd", input_features=feats)
    with pytest.raises(ValueError, match=r"observation\.environment_state"):
        LeRobotInference.from_pretrained(odd)


def test_stock_steps_gather_k_times_the_chunk_dt():
    assert stock_steps(4).tolist() == list(range(10))
    assert stock_steps(8).tolist() == list(range(0, 20, 2))
    with pytest.raises(ValueError, match="whole number of frames"):
        stock_steps(6)
    with pytest.raises(ValueError, match="the chunk needs 19"):
        stock_steps(8, needed=10)


def test_the_policy_server_serves_it_unchanged(inference):
    from pipeline.runtime.serving.server import PolicyServer

    obs = observation(4, seed=11)
    with PolicyServer(inference, port=0) as server, PolicyClient(port=server.port) as client:
        assert client.metadata["policy_type"] == "lerobot.act"
        remote = client.infer(obs)
        with pytest.raises(RemoteError, match=r"anchor\.base_pose"):
            client.infer({**obs, C.ANCHOR_POSE: np.zeros(3)})
    np.testing.assert_array_equal(remote[I.ACTIONS], inference.infer(obs)[I.ACTIONS])


# -- serving it beside a bundle (the command lines: tests/cli) -----------------------------------
@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    from tests.runtime.bundle_support import smoke_bundle

    return smoke_bundle(tmp_path_factory.mktemp("stock_bundle"))


def test_the_serving_library_takes_a_stock_checkpoint(bundle, ckpt, tmp_path):
    from pipeline.runtime.bundle.core import load_bundle
    from pipeline.runtime.serving.serving import checkpoint_inference, make_server

    assert checkpoint_inference(lerobot_policy=ckpt).metadata["policy_type"] == "lerobot.act"
    with load_bundle(bundle) as b:
        server = make_server(b, port=0, lerobot_policy=str(ckpt))
    assert server.metadata["policy_type"] == "lerobot.act" and "bundle" in server.metadata


# -- lerobot-train on our dataset, then the runtime ----------------------------------------------
TRAIN_ARGS = (  # docs/stock_lerobot.md's CPU-sized command, two steps
    "--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false",
    "--policy.pretrained_backbone_weights=null", "--policy.dim_model=32", "--policy.n_heads=2",
    "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1",
    "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=10", "--policy.n_action_steps=10",
    "--dataset.video_backend=pyav", "--batch_size=4", "--steps=2", "--save_freq=2",
    "--log_freq=1", "--num_workers=0", "--wandb.enable=false", "--seed=0",
)  # fmt: skip


def test_lerobot_train_on_an_exported_dataset_gives_a_checkpoint_the_runtime_serves(tmp_path):
    import subprocess
    import sys

    from pipeline.data.lerobot_export import export_dataset
    from tests.data.test_frames import make_shard

    shards = [
        make_shard(tmp_path / "shards", task=t, seed=s, n=n, size=SIZE)[0]
        for s, (t, n) in enumerate((("grasp_bottle", 12), ("water_plant", 9)))
    ]
    export_dataset(shards, tmp_path / "dataset", repo_id="local/uam-tiny", progress=False)
    out = tmp_path / "act"
    cmd = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_train",
        *TRAIN_ARGS,
        "--dataset.repo_id=local/uam-tiny",
        f"--dataset.root={tmp_path / 'dataset'}",
        f"--output_dir={out}",
        "--job_name=act_tiny",
    ]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    assert (out / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors").is_file()
    config = json.loads((ckpt / "config.json").read_text())
    assert set(config["input_features"]) == {C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST, C.OBS_STATE}
    assert set(config["output_features"]) == {C.ACTION}
    inference = LeRobotInference.from_pretrained(ckpt, seed=0)
    stats = json.loads((tmp_path / "dataset" / "meta" / "stats.json").read_text())
    post = inference.post.steps[0]  # the unnormaliser, with the dataset's action stats
    np.testing.assert_allclose(
        np.asarray(post.stats[C.ACTION]["mean"]), stats[C.ACTION]["mean"], rtol=1e-6
    )
    out = inference.infer(observation(0))
    assert out[I.ACTIONS].shape == (10, 8) and np.all(np.isfinite(out[I.ACTIONS]))
