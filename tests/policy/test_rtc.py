"""Real-time chunking guidance (Black et al., NeurIPS 2025) in ``pipeline.policy.compact.rtc``."""

from __future__ import annotations

import math

import pytest
import torch

from pipeline import constants as C
from pipeline.policy.compact import rtc
from tests.policy.compact_support import (  # noqa: F401 (single_thread is a fixture)
    make_batch,
    shared_policy,
    single_thread,
)

pytestmark = pytest.mark.usefixtures("single_thread")


def test_prefix_weights():
    w = rtc.prefix_weights(3, 4)
    assert w.shape == (C.CHUNK_LEN,)
    assert w[:3].tolist() == [1.0, 1.0, 1.0] and w[7:].tolist() == [0.0, 0.0, 0.0]
    soft = w[3:7]
    assert all(0.0 < float(v) < 1.0 for v in soft) and bool((soft[1:] < soft[:-1]).all())
    c = 4 / 5  # first soft entry: c = 1 - 1 / (soft_len + 1), weight c (e^c - 1) / (e - 1)
    assert float(soft[0]) == pytest.approx(c * math.expm1(c) / (math.e - 1), rel=1e-6)
    assert rtc.prefix_weights(8, 5)[8:].gt(0).all()  # soft region clipped to the chunk
    assert rtc.prefix_weights(0, 0).eq(0).all() and rtc.prefix_weights(10, 0).eq(1).all()
    for bad in ((-1, 0), (11, 0), (2, -1)):
        with pytest.raises(ValueError):
            rtc.prefix_weights(*bad)


def test_guidance_weight():
    assert rtc.guidance_weight(1.0, 5.0) == 5.0  # pure noise: clipped
    assert rtc.guidance_weight(0.0, 5.0) == 5.0
    assert rtc.guidance_weight(0.5, 5.0) == pytest.approx(2.0)  # (1-tau)/tau / r^2 at tau=1/2
    assert rtc.guidance_weight(0.5, 1.5) == 1.5
    assert rtc.guidance_weight(0.3, 0.0) == 0.0


def test_guidance_uses_the_vjp_through_the_velocity_field():
    """One guided step on a linear field v = x M equals the closed form with (I - t M^T)."""
    g = torch.Generator().manual_seed(0)
    m = torch.randn(C.ACTION_DIM, C.ACTION_DIM, generator=g) * 0.5
    noise = torch.randn(2, C.CHUNK_LEN, C.ACTION_DIM, generator=g)
    prefix = torch.randn(2, C.CHUNK_LEN, C.ACTION_DIM, generator=g)
    w = rtc.prefix_weights(4, 3)

    def velocity(x, t):
        return x @ m

    out = rtc.guided_euler_sample(velocity, noise, prefix, w, num_steps=1, max_guidance=5.0)
    err = (prefix - (noise - 1.0 * noise @ m)) * w.view(1, -1, 1)
    vjp = err - 1.0 * err @ m.T
    expected = noise - (noise @ m - 5.0 * vjp)
    assert torch.allclose(out, expected, atol=1e-5)
    unguided = rtc.guided_euler_sample(velocity, noise, prefix, torch.zeros(10), 4, 5.0)
    assert torch.allclose(unguided, rtc.euler_sample(velocity, noise, 4), atol=1e-6)


def test_prefix_is_followed_much_more_closely_than_without_guidance():
    policy = shared_policy()
    batch = make_batch(4, target=False)
    prefix = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(100))
    prefix_len = 4

    def first_err(chunk):
        return float((chunk[:, :prefix_len] - prefix[:, :prefix_len]).abs().mean())

    errs = {"guided": [], "unguided": []}
    for seed in range(3):
        gen = torch.Generator().manual_seed(seed)
        guided = policy.sample_chunk_with_prefix(batch, prefix, prefix_len, generator=gen)
        free = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(seed))
        assert guided.shape == (4, C.CHUNK_LEN, C.ACTION_DIM) and torch.isfinite(guided).all()
        errs["guided"].append(first_err(guided))
        errs["unguided"].append(first_err(free))
    guided, free = (sum(v) / len(v) for v in (errs["guided"], errs["unguided"]))
    print(
        f"RTC prefix error (mean |a - prefix| over the first {prefix_len} entries): "
        f"guided {guided:.4f}, unguided {free:.4f}, ratio {guided / free:.3f}"
    )
    assert guided < 0.1 * free


def test_prefix_len_zero_equals_sample_chunk():
    policy = shared_policy()
    batch = make_batch(2, target=False)
    prefix = torch.randn(2, C.CHUNK_LEN, C.ACTION_DIM)
    a = policy.sample_chunk(batch, generator=torch.Generator().manual_seed(3))
    for soft in (None, 0, 5):
        b = policy.sample_chunk_with_prefix(
            batch, prefix, 0, soft_len=soft, generator=torch.Generator().manual_seed(3)
        )
        assert torch.equal(a, b)


def test_prefix_arguments_are_checked():
    policy = shared_policy()
    batch = make_batch(2, target=False)
    with pytest.raises(ValueError, match="prefix_len"):
        policy.sample_chunk_with_prefix(batch, torch.zeros(2, 10, 8), 11)
    with pytest.raises(ValueError, match="prefix: shape"):
        policy.sample_chunk_with_prefix(batch, torch.zeros(1, 10, 8), 2)
