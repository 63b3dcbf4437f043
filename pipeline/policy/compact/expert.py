"""The ``compact`` policy's flow-matching action expert: a small transformer over the chunk.

Conditioning tokens (built once per observation by :meth:`ActionExpert.context`):

* vision: ``grid*grid`` tokens per camera (1280 -> d projection) plus a learned
  embedding per (camera, cell), so base and wrist tokens stay distinguishable;
* language: MiniLM token features (384 -> d) plus a type embedding, padded tokens
  masked out (or one mean-pooled token, ``language_pooling="mean"``);
* state: z_t (8 -> d), one token;
* ``keypoints`` K > 0: K instruction-conditioned spatial-softmax keypoints per camera
  (:class:`LanguageKeypoints`): the instruction's mean MiniLM feature gives K queries per
  camera, each a softmax over that camera's map cells, whose expected cell position
  (sub-cell precise) and attended feature become one token (the spatial softmax of
  visuomotor behaviour cloning, Levine et al. 2016, with a query the instruction picks);
* ``context_layers`` pre-norm self-attention layers (:class:`ContextLayer`) over all of
  these tokens, so an image token can be read in the light of the instruction and the
  state before the action tokens query it (the role of pi0's VLM prefix and of ACT's
  encoder; with none, only the action tokens' cross-attention can tie a colour word to
  an image region).

Action tokens (one per chunk entry, :meth:`ActionExpert.velocity`): the noisy action
x_tau (8 -> d) concatenated with a sinusoidal embedding of the flow time and mixed by
a two-layer MLP, as pi0's ``action_time_mlp`` (Black et al., "pi0", 2024), plus a learned
position embedding.  Each pre-norm layer (:class:`ExpertLayer`) self-attends over the 10
action tokens, cross-attends to the conditioning tokens and applies a GELU MLP; a final
norm + linear gives the velocity.  The context is fixed during sampling, so the tokens
and every layer's cross-attention keys and values are computed once per observation
(:class:`Context`) and reused by all Euler steps and RTC vector-Jacobian products: a
step then costs only the 10 action tokens' work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pipeline import constants as C
from pipeline.policy.compact.backbones import LANGUAGE_DIM
from pipeline.policy.compact.configuration_compact import CompactConfig


def time_embedding(t: torch.Tensor, dim: int, min_period=4e-3, max_period=4.0) -> torch.Tensor:
    """pi0's sine-cosine embedding of flow times t (B,) -> (B, dim)."""
    if dim % 2:
        raise ValueError(f"time embedding dim must be even, got {dim}")
    frac = torch.linspace(0.0, 1.0, dim // 2, dtype=torch.float32, device=t.device)
    period = min_period * (max_period / min_period) ** frac
    arg = t.float()[:, None] * (2.0 * math.pi / period)[None, :]
    return torch.cat([torch.sin(arg), torch.cos(arg)], dim=-1)


@dataclass
class Context:
    """Encoded conditioning of a batch: per-layer cross-attention keys/values and the mask."""

    kv: list[tuple[torch.Tensor, torch.Tensor]]  # per layer (B, H, N, d/H) each
    mask: torch.Tensor  # (B, 1, 1, N) bool, True = a real token to attend to

    @property
    def batch_size(self) -> int:
        return self.mask.shape[0]


class ExpertLayer(nn.Module):
    """Pre-norm block: self-attention over the action tokens, cross-attention, GELU MLP."""

    def __init__(self, d: int, heads: int, ff: int):
        super().__init__()
        self.heads = heads
        self.norm_self, self.norm_cross, self.norm_ff = (nn.LayerNorm(d) for _ in range(3))
        self.qkv, self.self_out = nn.Linear(d, 3 * d), nn.Linear(d, d)
        self.q, self.kv, self.cross_out = nn.Linear(d, d), nn.Linear(d, 2 * d), nn.Linear(d, d)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.GELU(), nn.Linear(ff, d))

    def _split(self, x: torch.Tensor) -> torch.Tensor:  # (B, N, d) -> (B, H, N, d/H)
        b, n, d = x.shape
        return x.view(b, n, self.heads, d // self.heads).transpose(1, 2)

    @staticmethod
    def _merge(x: torch.Tensor) -> torch.Tensor:  # (B, H, N, d/H) -> (B, N, d)
        b, h, n, e = x.shape
        return x.transpose(1, 2).reshape(b, n, h * e)

    def memory(self, tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        k, v = self.kv(tokens).chunk(2, dim=-1)
        return self._split(k), self._split(v)

    def forward(
        self, h: torch.Tensor, kv: tuple[torch.Tensor, torch.Tensor], mask: torch.Tensor
    ) -> torch.Tensor:
        q, k, v = (self._split(t) for t in self.qkv(self.norm_self(h)).chunk(3, dim=-1))
        h = h + self.self_out(self._merge(F.scaled_dot_product_attention(q, k, v)))
        q = self._split(self.q(self.norm_cross(h)))
        att = F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=mask)
        h = h + self.cross_out(self._merge(att))
        return h + self.ff(self.norm_ff(h))


class ContextLayer(nn.Module):
    """Pre-norm encoder block over the conditioning tokens: self-attention, GELU MLP."""

    def __init__(self, d: int, heads: int, ff: int):
        super().__init__()
        self.heads = heads
        self.norm_att, self.norm_ff = nn.LayerNorm(d), nn.LayerNorm(d)
        self.qkv, self.out = nn.Linear(d, 3 * d), nn.Linear(d, d)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.GELU(), nn.Linear(ff, d))

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """``x`` (B, N, d); ``mask`` (B, 1, 1, N) True at the tokens to attend to."""
        b, n, d = x.shape
        qkv = self.qkv(self.norm_att(x)).view(b, n, 3, self.heads, d // self.heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)  # each (B, H, N, d/H)
        att = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        x = x + self.out(att.transpose(1, 2).reshape(b, n, d))
        return x + self.ff(self.norm_ff(x))


class LanguageKeypoints(nn.Module):
    """K spatial-softmax keypoints per camera whose queries come from the instruction.

    For camera n and keypoint k the query q_nk = W_nk l + b_nk (l: the instruction's
    masked mean MiniLM feature) scores every normalised map cell v_t by q_nk . v_t /
    sqrt(C); the softmax over the cells gives the keypoint's expected position (cell
    centres in [-1, 1], x along the map's columns, y along its rows) and its attended
    feature, and (x, y, feature) -> d plus a learned (camera, k) embedding is its token.
    """

    def __init__(self, keypoints: int, channels: int, grid: int, d: int):
        super().__init__()
        self.k, self.c = keypoints, channels
        self.norm = nn.LayerNorm(channels)
        self.query = nn.Linear(LANGUAGE_DIM, 2 * keypoints * channels)
        self.out = nn.Linear(2 + channels, d)
        self.embed = nn.Parameter(torch.randn(2, keypoints, d) * 0.02)
        centre = (torch.arange(grid, dtype=torch.float32) + 0.5) / grid * 2.0 - 1.0
        y, x = torch.meshgrid(centre, centre, indexing="ij")  # row-major, as the map's cells
        self.register_buffer("cells", torch.stack([x, y], -1).view(-1, 2), persistent=False)

    def weights(self, vision: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        """(B, 2, K, T) softmax weights over the cells of ``vision`` (B, 2, T, C)."""
        b = vision.shape[0]
        q = self.query(lang).view(b, 2, self.k, self.c)
        logits = torch.einsum("bnkc,bntc->bnkt", q, self.norm(vision)) / math.sqrt(self.c)
        return logits.softmax(dim=-1)

    def forward(self, vision: torch.Tensor, lang: torch.Tensor) -> torch.Tensor:
        """(B, 2K, d) keypoint tokens of ``vision`` (B, 2, T, C) and ``lang`` (B, 384)."""
        w = self.weights(vision, lang)
        xy = w @ self.cells.to(w.dtype)  # (B, 2, K, 2)
        feat = w @ self.norm(vision)  # (B, 2, K, C)
        tokens = self.out(torch.cat([xy, feat], dim=-1)) + self.embed
        return tokens.reshape(vision.shape[0], -1, tokens.shape[-1])


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` (B, L, D) over the tokens where ``mask`` (B, L) is True -> (B, D)."""
    w = mask.to(x.dtype).unsqueeze(-1)
    return (x * w).sum(1) / w.sum(1).clamp(min=1.0)


class ActionExpert(nn.Module):
    """Context encoder + velocity field v(x_tau, tau | context) of the flow (module doc)."""

    def __init__(self, cfg: CompactConfig):
        super().__init__()
        d = cfg.d_model
        self.d_model, self.pool_language = d, cfg.language_pooling == "mean"
        self.vision_proj = nn.Linear(cfg.vision_dim, d)
        self.vision_embed = nn.Parameter(torch.randn(2, cfg.vision_tokens_per_camera, d) * 0.02)
        self.lang_proj = nn.Linear(LANGUAGE_DIM, d)
        self.lang_embed = nn.Parameter(torch.randn(d) * 0.02)
        self.state_proj = nn.Linear(C.STATE_DIM, d)
        self.context_norm = nn.LayerNorm(d)
        self.keypoints = (
            LanguageKeypoints(cfg.keypoints, cfg.vision_dim, cfg.vision_grid, d)
            if cfg.keypoints
            else None
        )
        self.encoder = nn.ModuleList(
            ContextLayer(d, cfg.expert_heads, cfg.ff_mult * d) for _ in range(cfg.context_layers)
        )
        self.encoder_norm = nn.LayerNorm(d) if cfg.context_layers else nn.Identity()
        self.action_in = nn.Linear(C.ACTION_DIM, d)
        self.action_time_mlp = nn.Sequential(nn.Linear(2 * d, d), nn.SiLU(), nn.Linear(d, d))
        self.action_pos = nn.Parameter(torch.randn(C.CHUNK_LEN, d) * 0.02)
        self.layers = nn.ModuleList(
            ExpertLayer(d, cfg.expert_heads, cfg.ff_mult * d) for _ in range(cfg.expert_layers)
        )
        self.out_norm = nn.LayerNorm(d)
        self.action_out = nn.Linear(d, C.ACTION_DIM)

    def context(
        self,
        vision: torch.Tensor,
        lang: torch.Tensor,
        lang_mask: torch.Tensor,
        state: torch.Tensor,
    ) -> Context:
        """The encoded conditioning of a batch.

        ``vision`` (B, 2, T, 1280), ``lang`` (B, L, 384) with ``lang_mask`` (B, L) True at
        real tokens, ``state`` (B, 8) normalised z_t.
        """
        b = state.shape[0]
        vis = self.vision_proj(vision) + self.vision_embed  # (B, 2, T, d)
        vis = vis.reshape(b, -1, self.d_model)
        if self.keypoints is not None:
            kp = self.keypoints(vision, masked_mean(lang, lang_mask))
            vis = torch.cat([vis, kp], dim=1)
        if self.pool_language:
            lang = masked_mean(lang, lang_mask).unsqueeze(1)
            lang_mask = lang_mask.any(1, keepdim=True)
        txt = self.lang_proj(lang) + self.lang_embed
        st = self.state_proj(state).unsqueeze(1)
        tokens = self.context_norm(torch.cat([vis, txt, st], dim=1))
        ones = torch.ones(b, 1, dtype=torch.bool, device=state.device)
        keep = torch.cat([ones.expand(b, vis.shape[1]), lang_mask.bool(), ones], dim=1)
        mask = keep[:, None, None, :]
        for layer in self.encoder:
            tokens = layer(tokens, mask)
        tokens = self.encoder_norm(tokens)
        return Context([layer.memory(tokens) for layer in self.layers], mask)

    def velocity(self, x: torch.Tensor, t: torch.Tensor, ctx: Context) -> torch.Tensor:
        """v(x_t, t) (B, 10, 8) for noisy chunks x (B, 10, 8) at flow times t (B,)."""
        a = self.action_in(x)
        te = time_embedding(t, self.d_model).to(a.dtype).unsqueeze(1).expand_as(a)
        h = self.action_time_mlp(torch.cat([a, te], dim=-1)) + self.action_pos
        for layer, kv in zip(self.layers, ctx.kv, strict=True):
            h = layer(h, kv, ctx.mask)
        return self.action_out(self.out_norm(h))
