"""The pi05 chunk policy on a tiny random base: LoRA training, save/reload, bad loads, RTC.

Everything runs on the CPU with the tiny configuration (``Pi05ChunkConfig.tiny_test``:
LM width 64, expert width 32, 2 layers, a 1-layer SigLIP on 64x64 images, a local
byte-level tokenizer), so no hub download is involved.
"""

from __future__ import annotations

import json

import pytest
import torch

pytest.importorskip("lerobot.policies.pi05")

from pipeline import constants as C
from pipeline.policy.base import CONFIG_FILE, WEIGHTS_FILE
from pipeline.policy.pi05 import Pi05ChunkConfig, PI05ChunkPolicy
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)

B = 2


# Tiny matrices: intra-op threads only add contention (5x slower on a loaded 2-core box).
pytestmark = pytest.mark.usefixtures("single_thread")


def _gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


@pytest.fixture(scope="module")
def batch() -> dict:
    g = _gen(123)
    pad = torch.zeros(B, C.CHUNK_LEN, dtype=torch.bool)
    pad[1, 7:] = True  # the second window ends early: held final state
    return {
        C.OBS_IMAGE_BASE: torch.rand(B, 3, 64, 64, generator=g),
        C.OBS_IMAGE_WRIST: torch.rand(B, 3, 64, 64, generator=g),
        C.OBS_STATE: torch.rand(B, C.STATE_DIM, generator=g) * 2 - 1,
        "task": ["grasp the green bottle", "water the plant at site_b"],
        C.TARGET_CHUNK: torch.randn(B, C.CHUNK_LEN, C.ACTION_DIM, generator=g).clamp(-1, 1),
        C.TARGET_CHUNK_PAD: pad,
    }


@pytest.fixture(scope="module")
def trained(batch, tmp_path_factory):
    """A tiny policy after 4 AdamW steps, its parameters before, the losses and its save dir."""
    pol = PI05ChunkPolicy(Pi05ChunkConfig.tiny_test(seed=1))
    before = {n: p.detach().clone() for n, p in pol.inner.named_parameters()}
    opt = torch.optim.AdamW(pol.trainable_parameters(), lr=3e-3)
    pol.train()
    losses = []
    for _ in range(4):
        loss, logs = pol(batch, generator=_gen(7))  # same noise/time: a fixed objective
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(logs["loss"])
    directory = tmp_path_factory.mktemp("pi05") / "ckpt"
    pol.save_pretrained(directory)
    return pol, before, losses, directory


def test_lora_training_changes_only_trainable(trained):
    pol, before, losses, _ = trained
    assert losses[-1] < losses[0], losses
    trainable = set(pol.trainable_state())
    for n, p in pol.inner.named_parameters():
        if n in trainable:
            continue
        assert torch.equal(p, before[n]), f"frozen {n} changed"
    changed = [n for n in trainable if not torch.equal(pol.inner.get_parameter(n), before[n])]
    assert any("lora_B" in n for n in changed) and any("action_out_proj" in n for n in changed)


def test_padded_entries_carry_no_loss(batch, monkeypatch):
    """The loss averages the per-element flow loss over unpadded entries and the 8 real dims.

    (Padded targets still enter the noisy input x_t, as in LeRobot: the suffix attends
    bidirectionally, so only their *loss* is dropped, not their influence.)
    """
    pol = PI05ChunkPolicy(Pi05ChunkConfig.tiny_test())
    pad = batch[C.TARGET_CHUNK_PAD]
    per_element = torch.full((B, C.CHUNK_LEN, 32), 1000.0)  # padded entries and dims 8..31
    real = torch.arange(B * C.CHUNK_LEN * C.ACTION_DIM, dtype=torch.float32)
    per_element[:, :, : C.ACTION_DIM] = real.reshape(B, C.CHUNK_LEN, C.ACTION_DIM)
    per_element[pad] = 1000.0
    expected = per_element[~pad][:, : C.ACTION_DIM].mean()
    monkeypatch.setattr(pol.inner.model, "forward", lambda *a: per_element.clone())
    loss, logs = pol(batch, generator=_gen(0))
    torch.testing.assert_close(loss, expected)
    assert logs["valid_fraction"] == pytest.approx(17 / 20)
    loss_all, _ = pol({k: v for k, v in batch.items() if k != C.TARGET_CHUNK_PAD})
    assert loss_all > 100  # without a pad mask every entry counts


def test_sampling_is_seeded(trained, batch):
    pol = trained[0]
    a = pol.sample_chunk(batch, generator=_gen(5))
    assert a.shape == (B, C.CHUNK_LEN, C.ACTION_DIM) and a.dtype == torch.float32
    assert torch.equal(a, pol.sample_chunk(batch, generator=_gen(5)))
    assert not torch.allclose(a, pol.sample_chunk(batch, generator=_gen(6)))
    assert pol.training  # sampling restores the mode it found


def test_save_reload_identical_samples(trained, batch):
    pol, _, _, directory = trained
    cfg = json.loads((directory / CONFIG_FILE).read_text())
    assert cfg["policy_type"] == "pi05" and cfg["config"]["seed"] == 1
    from safetensors.torch import load_file

    saved = load_file(str(directory / WEIGHTS_FILE))
    assert set(saved) == set(pol.trainable_state())  # adapter + projections, no base weights
    again = PI05ChunkPolicy.from_pretrained(directory)
    for n, p in pol.inner.state_dict().items():
        assert torch.equal(p, again.inner.state_dict()[n]), n
    torch.testing.assert_close(
        again.sample_chunk(batch, generator=_gen(9)),
        pol.sample_chunk(batch, generator=_gen(9)),
        rtol=0,
        atol=0,
    )


def _copy(directory, tmp_path):
    out = tmp_path / "ckpt"
    out.mkdir()
    for name in (CONFIG_FILE, WEIGHTS_FILE):
        (out / name).write_bytes((directory / name).read_bytes())
    return out


def test_bad_loads(trained, tmp_path):
    from safetensors.torch import load_file, save_file

    directory = _copy(trained[3], tmp_path)
    cfg_path, w_path = directory / CONFIG_FILE, directory / WEIGHTS_FILE
    good_cfg, good_w = cfg_path.read_text(), w_path.read_bytes()
    tensors = load_file(str(w_path))

    def expect(match, exc=ValueError):
        with pytest.raises(exc, match=match):
            PI05ChunkPolicy.from_pretrained(directory)
        cfg_path.write_text(good_cfg)
        w_path.write_bytes(good_w)

    cfg_path.write_text(good_cfg.replace('"policy_type": "pi05"', '"policy_type": "act"'))
    expect("policy_type")
    cfg_path.write_text("{not json")
    expect("JSON")
    cfg_path.write_text(good_cfg.replace('"lora_rank_language": 16', '"lora_rank_language": 8'))
    expect("shape mismatch")
    name = sorted(tensors)[0]
    save_file({k: v for k, v in tensors.items() if k != name}, str(w_path))
    expect("missing")
    save_file({**tensors, "model.extra.weight": torch.zeros(1)}, str(w_path))
    expect("unexpected")
    w_path.write_bytes(good_w[: len(good_w) // 2])
    expect("corrupted")
    w_path.write_bytes(b"\x00" * 64)
    expect("corrupted")
    w_path.unlink()
    expect("not found", FileNotFoundError)


def test_unreachable_pretrained_base(tmp_path, monkeypatch):
    import huggingface_hub.constants

    with pytest.raises(FileNotFoundError, match=r"no model\.safetensors"):
        PI05ChunkPolicy(Pi05ChunkConfig(pretrained=str(tmp_path)))
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)
    with pytest.raises(FileNotFoundError, match=r"lerobot/pi05_base.*not reachable"):
        PI05ChunkPolicy(Pi05ChunkConfig(pretrained="lerobot/pi05_base"))


def test_prefix_guidance_pulls_towards_prefix(trained, batch):
    pol = trained[0]
    prefix = torch.full((B, C.CHUNK_LEN, C.ACTION_DIM), 0.8)
    d = 4
    free = pol.sample_chunk(batch, generator=_gen(11))
    guided = pol.sample_chunk_with_prefix(batch, prefix, d, generator=_gen(11), soft_len=3)
    err_free = (free[:, :d] - prefix[:, :d]).abs().mean()
    err_guided = (guided[:, :d] - prefix[:, :d]).abs().mean()
    assert err_guided < 0.5 * err_free, (err_guided, err_free)
    # max_guidance = 0 is plain sampling: the same noise, the same Euler steps
    zero = pol.sample_chunk_with_prefix(batch, prefix, d, generator=_gen(11), max_guidance=0.0)
    torch.testing.assert_close(zero, free, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="prefix must be"):
        pol.sample_chunk_with_prefix(batch, prefix[:, :5], d)


def test_registry_make_and_load(tmp_path):
    """``registry.make_policy`` / ``load_policy``: image_size from the processor, round trip."""
    import numpy as np

    from pipeline.policy import registry
    from pipeline.policy.processor import ChunkProcessor

    z, o = np.zeros(C.STATE_DIM), np.ones(C.ACTION_DIM)
    proc = ChunkProcessor(z - 1, z + 1, o * -2, o * 2, (48, 64))
    tiny = Pi05ChunkConfig.tiny_test().to_dict()
    hydra = {"name": "pi05", "lora_rank_language": 16, "lora_rank_action_expert": 32}
    pol = registry.make_policy("pi05", {**hydra, "tiny": tiny["tiny"], "resolution": 64}, proc)
    assert pol.config.image_size == (48, 64) and pol.config.pretrained is None
    pol.save_pretrained(tmp_path)
    proc.save(tmp_path)
    again, proc2 = registry.load_policy(tmp_path)
    assert isinstance(again, PI05ChunkPolicy) and again.config == pol.config
    assert proc2.image_size == (48, 64)
    with pytest.raises(ValueError, match="image_size"):
        registry.make_policy("pi05", {**hydra, "tiny": tiny["tiny"], "image_size": [9, 9]}, proc)
    with pytest.raises(ValueError, match="unknown"):
        registry.make_policy("pi05", {**hydra, "lora_rank": 3}, proc)
