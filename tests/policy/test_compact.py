"""The ``compact`` policy: config, training loss, sampling, backbones, LoRA, feature cache."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from pipeline import constants as C
from pipeline.policy.compact import (
    FEATURES_VISION,
    FLOW_NOISE,
    FLOW_TIME,
    CompactConfig,
    FeatureCache,
    content_key,
    rtc,
)
from pipeline.policy.compact.backbones import VisionBackbone
from pipeline.policy.compact.modeling_compact import hold_padded
from tests.policy.compact_support import (  # noqa: F401 (single_thread is a fixture)
    make_batch,
    new_policy,
    shared_policy,
    single_thread,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def _fixed_flow(batch: dict, seed: int = 7) -> dict:
    g = torch.Generator().manual_seed(seed)
    b = batch[C.OBS_STATE].shape[0]
    return {
        **batch,
        FLOW_NOISE: torch.randn(b, C.CHUNK_LEN, C.ACTION_DIM, generator=g),
        FLOW_TIME: 0.05 + 0.9 * torch.rand(b, generator=g),
    }


# -- config ------------------------------------------------------------------------------
def test_config_round_trip_and_checks():
    cfg = CompactConfig(image_size=(128, 96), d_model=128, expert_heads=4, seed=3)
    assert CompactConfig.from_dict(cfg.to_dict()) == cfg
    assert CompactConfig.from_dict(cfg.to_dict(), strict=True) == cfg
    assert cfg.to_dict()["image_size"] == [128, 96]
    with pytest.raises(ValueError, match="unknown CompactConfig keys"):
        CompactConfig.from_dict({"d_modle": 64})
    with pytest.raises(ValueError, match="missing"):
        CompactConfig.from_dict({"d_model": 64}, strict=True)
    old = {k: v for k, v in cfg.to_dict().items() if k != "context_layers"}  # saved before it
    assert CompactConfig.from_dict(old, strict=True) == cfg
    for bad in (
        {"d_model": 65, "expert_heads": 4},
        {"lora_rank": -1},
        {"image_size": (16, 16)},
        {"lora_dropout": 1.0},
        {"language_pooling": "cls"},
        {"flow_steps": 0},
        {"velocity_dropout": -0.1},
        {"velocity_dropout": 1.5},
        {"context_layers": -1},
        {"context_layers": True},
    ):
        with pytest.raises(ValueError, match="CompactConfig"):
            CompactConfig(**bad)


# -- training loss ---------------------------------------------------------------------------
def test_hold_padded_replaces_padded_entries_by_the_last_valid_one():
    target = torch.arange(2 * 4 * 1, dtype=torch.float32).view(2, 4, 1)
    pad = torch.tensor([[False, False, True, True], [True, False, True, False]])
    out = hold_padded(target, pad)
    assert out[0, :, 0].tolist() == [0, 1, 1, 1]
    assert out[1, :, 0].tolist() == [0, 5, 5, 7]  # nothing before a leading pad: zeros


def test_initial_weights_come_from_the_config_seed():
    before = torch.random.get_rng_state()
    a, b = new_policy(seed=5), new_policy(seed=5)
    assert torch.equal(torch.random.get_rng_state(), before)  # the global RNG is untouched
    sa, sb = a.state_dict(), b.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    lora = next(k for k in sa if "lora_A" in k)
    assert not torch.equal(sa[lora], new_policy(seed=6).state_dict()[lora])


def test_loss_is_finite_and_decreases_when_overfitting():
    policy = new_policy().train()
    batch = _fixed_flow(make_batch(4))
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=1e-3)
    frozen = {n: p.detach().clone() for n, p in policy.vision.named_parameters()}
    losses = []
    for _ in range(20):
        loss, logs = policy(batch)
        assert torch.isfinite(loss) and logs["loss"] == pytest.approx(float(loss.detach()))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    print(f"overfit losses: {losses[0]:.3f} -> {losses[-1]:.3f}")
    assert losses[-1] < 0.8 * losses[0]
    assert all(torch.equal(p, frozen[n]) for n, p in policy.vision.named_parameters())


def test_padded_entries_carry_no_loss():
    policy = shared_policy()
    batch = _fixed_flow(make_batch(3))
    with torch.no_grad():
        ref, _ = policy(batch)
        changed = dict(batch)
        changed[C.TARGET_CHUNK] = batch[C.TARGET_CHUNK].clone()
        changed[C.TARGET_CHUNK][0, 7:] += 5.0  # padded entries of sample 0
        same, _ = policy(changed)
        changed[C.TARGET_CHUNK][0, 3] += 5.0  # a real entry
        other, _ = policy(changed)
    assert torch.equal(ref, same)
    assert not torch.allclose(ref, other)


def test_flow_times_follow_the_config():
    policy = new_policy(time_min=0.2)
    tau = policy._flow_time(4096)
    assert float(tau.min()) >= 0.2 and float(tau.max()) <= 1.0
    # Beta(1.5, 1) has mean 0.6: 0.2 + 0.8 * 0.6
    assert float(tau.mean()) == pytest.approx(0.68, abs=0.02)


# -- velocity dropout -------------------------------------------------------------------------
def _with_velocity(batch: dict, value: float) -> dict:
    state = batch[C.OBS_STATE].clone()
    state[:, 3:6] = value
    return {**batch, C.OBS_STATE: state}


def _loss_and_sample(policy, batch):
    with torch.no_grad():
        loss, _ = policy(_fixed_flow(batch))
        chunk = policy.sample_chunk(
            {k: v for k, v in batch.items() if k not in (C.TARGET_CHUNK, C.TARGET_CHUNK_PAD)},
            generator=torch.Generator().manual_seed(0),
        )
    return loss, chunk


def test_velocity_dropout_one_hides_the_velocity_in_training_and_inference():
    hidden = new_policy(velocity_dropout=1.0)
    shown = new_policy(velocity_dropout=0.0)  # the same weights (same seed)
    batch = make_batch(3)
    for mode in (True, False):
        hidden.train(mode)
        shown.train(mode)
        la, ca = _loss_and_sample(hidden, _with_velocity(batch, -1.5))
        lb, cb = _loss_and_sample(hidden, _with_velocity(batch, 2.0))
        assert torch.equal(la, lb) and torch.equal(ca, cb)
        la, ca = _loss_and_sample(shown, _with_velocity(batch, -1.5))
        lb, cb = _loss_and_sample(shown, _with_velocity(batch, 2.0))
        assert not torch.allclose(la, lb) and not torch.allclose(ca, cb)
    state = batch[C.OBS_STATE].clone()
    state[:, 0] += 1.0  # the other state entries still count
    hidden.eval()
    moved = {**batch, C.OBS_STATE: state}
    assert not torch.equal(_loss_and_sample(hidden, batch)[1], _loss_and_sample(hidden, moved)[1])


def test_partial_velocity_dropout_hides_a_seeded_share_of_training_samples_only():
    policy = new_policy(velocity_dropout=0.5, seed=3)
    state = torch.randn(4000, C.STATE_DIM, generator=torch.Generator().manual_seed(1))
    policy.train()
    out = policy._drop_velocity(state)
    hidden = (out[:, 3:6] == 0).all(1)
    assert 0.45 < float(hidden.float().mean()) < 0.55
    assert torch.equal(out[~hidden], state[~hidden])
    assert torch.equal(out[:, [0, 1, 2, 6, 7]], state[:, [0, 1, 2, 6, 7]])
    again = new_policy(velocity_dropout=0.5, seed=3).train()._drop_velocity(state)
    assert torch.equal(out, again)  # drawn from the seeded train_generator
    policy.eval()
    assert torch.equal(policy._drop_velocity(state), state)  # inference sees it
    untouched = new_policy(velocity_dropout=0.0, seed=3).train()
    before = untouched.train_generator.get_state()
    assert untouched._drop_velocity(state) is state
    assert torch.equal(untouched.train_generator.get_state(), before)  # no draw at 0


# -- sampling --------------------------------------------------------------------------------
def test_sample_chunk_shape_and_determinism():
    policy = shared_policy()
    batch = make_batch(2, target=False)

    def sample(seed):
        return policy.sample_chunk(batch, generator=torch.Generator().manual_seed(seed))

    a, b, c = sample(0), sample(0), sample(1)
    assert a.shape == (2, C.CHUNK_LEN, C.ACTION_DIM) and torch.isfinite(a).all()
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)
    few = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(0), num_steps=2)
    assert not torch.allclose(a, few)
    single = {**make_batch(1, target=False), "task": "water the plant pot"}
    assert policy.sample_chunk(single).shape == (1, C.CHUNK_LEN, C.ACTION_DIM)


def test_sample_noise_scale_zero_gives_one_chunk_per_observation():
    policy = shared_policy()
    batch = make_batch(2, target=False)
    flat = new_policy(sample_noise_scale=0.0).eval()
    flat.load_state_dict(policy.state_dict())

    def sample(p, seed):
        return p.sample_chunk(batch, generator=torch.Generator().manual_seed(seed))

    assert torch.equal(sample(flat, 0), sample(flat, 1))  # no noise: the seed does not matter
    assert not torch.allclose(sample(flat, 0), sample(policy, 0))
    zero = torch.zeros(2, C.CHUNK_LEN, C.ACTION_DIM)
    assert torch.equal(
        sample(flat, 0), rtc.euler_sample(policy._velocity_fn(policy._context(batch)), zero, 10)
    )
    with pytest.raises(ValueError, match="sample_noise_scale"):
        CompactConfig(sample_noise_scale=1.5)


def test_inference_latency_batch1_is_printed():
    policy = shared_policy()
    batch = make_batch(1, target=False)
    times = []
    for i in range(12):
        t0 = time.perf_counter()
        policy.sample_chunk(batch, generator=torch.Generator().manual_seed(i))
        times.append(time.perf_counter() - t0)
    p50, p95 = np.percentile(np.array(times[2:]) * 1e3, [50, 95])
    print(f"tiny compact policy, 64x64, 10 flow steps, batch 1: p50 {p50:.1f} ms, p95 {p95:.1f} ms")


def test_bad_inputs_are_named():
    policy = shared_policy()
    batch = make_batch(2, target=False)
    with pytest.raises(ValueError, match=r"observation\.images\.base"):
        policy.sample_chunk({**batch, C.OBS_IMAGE_BASE: torch.rand(2, 3, 32, 32)})
    with pytest.raises(ValueError, match="task"):
        policy.sample_chunk({**batch, "task": ["one"]})
    no_images = {k: v for k, v in batch.items() if "images" not in k}
    with pytest.raises(ValueError, match="neither"):
        policy.sample_chunk(no_images)
    with pytest.raises(ValueError, match=r"observation\.state"):
        policy.sample_chunk({**batch, C.OBS_STATE: torch.zeros(2, 7)})


# -- backbones and LoRA -----------------------------------------------------------------------
def test_frozen_vision_is_excluded_from_training():
    policy = shared_policy()
    assert all(not p.requires_grad for p in policy.vision.parameters())
    trainable = {id(p) for p in policy.trainable_parameters()}
    assert not trainable & {id(p) for p in policy.vision.parameters()}
    names = policy._trainable
    assert not any(n.startswith("vision.") for n in names)
    lang = [n for n in names if n.startswith("language.")]
    assert lang and all(".lora_" in n for n in lang)  # only the adapters of MiniLM
    assert any(n.startswith("expert.") for n in names)
    assert {id(p) for p in policy.parameters() if p.requires_grad} == trainable


def test_vision_backbone_is_pretrained_and_stays_in_eval_mode():
    policy = new_policy(freeze_vision=False)
    policy.train()
    assert not policy.vision.net.training  # BN statistics / drop-connect stay fixed
    assert any(n.startswith("vision.") for n in policy._trainable)
    # ImageNet-pretrained: the stem is not at its initialisation (BN weight != 1 everywhere)
    assert not torch.allclose(policy.vision.net._bn0.weight, torch.ones(32))
    batch = make_batch(2)
    with torch.no_grad():  # the frozen copy (batch norms folded, channels-last) agrees
        folded = shared_policy().vision_features(batch)
        assert torch.allclose(policy.vision_features(batch), folded, atol=1e-4)
    with pytest.raises(ValueError, match="freeze_vision=False"):
        policy({**batch, FEATURES_VISION: torch.zeros(2, 2, 4, 1280)})


def test_lora_rank16_on_minilm_attention():
    from peft.tuners.lora import LoraLayer

    policy = shared_policy()
    peft_model = policy.language.model
    assert peft_model.peft_config["default"].r == 16
    lora = {n: m for n, m in peft_model.named_modules() if isinstance(m, LoraLayer)}
    layers = peft_model.base_model.model.config.num_hidden_layers
    assert len(lora) == 3 * layers == 18
    for name, module in lora.items():
        assert name.rsplit(".", 1)[-1] in ("query", "key", "value")
        assert ".attention.self." in name
        assert module.r["default"] == 16
        assert module.lora_A["default"].weight.shape == (16, 384)
        assert module.lora_B["default"].weight.shape == (384, 16)
        assert not module.base_layer.weight.requires_grad


# -- feature cache -----------------------------------------------------------------------------
def test_vision_grid_pools_the_last_map_and_the_full_grid_keeps_every_cell():
    """At 128 px EfficientNet's last map is 4 x 4: grid 4 keeps its 16 cells per camera, and
    grid 2's tokens are the means of its 2 x 2 blocks (row-major); both policies train."""
    batch = make_batch(2, size=(128, 128))
    fine = new_policy(image_size=(128, 128), vision_grid=4).eval()
    coarse = new_policy(image_size=(128, 128), vision_grid=2).eval()
    assert fine.vision_fingerprint != coarse.vision_fingerprint  # no cache shared by mistake
    with torch.no_grad():
        f, c = fine.vision_features(batch), coarse.vision_features(batch)
    assert f.shape == (2, 2, 16, 1280) and c.shape == (2, 2, 4, 1280)
    blocks = f.reshape(2, 2, 2, 2, 2, 2, 1280).mean(dim=(3, 5))  # (rows, 2, cols, 2) -> 2 x 2
    assert torch.allclose(blocks.reshape(2, 2, 4, 1280), c, atol=1e-5)
    assert not torch.allclose(f[:, :, 0], f[:, :, 15])  # the cells differ: where things are
    fine.train()
    loss, _ = fine(_fixed_flow(batch))
    loss.backward()
    grad = fine.expert.vision_embed.grad
    assert grad is not None and grad.shape[-2] == 16 and torch.isfinite(grad).all()


def test_the_mid_layer_gives_8_by_8_tokens_of_block_10_and_trains():
    """vision_layer 'mid': block 10's 112-channel map (1/16 of the image: 8 x 8 at 128 px),
    the same as running the unfolded network's first 11 blocks, with its own fingerprint."""
    batch = make_batch(2, size=(128, 128))
    mid = new_policy(image_size=(128, 128), vision_grid=8, vision_layer="mid").eval()
    head = new_policy(image_size=(128, 128), vision_grid=8).eval()
    assert mid.vision_fingerprint != head.vision_fingerprint
    assert "layer=" not in head.vision_fingerprint  # the head's identity is what it was
    with torch.no_grad():
        f = mid.vision_features(batch)
    assert f.shape == (2, 2, 64, 112)
    ref = VisionBackbone((128, 128), 8, frozen=False)  # batch norms not folded
    with torch.no_grad():
        net, x = ref.net, (batch[C.OBS_IMAGE_BASE] - ref.mean) / ref.std
        x = net._swish(net._bn0(net._conv_stem(x)))
        for block in net._blocks[:11]:
            x = block(x, drop_connect_rate=None)
    assert torch.allclose(f[:, 0], x.flatten(2).transpose(1, 2), atol=1e-4)
    mid.train()
    loss, _ = mid(_fixed_flow(batch))
    loss.backward()
    assert torch.isfinite(mid.expert.vision_proj.weight.grad).all()
    assert mid.expert.vision_proj.in_features == 112
    with pytest.raises(ValueError, match="vision_layer must be 'head', 'mid' or 'early'"):
        new_policy(vision_layer="tail")


def test_the_early_layer_gives_16_by_16_tokens_of_block_4():
    """vision_layer 'early': block 4's 40-channel map (1/8 of the image: 16 x 16 at 128 px),
    the unfolded network's first 5 blocks, with a fingerprint of its own."""
    batch = make_batch(2, size=(128, 128))
    early = new_policy(image_size=(128, 128), vision_grid=16, vision_layer="early").eval()
    mid = new_policy(image_size=(128, 128), vision_grid=16, vision_layer="mid").eval()
    assert early.vision_fingerprint != mid.vision_fingerprint
    with torch.no_grad():
        f = early.vision_features(batch)
    assert f.shape == (2, 2, 256, 40) and early.expert.vision_proj.in_features == 40
    ref = VisionBackbone((128, 128), 16, frozen=False)
    with torch.no_grad():
        net, x = ref.net, (batch[C.OBS_IMAGE_WRIST] - ref.mean) / ref.std
        x = net._swish(net._bn0(net._conv_stem(x)))
        for block in net._blocks[:5]:
            x = block(x, drop_connect_rate=None)
    assert x.shape[-2:] == (16, 16)  # no pooling at this grid
    assert torch.allclose(f[:, 1], x.flatten(2).transpose(1, 2), atol=1e-4)


def test_context_layers_mix_the_conditioning_tokens_and_ignore_padded_text():
    """With context_layers > 0 every vision token's key depends on the instruction (the
    encoder's self-attention); padded language tokens stay invisible; and it trains."""
    policy = new_policy(context_layers=2).eval()
    assert len(policy.expert.encoder) == 2
    plain = new_policy().eval()
    assert len(plain.expert.encoder) == 0
    b, t, d = 2, plain.config.vision_tokens_per_camera, plain.config.vision_dim
    g = torch.Generator().manual_seed(3)
    vision = torch.randn(b, 2, t, d, generator=g)
    lang, state = torch.randn(b, 5, 384, generator=g), torch.randn(b, C.STATE_DIM, generator=g)
    mask = torch.tensor([[True] * 5, [True, True, True, False, False]])
    other = lang.clone()
    other[:, 0] += 1.0  # a real token of both samples
    padded = lang.clone()
    padded[1, 3:] += 100.0  # sample 1's padded tokens only
    with torch.no_grad():
        for model, mixes in ((policy, True), (plain, False)):
            ref = model.expert.context(vision, lang, mask, state).kv[0][0][:, :, : 2 * t]
            moved = model.expert.context(vision, other, mask, state).kv[0][0][:, :, : 2 * t]
            assert torch.allclose(ref, moved) is not mixes  # vision keys see the text or not
        ref = policy.expert.context(vision, lang, mask, state).kv[1]
        same = policy.expert.context(vision, padded, mask, state).kv[1]
    assert torch.allclose(ref[0][1, :, : 2 * t], same[0][1, :, : 2 * t], atol=1e-5)
    policy.train()
    loss, _ = policy(_fixed_flow(make_batch(2)))
    loss.backward()
    grad = policy.expert.encoder[0].qkv.weight.grad
    assert grad is not None and torch.isfinite(grad).all() and grad.abs().sum() > 0


def test_keypoints_locate_the_cell_the_instruction_queries_and_train():
    """keypoints K: 2K more context tokens; each keypoint is a softmax over one camera's
    cells whose query the instruction picks, so a cell that matches the query draws the
    keypoint's expected position onto its centre; padded text does not move it."""
    from pipeline.policy.compact.expert import LanguageKeypoints, masked_mean

    policy = new_policy(keypoints=3, vision_grid=2).eval()
    plain = new_policy(vision_grid=2).eval()
    b, t, d = 2, 4, policy.config.vision_dim
    g = torch.Generator().manual_seed(5)
    vision = torch.randn(b, 2, t, d, generator=g)
    lang, state = torch.randn(b, 5, 384, generator=g), torch.randn(b, C.STATE_DIM, generator=g)
    mask = torch.tensor([[True] * 5, [True, True, True, False, False]])
    with torch.no_grad():
        n_kp = policy.expert.context(vision, lang, mask, state).mask.shape[-1]
        n_plain = plain.expert.context(vision, lang, mask, state).mask.shape[-1]
    assert n_kp == n_plain + 2 * 3
    kp = LanguageKeypoints(1, 8, 2, 16)
    assert kp.cells.tolist() == [[-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5], [0.5, 0.5]]
    with torch.no_grad():  # a query that one cell's (normalised) feature matches strongly
        kp.query.weight.zero_()
        kp.query.bias.copy_(torch.tensor([0, 0, 0, 0, 0, 0, 0, 60.0] * 2))
        v = torch.zeros(1, 2, 4, 8)
        v[0, :, :, 0] = 1.0  # every cell has some feature,
        v[0, 0, 1, 7], v[0, 1, 2, 7] = 5.0, 5.0  # base: cell 1 matches, wrist: cell 2
        w = kp.weights(v, torch.zeros(1, 384))
    assert w[0, 0, 0].argmax() == 1 and w[0, 1, 0].argmax() == 2 and w[0, 0, 0, 1] > 0.99
    padded = lang.clone()
    padded[1, 3:] += 100.0
    assert torch.allclose(masked_mean(lang, mask)[1], masked_mean(padded, mask)[1])
    policy.train()
    loss, _ = policy(_fixed_flow(make_batch(2)))
    loss.backward()
    grad = policy.expert.keypoints.query.weight.grad
    assert grad is not None and torch.isfinite(grad).all() and grad.abs().sum() > 0
    with pytest.raises(ValueError, match="keypoints must be an int >= 0"):
        new_policy(keypoints=-1)


def test_feature_cache_gives_the_same_loss_and_computes_once(tmp_path):
    policy = shared_policy()
    batch = _fixed_flow(make_batch(3))
    cache = FeatureCache(policy.vision_fingerprint)
    calls = []

    def compute(sub):
        calls.append(sub[C.OBS_IMAGE_BASE].shape[0])
        return policy.vision_features(sub)

    feats = cache.fetch([10, 11, 12], batch, compute)
    again = cache.fetch([12, 10, 11], batch, compute)
    assert calls == [3] and len(cache) == 3 and cache.hits == 3
    assert torch.equal(again[0], feats[2])
    with torch.no_grad():
        ref, _ = policy(batch)
        no_images = {k: v for k, v in batch.items() if "images" not in k}
        cached, _ = policy({**no_images, FEATURES_VISION: feats})
    assert torch.allclose(ref, cached, atol=1e-5)
    path = cache.save(tmp_path / "vision.safetensors")
    loaded = FeatureCache.load(path, policy.vision_fingerprint)
    assert len(loaded) == 3 and torch.equal(loaded.fetch([10], batch, compute)[0], feats[0])
    with pytest.raises(ValueError, match="recompute the cache"):
        FeatureCache.load(path, policy.vision_fingerprint.replace("64x64", "128x128"))
    with pytest.raises(ValueError, match="expected"):
        policy({**no_images, FEATURES_VISION: feats[:, :1]})


def test_content_key_is_deterministic():
    b = make_batch(2, target=False)
    base, wrist = b[C.OBS_IMAGE_BASE], b[C.OBS_IMAGE_WRIST]
    k0 = content_key(base[0], wrist[0])
    assert k0 == content_key(base[0].clone(), wrist[0].clone()) and 0 <= k0 < 2**63
    assert k0 != content_key(base[1], wrist[1])


def test_language_is_encoded_once_per_text_and_cached_in_inference():
    policy = shared_policy()
    batch = make_batch(4, target=False)  # tasks 0 and 3 are the same
    calls = []
    original = policy.language.forward

    def counting(texts):
        calls.append(list(texts))
        return original(texts)

    policy._lang_cache.clear()
    policy.language.forward = counting
    try:
        a = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(0))
        b = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(0))
    finally:
        del policy.language.forward
    assert [len(c) for c in calls] == [3]  # three distinct texts, once
    assert torch.equal(a, b)


def test_language_cache_eviction_never_drops_a_text_the_batch_needs(monkeypatch):
    # more distinct texts than the cache holds: a batch's cached texts must survive the
    # insertion of its new ones (they were evicted first-in-first-out, a KeyError)
    import pipeline.policy.compact.modeling_compact as mc

    policy = shared_policy()
    policy.eval()
    monkeypatch.setattr(mc, "_LANG_CACHE_SIZE", 2)
    policy._lang_cache.clear()
    with torch.no_grad():
        policy._language(["pick the red block", "pick the blue block"])
        feats, mask = policy._language(["pick the red block", "water the plant", "store it"])
        ref, ref_mask = policy.language(["pick the red block", "water the plant", "store it"])
    assert len(policy._lang_cache) == 2 and "store it" in policy._lang_cache
    assert torch.equal(mask, ref_mask) and torch.allclose(feats[mask], ref[ref_mask], atol=1e-6)
    # recency, not insertion order, decides: a text used again is kept
    with torch.no_grad():
        policy._language(["store it"])
        policy._language(["pick the green block"])
    assert list(policy._lang_cache) == ["store it", "pick the green block"]


def test_language_cache_is_bounded_by_bytes_too(monkeypatch):
    """Long distinct prompts cannot pile up: the cache counts the bytes of each text and its
    features, evicts the least recently used beyond the bound, and its count stays exact."""
    import pipeline.policy.compact.modeling_compact as mc

    policy = shared_policy()
    policy.eval()
    policy._lang_cache.clear()
    with torch.no_grad():
        policy._language(["grasp the red block"])
    one = policy._lang_cache.nbytes
    assert one == len(b"grasp the red block") + policy._lang_cache["grasp the red block"].nbytes
    monkeypatch.setattr(mc, "_LANG_CACHE_BYTES", 3 * one + 2000)
    texts = [f"grasp the red block {'x' * 400} {i}" for i in range(6)]
    with torch.no_grad():
        for t in texts:
            policy._language([t])
    cache = policy._lang_cache
    assert 1 <= len(cache) < 6 and cache.nbytes <= 3 * one + 2000
    assert list(cache)[-1] == texts[-1]  # the newest stays
    assert cache.nbytes == sum(len(t.encode()) + f.nbytes for t, f in cache.items())
    cache.clear()
    assert cache.nbytes == 0


def test_language_cache_follows_weight_changes():
    policy = shared_policy()
    batch = make_batch(2, target=False)
    lora_b = next(p for n, p in policy.language.named_parameters() if "lora_B" in n)

    def sample():
        return policy.sample_chunk(batch, generator=torch.Generator().manual_seed(0))

    before = sample()
    with torch.no_grad():
        lora_b.add_(0.5)  # an optimizer step while in eval mode
    try:
        assert not torch.allclose(sample(), before)
    finally:
        with torch.no_grad():
            lora_b.sub_(0.5)
    assert torch.allclose(sample(), before, atol=1e-6)


def test_lora_rank_zero_freezes_minilm_and_caches_its_features_in_training_too():
    policy = new_policy(lora_rank=0).train()
    assert not policy.language.trainable and not policy.language.model.training
    assert not any("language" in n for n, _ in policy.named_parameters() if n in policy._trainable)
    frozen = {n: p.detach().clone() for n, p in policy.language.named_parameters()}
    calls = []
    original = policy.language.forward

    def counting(texts):
        calls.append(list(texts))
        return original(texts)

    policy.language.forward = counting
    batch = _fixed_flow(make_batch(4))  # three distinct texts
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=1e-3)
    losses = []
    for _ in range(8):
        loss, _ = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    del policy.language.forward
    assert [len(c) for c in calls] == [3]  # encoded once over eight updates
    assert losses[-1] < losses[0]  # the expert still learns
    assert all(torch.equal(p, frozen[n]) for n, p in policy.language.named_parameters())
    # the frozen features are MiniLM's plain ones: the same as a LoRA policy before training
    # (LoRA's B starts at zero)
    lora = new_policy()
    with torch.no_grad():
        a, ma = policy._language(["store the block"])
        b, mb = lora.eval()._language(["store the block"])
    assert torch.equal(ma, mb) and torch.allclose(a, b, atol=1e-5)
    with pytest.raises(ValueError, match="lora_rank must be an int >= 0"):
        CompactConfig(lora_rank=-1)
