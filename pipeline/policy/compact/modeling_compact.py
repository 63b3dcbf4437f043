"""The ``compact`` policy: MiniLM + LoRA, EfficientNet-Lite0, a flow-matching action expert.

A CPU-sized :class:`~pipeline.policy.base.ChunkPolicy` with the paper's interface (Sec. IV):
base + wrist images, z_t and the instruction -> a (10, 8) normalised chunk.  See
``configuration_compact`` for the architecture, ``backbones`` for the pretrained parts and
the feature cache, ``expert`` for the transformer, ``rtc`` for sampling.

**Flow matching** (pi0's convention, Black et al. 2024): x_tau = tau * noise + (1 - tau) *
actions, the expert predicts the velocity u = noise - actions, tau = time_min + (1 -
time_min) * Beta(1.5, 1) as pi0 (sampled through a numpy Generator seeded from the
torch one); the loss is the MSE over the non-padded chunk entries
(``TARGET_CHUNK_PAD``).  Padded entries are the held final state by construction of the
dataset; the policy replaces them by the last non-padded entry before noising, so their
stored values influence neither the loss nor (through self-attention) the other entries.
Sampling integrates from tau = 1 to 0 with ``flow_steps`` Euler steps.

**Randomness**: training noise and times come from ``self.train_generator``, sampling noise
from the ``generator`` argument or, if None, ``self.sample_generator`` (both torch
Generators seeded from ``config.seed``; save ``generator.get_state()`` to resume exactly).
A batch may also carry ``flow.noise`` (B, 10, 8) and ``flow.time`` (B,) to fix them.  Initial
weights are drawn under ``torch.random.fork_rng`` seeded with ``config.seed``, so the same
seed gives the same model and the caller's global RNG is untouched.

**Checkpoints**: ``config.json`` (``policy_type``, every config key, the backbone wheels and
versions) and ``model.safetensors`` with only the trainable tensors (LoRA adapters,
projections, the expert; also the vision network if it is trained).  Loading checks
all of it and raises ValueError naming the difference; nothing is loaded partially.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from pipeline import constants as C
from pipeline.infra.atomic import write_json
from pipeline.infra.tensorfile import write_safetensors
from pipeline.policy.base import CONFIG_FILE, WEIGHTS_FILE, ChunkPolicy
from pipeline.policy.compact import rtc
from pipeline.policy.compact.backbones import (
    FEATURES_VISION,
    LanguageBackbone,
    VisionBackbone,
    backbone_identity,
    vision_fingerprint,
)
from pipeline.policy.compact.checkpoint import read_config, read_weights
from pipeline.policy.compact.configuration_compact import CompactConfig
from pipeline.policy.compact.expert import ActionExpert, Context
from pipeline.policy.processor import ChunkProcessor

FLOW_NOISE = "flow.noise"  # optional (B, 10, 8) training noise
FLOW_TIME = "flow.time"  # optional (B,) training flow times in (0, 1]
_LANG_CACHE_SIZE = 4096  # instructions kept (the default preset has 438 distinct ones)
_LANG_CACHE_BYTES = 64 * 2**20  # and at most this much of them (texts and features)
VELOCITY_DIMS = slice(3, 6)  # v^B in z_t = [theta_1..3, v^B, roll, pitch]


def hold_padded(target: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
    """``target`` (B, K, D) with each padded entry replaced by the last non-padded one before
    it (zeros if none): the held final state, independent of the stored padded values."""
    k = torch.arange(target.shape[1], device=target.device).expand(pad.shape)
    last = torch.where(pad, torch.full_like(k, -1), k).cummax(dim=1).values  # (B, K)
    held = target.gather(1, last.clamp(min=0).unsqueeze(-1).expand_as(target))
    return torch.where((last >= 0).unsqueeze(-1), held, torch.zeros_like(held))


class TextCache(OrderedDict):
    """text -> token features, least recently used first, that counts the bytes it holds
    (each text's UTF-8 and its features), so it can be bounded by size as well as count."""

    def __init__(self) -> None:
        super().__init__()
        self.nbytes = 0

    @staticmethod
    def _size(text: str, feats: torch.Tensor) -> int:
        return len(text.encode()) + feats.numel() * feats.element_size()

    def __setitem__(self, text: str, feats: torch.Tensor) -> None:
        if text in self:
            self.nbytes -= self._size(text, self[text])
        super().__setitem__(text, feats)
        self.nbytes += self._size(text, feats)

    def __delitem__(self, text: str) -> None:
        self.nbytes -= self._size(text, self[text])
        super().__delitem__(text)

    def popitem(self, last: bool = True) -> tuple[str, torch.Tensor]:
        text, feats = super().popitem(last=last)
        self.nbytes -= self._size(text, feats)
        return text, feats

    def clear(self) -> None:
        super().clear()
        self.nbytes = 0

    def over(self, max_items: int, max_bytes: int) -> bool:
        return len(self) > max_items or self.nbytes > max_bytes


class CompactPolicy(ChunkPolicy):
    """The ``compact`` policy (module doc)."""

    policy_type = "compact"

    def __init__(self, config: CompactConfig | None = None):
        super().__init__()
        self.config = cfg = config or CompactConfig()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            self.vision = VisionBackbone(
                cfg.image_size, cfg.vision_grid, frozen=cfg.freeze_vision, layer=cfg.vision_layer
            )
            self.language = LanguageBackbone(
                rank=cfg.lora_rank,
                alpha=cfg.lora_alpha,
                dropout=cfg.lora_dropout,
                max_len=cfg.text_max_len,
            )
            self.expert = ActionExpert(cfg)
        # The trainable set is fixed here, from the config, not by whoever flips requires_grad.
        self._trainable = [n for n, p in self.named_parameters() if p.requires_grad]
        self.train_generator = torch.Generator().manual_seed(cfg.seed)
        self.sample_generator = torch.Generator().manual_seed(cfg.seed + 1)
        self._lang_cache = TextCache()
        self._lang_cache_tag: tuple = ()

    @classmethod
    def from_config(cls, config: dict, processor: ChunkProcessor | None = None) -> CompactPolicy:
        """A fresh policy (``registry.make_policy``): unset ``image_size`` comes from the
        processor, a set one must agree with it."""
        data = dict(config)
        if processor is not None:
            size = tuple(processor.image_size)
            if "image_size" in data and tuple(data["image_size"]) != size:
                raise ValueError(
                    f"config image_size {tuple(data['image_size'])} != the "
                    f"processor's {size} (the dataset's)"
                )
            data["image_size"] = size
        return cls(CompactConfig.from_dict(data))

    # -- bookkeeping ----------------------------------------------------------------------
    @property
    def device(self) -> torch.device:
        return self.expert.action_out.weight.device

    @property
    def vision_fingerprint(self) -> str:
        """Identity of the frozen features (for :class:`FeatureCache`)."""
        cfg = self.config
        return vision_fingerprint(cfg.image_size, cfg.vision_grid, cfg.vision_layer)

    def trainable_parameters(self) -> list[torch.nn.Parameter]:
        params = dict(self.named_parameters())
        return [params[n] for n in self._trainable]

    def train(self, mode: bool = True) -> CompactPolicy:
        self._lang_cache.clear()  # weights may change in training: drop cached text features
        return super().train(mode)

    # -- encoders ---------------------------------------------------------------------------
    def vision_features(self, batch: dict) -> torch.Tensor:
        """(B, 2, T, C) features of (base, wrist) images (B, 3, H, W) in [0, 1]."""
        base, wrist = batch[C.OBS_IMAGE_BASE], batch[C.OBS_IMAGE_WRIST]
        for key, img in ((C.OBS_IMAGE_BASE, base), (C.OBS_IMAGE_WRIST, wrist)):
            if (
                img.ndim != 4
                or img.shape[1] != 3
                or tuple(img.shape[-2:]) != self.config.image_size
            ):
                raise ValueError(
                    f"{key}: shape {tuple(img.shape)}, the policy expects "
                    f"(B, 3, {self.config.image_size[0]}, {self.config.image_size[1]})"
                )
        b = base.shape[0]
        images = torch.cat([base, wrist], 0).to(self.device)
        feats = self.vision(images)  # (2B, T, C)
        return feats.view(2, b, *feats.shape[1:]).transpose(0, 1)

    def _vision(self, batch: dict, b: int) -> torch.Tensor:
        if FEATURES_VISION not in batch:
            missing = [k for k in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST) if k not in batch]
            if missing:
                raise ValueError(f"batch has neither {missing} nor {FEATURES_VISION!r}")
            return self.vision_features(batch)
        if not self.config.freeze_vision:
            raise ValueError(
                f"batch has precomputed {FEATURES_VISION!r} but the vision "
                "backbone is trained (freeze_vision=False): pass the images"
            )
        feats = batch[FEATURES_VISION]
        want = (b, 2, self.config.vision_tokens_per_camera, self.config.vision_dim)
        if tuple(feats.shape) != want:
            raise ValueError(f"{FEATURES_VISION}: shape {tuple(feats.shape)}, expected {want}")
        return feats.to(self.device, torch.float32)

    def _language(self, texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, L, 384) token features + (B, L) mask; MiniLM runs once per distinct text, and in
        inference (eval mode, no grad), or always when MiniLM is frozen (``lora_rank`` 0),
        each text's features are cached until MiniLM's weights change (their tensor
        versions) or the mode is switched."""
        uniq = list(dict.fromkeys(texts))
        if self.language.trainable and (self.training or torch.is_grad_enabled()):
            feats, mask = self.language(uniq)
        else:
            # Any in-place change of MiniLM's weights (optimizer step, copy_) bumps a version.
            tag = (str(self.device), *(p._version for p in self.language.parameters()))
            if tag != self._lang_cache_tag:
                self._lang_cache.clear()
                self._lang_cache_tag = tag
            cache, got = self._lang_cache, {}
            for t in uniq:
                if t in cache:
                    cache.move_to_end(t)  # least recently used goes first
                    got[t] = cache[t]
            todo = [t for t in uniq if t not in got]
            if todo:
                with torch.no_grad():
                    f, m = self.language(todo)
                for i, t in enumerate(todo):
                    got[t] = cache[t] = f[i, m[i]].detach()
            while cache.over(_LANG_CACHE_SIZE, _LANG_CACHE_BYTES):
                cache.popitem(last=False)  # evicted after this batch has its rows
            rows = [got[t] for t in uniq]
            length = max(r.shape[0] for r in rows)
            feats = rows[0].new_zeros(len(rows), length, rows[0].shape[1])
            mask = torch.zeros(len(rows), length, dtype=torch.bool, device=feats.device)
            for i, r in enumerate(rows):
                feats[i, : r.shape[0]], mask[i, : r.shape[0]] = r, True
        index = torch.tensor([uniq.index(t) for t in texts], device=feats.device)
        return feats[index], mask[index]

    def _context(self, batch: dict) -> Context:
        state = batch[C.OBS_STATE]
        if state.ndim != 2 or state.shape[1] != C.STATE_DIM:
            raise ValueError(
                f"{C.OBS_STATE}: shape {tuple(state.shape)}, expected (B, {C.STATE_DIM})"
            )
        b = state.shape[0]
        task = batch["task"]
        texts = [task] if isinstance(task, str) else list(task)
        if len(texts) != b:
            raise ValueError(f"task: {len(texts)} instructions for a batch of {b}")
        lang, mask = self._language(texts)
        vision = self._vision(batch, b)
        state = self._drop_velocity(state.to(self.device, torch.float32))
        return self.expert.context(vision, lang, mask, state)

    def _drop_velocity(self, state: torch.Tensor) -> torch.Tensor:
        """``state`` (B, 8, normalised) with v^B hidden (``velocity_dropout``): always at
        1.0; otherwise in training only, per sample with that probability, drawn from
        ``train_generator`` (no draw at all when the probability is 0)."""
        p = self.config.velocity_dropout
        if p == 0.0 or (p < 1.0 and not self.training):
            return state
        if p == 1.0:
            hide = torch.ones(state.shape[0], dtype=torch.bool, device=state.device)
        else:
            draw = torch.rand(state.shape[0], generator=self.train_generator)
            hide = (draw < p).to(state.device)
        out = state.clone()
        out[hide, VELOCITY_DIMS] = 0.0
        return out

    # -- training ---------------------------------------------------------------------------
    def _flow_time(self, b: int) -> torch.Tensor:
        seed = int(torch.randint(0, 2**62, (1,), generator=self.train_generator))
        a, c = self.config.time_beta
        beta = np.random.default_rng(seed).beta(a, c, size=b)
        tau = self.config.time_min + (1.0 - self.config.time_min) * beta
        return torch.as_tensor(tau, dtype=torch.float32)

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """Flow-matching loss of one batch (module doc) and logged scalars."""
        target = batch[C.TARGET_CHUNK].to(self.device, torch.float32)
        b = target.shape[0]
        if tuple(target.shape[1:]) != (C.CHUNK_LEN, C.ACTION_DIM):
            raise ValueError(
                f"{C.TARGET_CHUNK}: shape {tuple(target.shape)}, "
                f"expected (B, {C.CHUNK_LEN}, {C.ACTION_DIM})"
            )
        pad = batch.get(C.TARGET_CHUNK_PAD)
        pad = torch.zeros(b, C.CHUNK_LEN, dtype=torch.bool) if pad is None else pad.bool()
        pad = pad.to(self.device)
        target = hold_padded(target, pad)
        noise = batch.get(FLOW_NOISE)
        if noise is None:
            noise = torch.randn(target.shape, generator=self.train_generator)
        tau = batch.get(FLOW_TIME)
        tau = self._flow_time(b) if tau is None else tau
        noise, tau = noise.to(self.device, torch.float32), tau.to(self.device, torch.float32)
        t3 = tau.view(b, 1, 1)
        x_t = t3 * noise + (1.0 - t3) * target
        v = self.expert.velocity(x_t, tau, self._context(batch))
        err = (v - (noise - target)).square().mean(-1)  # (B, K)
        valid = (~pad).float()
        loss = (err * valid).sum() / valid.sum().clamp(min=1.0)
        return loss, {"loss": float(loss.detach()), "valid_fraction": float(valid.mean())}

    # -- sampling -----------------------------------------------------------------------------
    def _noise(self, b: int, generator: torch.Generator | None) -> torch.Tensor:
        g = self.sample_generator if generator is None else generator
        shape = (b, C.CHUNK_LEN, C.ACTION_DIM)
        noise = torch.randn(shape, generator=g, device=g.device).to(self.device)
        scale = self.config.sample_noise_scale
        return noise if scale == 1.0 else noise * scale

    def _velocity_fn(self, ctx: Context) -> rtc.Velocity:
        def velocity(x: torch.Tensor, t: float) -> torch.Tensor:
            tt = torch.full((x.shape[0],), t, device=x.device, dtype=x.dtype)
            return self.expert.velocity(x, tt, ctx)

        return velocity

    @torch.no_grad()
    def sample_chunk(
        self, batch: dict, *, generator: torch.Generator | None = None, num_steps: int | None = None
    ) -> torch.Tensor:
        """(B, 10, 8) normalised chunks by Euler integration of the flow (``rtc.euler_sample``)."""
        ctx = self._context(batch)
        noise = self._noise(ctx.batch_size, generator)
        steps = self.config.flow_steps if num_steps is None else num_steps
        return rtc.euler_sample(self._velocity_fn(ctx), noise, steps)

    def sample_chunk_with_prefix(
        self,
        batch: dict,
        prefix: torch.Tensor,
        prefix_len: int,
        *,
        generator: torch.Generator | None = None,
        num_steps: int | None = None,
        soft_len: int | None = None,
        max_guidance: float = 5.0,
    ) -> torch.Tensor:
        """RTC-guided chunks (``rtc.guided_euler_sample``; Black et al., NeurIPS 2025).

        ``prefix`` (B, 10, 8, normalised) is aligned to the new chunk: entry k is what the
        previous chunk planned for this chunk's entry k (i.e. already shifted by the
        entries executed since its observation); only its first ``prefix_len +
        soft_len`` entries matter.  Guidance pulls the committed entries close to the
        prefix (the runtime still executes the committed actions themselves) and makes
        the rest continue them.  ``soft_len`` defaults to the rest of the chunk.  With
        ``prefix_len == 0`` nothing is committed and the soft region (which trails the
        prefix) is empty too: the result is exactly :meth:`sample_chunk`'s.
        """
        if not 0 <= prefix_len <= C.CHUNK_LEN:
            raise ValueError(f"prefix_len must be in [0, {C.CHUNK_LEN}], got {prefix_len}")
        if prefix_len == 0:
            return self.sample_chunk(batch, generator=generator, num_steps=num_steps)
        with torch.no_grad():
            ctx = self._context(batch)
        b = ctx.batch_size
        if tuple(prefix.shape) != (b, C.CHUNK_LEN, C.ACTION_DIM):
            raise ValueError(
                f"prefix: shape {tuple(prefix.shape)}, "
                f"expected ({b}, {C.CHUNK_LEN}, {C.ACTION_DIM})"
            )
        noise = self._noise(b, generator)
        steps = self.config.flow_steps if num_steps is None else num_steps
        soft = C.CHUNK_LEN - prefix_len if soft_len is None else soft_len
        weights = rtc.prefix_weights(prefix_len, soft)
        velocity = self._velocity_fn(ctx)
        return rtc.guided_euler_sample(velocity, noise, prefix, weights, steps, max_guidance)

    # -- persistence --------------------------------------------------------------------------
    def save_pretrained(self, directory: str | Path) -> None:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        params = dict(self.named_parameters())
        tensors = {n: params[n].detach().cpu().contiguous() for n in self._trainable}
        identity = backbone_identity()
        meta = {"policy_type": self.policy_type, "backbones": json.dumps(identity, sort_keys=True)}
        write_safetensors(directory / WEIGHTS_FILE, save_file, tensors, meta)
        config = {"policy_type": self.policy_type, "backbones": identity, **self.config.to_dict()}
        write_json(directory / CONFIG_FILE, config)

    @classmethod
    def from_pretrained(cls, directory: str | Path, *, device: str = "cpu") -> CompactPolicy:
        directory = Path(directory)
        policy = cls(read_config(directory, cls.policy_type))
        params = dict(policy.named_parameters())
        expected = {n: params[n] for n in policy._trainable}
        tensors = read_weights(directory / WEIGHTS_FILE, expected, cls.policy_type)
        with torch.no_grad():
            for name, tensor in tensors.items():
                params[name].copy_(tensor)
        return policy.to(device)
