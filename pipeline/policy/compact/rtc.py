"""Euler sampling of a flow policy, plain and with real-time-chunking guidance.

Time convention (pi0's, used throughout the ``compact`` policy): t = 1 is pure noise,
t = 0 the data; x_t = t * noise + (1 - t) * actions and the network predicts the
velocity v = noise - actions, so sampling integrates dx/dt = v from t = 1 down to 0
with ``num_steps`` Euler steps of size 1 / num_steps.

Real-time chunking (Black, Galliker, Levine, "Real-Time Execution of Action Chunking
Flow Policies", NeurIPS 2025, Alg. 1) treats the next chunk as inpainting of the actions
already committed from the previous one.  At every flow step, with tau = 1 - t their
time:

1. the one-step estimate of the final chunk, A1 = x - t * v(x, t) (their A^tau + (1 - tau) v);
2. the weighted error e = W * (Y - A1) against the prefix Y, with W = 1 on the first
   ``prefix_len`` (frozen) entries, c * (e^c - 1) / (e - 1) with c going linearly from 1
   to 0 (both excluded) over the next ``soft_len`` entries, and 0 after (:func:`prefix_weights`);
3. its vector-Jacobian product g = e^T dA1/dx through the velocity field (autograd; the
   context is fixed, only x varies);
4. the guided velocity v - w g with w = min(beta, (1 - tau) / (tau * r^2)),
   r^2 = (1 - tau)^2 / (tau^2 + (1 - tau)^2) (:func:`guidance_weight`; beta =
   ``max_guidance``).  The minus sign is the pi0 time direction: a step
   x += -(1/n) (v - w g) moves x along +g, which reduces the weighted error.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from pipeline import constants as C

Velocity = Callable[[torch.Tensor, float], torch.Tensor]  # (x (B, K, D), t) -> v (B, K, D)


def prefix_weights(prefix_len: int, soft_len: int, horizon: int = C.CHUNK_LEN) -> torch.Tensor:
    """(horizon,) RTC weights W: ones on the prefix, an exponential ramp, then zeros."""
    if not 0 <= prefix_len <= horizon:
        raise ValueError(f"prefix_len must be in [0, {horizon}], got {prefix_len}")
    if soft_len < 0:
        raise ValueError(f"soft_len must be >= 0, got {soft_len}")
    soft_len = min(soft_len, horizon - prefix_len)
    w = torch.zeros(horizon)
    w[:prefix_len] = 1.0
    if soft_len:
        c = torch.linspace(1.0, 0.0, soft_len + 2)[1:-1]
        w[prefix_len : prefix_len + soft_len] = c * torch.expm1(c) / (math.e - 1.0)
    return w


def guidance_weight(t: float, max_guidance: float) -> float:
    """RTC's clipped guidance weight at pi0 time t (tau = 1 - t in the paper's notation)."""
    tau = 1.0 - t
    if tau <= 0.0 or tau >= 1.0:  # the closed form diverges at both ends: clip
        return float(max_guidance)
    inv_r2 = (tau**2 + (1.0 - tau) ** 2) / (1.0 - tau) ** 2
    return float(min(max_guidance, (1.0 - tau) / tau * inv_r2))


def _times(num_steps: int) -> list[float]:
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    return [1.0 - i / num_steps for i in range(num_steps)]


def euler_sample(velocity: Velocity, noise: torch.Tensor, num_steps: int) -> torch.Tensor:
    """Integrate the flow from t = 1 (``noise``) to t = 0 with ``num_steps`` Euler steps."""
    x, dt = noise, -1.0 / num_steps
    for t in _times(num_steps):
        x = x + dt * velocity(x, t)
    return x


def guided_euler_sample(
    velocity: Velocity,
    noise: torch.Tensor,
    prefix: torch.Tensor,
    weights: torch.Tensor,
    num_steps: int,
    max_guidance: float,
) -> torch.Tensor:
    """:func:`euler_sample` with RTC prefix guidance (module doc), batched over B.

    ``prefix`` (B, K, D) is the previous chunk aligned to this one (entry k of the prefix is
    the action this chunk's entry k should continue); ``weights`` (K,) from
    :func:`prefix_weights`.  Returns the detached final chunk.
    """
    if prefix.shape != noise.shape:
        raise ValueError(f"prefix shape {tuple(prefix.shape)} != chunk shape {tuple(noise.shape)}")
    if not max_guidance >= 0:
        raise ValueError(f"max_guidance must be >= 0, got {max_guidance}")
    w = weights.to(device=noise.device, dtype=noise.dtype).view(1, -1, 1)
    prefix = prefix.to(device=noise.device, dtype=noise.dtype).detach()
    x, dt = noise.detach(), -1.0 / num_steps
    for t in _times(num_steps):
        with torch.enable_grad():
            xg = x.detach().requires_grad_(True)
            v = velocity(xg, t)
            a1 = xg - t * v  # one-step estimate of the final chunk
            err = (prefix - a1) * w
            (g,) = torch.autograd.grad(a1, xg, grad_outputs=err.detach())
        x = x + dt * (v.detach() - guidance_weight(t, max_guidance) * g)
    return x.detach()
