"""The ``pi05`` chunk policy: LeRobot's PI05Policy with the paper's LoRA (paper, Sec. IV).

:class:`PI05ChunkPolicy` wraps ``lerobot.policies.pi05.PI05Policy`` (lerobot 0.6.x)
behind :class:`pipeline.policy.base.ChunkPolicy`:

* inputs: our two cameras become PI05's two image features (resized with padding
  to ``resolution`` and mapped to [-1, 1] by PI05 itself); the normalised 8-D state
  enters, as in pi0.5, only as 256-bin text tokens in the prompt built by LeRobot's
  ``Pi05PrepareStateTokenizerProcessorStep`` ("Task: ..., State: ...;\\nAction: ").
* targets: ``TARGET_CHUNK`` (B, 10, 8) is PI05's ``action`` target, zero-padded to
  ``max_action_dim`` (32) like LeRobot's ``prepare_action``; ``TARGET_CHUNK_PAD`` is
  its ``action_is_pad``.  LeRobot's ``PI05Policy.forward`` ignores ``action_is_pad``,
  so :meth:`forward` calls the same pieces (``PI05Pytorch.forward``) and masks the
  per-element flow-matching loss itself; padded dims 8..31 never carry loss.
* randomness: PI05 draws its noise from the global RNG; here the (B, 10, 32) noise
  (and, in training, the Beta times) come from the ``generator`` argument and are
  passed in (``sample_actions(noise=...)``), so one seed gives one chunk.  Without a
  generator they come from the global torch RNG, which is what the training loop
  (``pipeline/train/loop.py``) seeds per process and stores in its checkpoints, so a
  resumed or multi-GPU run stays reproducible; the policy keeps no RNG of its own.
* :meth:`sample_chunk_with_prefix`: real-time chunking (Black et al., NeurIPS 2025),
  a guided Euler loop over PI05's own ``denoise_step`` with the exact vector-Jacobian
  product of the one-step estimate (see :func:`rtc_guided_velocity`).
* tokenizer: a real run loads Google's PaliGemma tokenizer
  (``google/paligemma-3b-pt-224``, a gated hub download, cached with the checkpoint);
  the tiny offline configuration uses a local byte-level tokenizer (:func:`byte_tokenizer`).

Saved form (``save_pretrained``): ``config.json`` = ``{"policy_type": "pi05",
"version": 1, "config": Pi05ChunkConfig}``, ``model.safetensors`` = only the
trainable tensors (LoRA A/B plus the extras the config trains).  The base is not
saved: it is rebuilt from ``config.pretrained`` (which must be reachable) or, for a
tiny random base, from ``config.seed``.

Running the ``paper`` preset on a GPU: see ``docs/pi05.md`` (``dvc exp run -S
preset=paper`` on a CUDA machine with ``lerobot/pi05_base`` cached; bf16; batch 32
for 30,000 steps; gradient checkpointing on an 80 GB card; multi-GPU via accelerate).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import threading
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from pipeline import constants as C
from pipeline.infra.atomic import write_json
from pipeline.infra.tensorfile import write_safetensors
from pipeline.policy.base import CONFIG_FILE, WEIGHTS_FILE, ChunkPolicy
from pipeline.policy.pi05.configuration_pi05 import PI05_BASE, Pi05ChunkConfig, TinyDims
from pipeline.policy.pi05.lora import apply_lora, lora_config
from pipeline.policy.processor import ChunkProcessor

_VERSION = 1
_BUILD_LOCK = threading.Lock()
_UNUSED_BASE_KEYS = ("lm_head.weight",)  # PI05 never calls its LM heads (tied to embeddings)


# --- building the LeRobot model --------------------------------------------------------
@contextlib.contextmanager
def _tiny_pi05(tiny: TinyDims):
    """Make PI05Policy's constructor build ``tiny`` dims (it only knows gemma_2b / gemma_300m).

    Patches, for the duration of the construction only, the three names PI05's
    ``PaliGemmaWithExpertModel`` resolves in its module: the Gemma width table and
    the two HF model classes (to shrink SigLIP, its projector and the vocabularies
    after PI05 has written its hard-coded 2B values into the configs).
    """
    from lerobot.policies.pi05 import modeling_pi05 as m  # lazy: lerobot, only on this path

    orig_pg, orig_ex = m.PaliGemmaForConditionalGenerationWithPiGemma, m.PiGemmaForCausalLM

    def gemma_config(variant):
        lm = variant == "gemma_2b"
        return m.GemmaConfig(
            width=tiny.lm_width if lm else tiny.expert_width,
            depth=tiny.depth,
            mlp_dim=tiny.lm_mlp if lm else tiny.expert_mlp,
            num_heads=8,
            num_kv_heads=1,
            head_dim=tiny.head_dim,
        )

    def paligemma(config):
        v, t = config.vision_config, config.text_config
        v.hidden_size, v.intermediate_size = tiny.vision_width, tiny.vision_mlp
        v.num_hidden_layers, v.num_attention_heads = tiny.vision_layers, tiny.vision_heads
        v.patch_size, v.projection_dim = tiny.patch_size, t.hidden_size
        t.vocab_size = config.vocab_size = tiny.vocab_size
        config.projection_dim = config.hidden_size = t.hidden_size
        return orig_pg(config=config)

    def expert(config):
        config.vocab_size = tiny.vocab_size
        return orig_ex(config=config)

    with _BUILD_LOCK, contextlib.ExitStack() as stack:
        for name, fn in (
            ("get_gemma_config", gemma_config),
            ("PaliGemmaForConditionalGenerationWithPiGemma", paligemma),
            ("PiGemmaForCausalLM", expert),
        ):
            stack.enter_context(_patch(m, name, fn))
        yield


@contextlib.contextmanager
def _patch(module, name, value):
    old = getattr(module, name)
    setattr(module, name, value)
    try:
        yield
    finally:
        setattr(module, name, old)


def pi05_lerobot_config(cfg: Pi05ChunkConfig):
    """The ``PI05Config`` for our features: two cameras, 8-D state, (10, 8) action."""
    from lerobot.configs import (  # lazy: lerobot, only on this path
        FeatureType,
        PolicyFeature,
    )
    from lerobot.policies.pi05.configuration_pi05 import PI05Config

    img = PolicyFeature(type=FeatureType.VISUAL, shape=(3, cfg.resolution, cfg.resolution))
    return PI05Config(
        chunk_size=cfg.chunk_size,
        n_action_steps=cfg.n_action_steps,
        max_state_dim=cfg.max_state_dim,
        max_action_dim=cfg.max_action_dim,
        num_inference_steps=cfg.num_inference_steps,
        image_resolution=(cfg.resolution, cfg.resolution),
        tokenizer_max_length=cfg.tokenizer_max_length,
        dtype=cfg.dtype,
        device="cpu",  # built (and loaded) on the CPU, moved afterwards
        freeze_vision_encoder=not cfg.train_vision_tower,
        gradient_checkpointing=cfg.gradient_checkpointing,
        input_features={
            C.OBS_IMAGE_BASE: img,
            C.OBS_IMAGE_WRIST: img,
            C.OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(cfg.state_dim,)),
        },
        output_features={C.ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(cfg.action_dim,))},
    )


def resolve_base_weights(pretrained: str) -> Path:
    """``model.safetensors`` of a local checkpoint directory or a (cached or reachable) hub id."""
    local = Path(pretrained).expanduser()
    if local.is_dir():
        path = local / WEIGHTS_FILE
        if not path.is_file():
            raise FileNotFoundError(f"pretrained base {pretrained!r}: no {WEIGHTS_FILE} in {local}")
        return path
    try:
        from huggingface_hub import hf_hub_download  # lazy: huggingface_hub, only on this path

        return Path(hf_hub_download(repo_id=pretrained, filename=WEIGHTS_FILE))
    except Exception as e:  # offline, gated, unknown id, no network: all the same to the user
        raise FileNotFoundError(
            f"pretrained base {pretrained!r} is not reachable here ({type(e).__name__}: {e}). "
            f"Download it first (huggingface-cli download {pretrained}) or point "
            "config.pretrained at a local checkpoint directory holding model.safetensors."
        ) from None


def _load_base(policy, path: Path) -> None:
    """LeRobot's key fix-ups, then a load that fails on anything but the unused LM heads."""
    state = _read_safetensors(path)
    fixed = policy._fix_pytorch_state_dict_keys(state, policy.config)
    fixed = {k if k.startswith("model.") else f"model.{k}": v for k, v in fixed.items()}
    missing, unexpected = policy.load_state_dict(fixed, strict=False)
    missing = [k for k in missing if not k.endswith(_UNUSED_BASE_KEYS)]
    if missing or unexpected:
        raise ValueError(
            f"{path}: not a pi05 checkpoint for these dims: {len(missing)} missing "
            f"(e.g. {missing[:3]}), {len(unexpected)} unexpected (e.g. {unexpected[:3]})"
        )


def byte_tokenizer():
    """A byte-level tokenizer (4 specials + 256 bytes) shaped like PaliGemma's: pad 0, eos 1,
    bos 2 prepended.  Built locally, so the tiny configuration needs no hub download."""
    from tokenizers import (  # lazy: only the tiny test tokenizer
        Tokenizer,
        decoders,
        models,
        pre_tokenizers,
        processors,
    )
    from transformers import PreTrainedTokenizerFast

    specials = ["<pad>", "<eos>", "<bos>", "<unk>"]
    vocab = {s: i for i, s in enumerate(specials)}
    for ch in sorted(pre_tokenizers.ByteLevel.alphabet()):
        vocab[ch] = len(vocab)
    tok = Tokenizer(models.BPE(vocab=vocab, merges=[], unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False)
    tok.decoder = decoders.ByteLevel()
    tok.post_processor = processors.TemplateProcessing(
        single="<bos> $A", special_tokens=[("<bos>", vocab["<bos>"])]
    )
    return PreTrainedTokenizerFast(
        tokenizer_object=tok,
        pad_token="<pad>",
        eos_token="<eos>",
        bos_token="<bos>",
        unk_token="<unk>",
    )


def load_tokenizer(cfg: Pi05ChunkConfig):
    """The prompt tokenizer: byte-level for tiny configs, else PaliGemma's (must be cached)."""
    name = cfg.tokenizer_name
    if name is None:
        tok = byte_tokenizer()
        if len(tok) > cfg.tiny.vocab_size:
            raise ValueError(f"tiny.vocab_size {cfg.tiny.vocab_size} < tokenizer size {len(tok)}")
        return tok
    try:
        from transformers import AutoTokenizer  # lazy: transformers, only on this path

        return AutoTokenizer.from_pretrained(name)
    except Exception as e:
        raise FileNotFoundError(
            f"tokenizer {name!r} is not reachable here ({type(e).__name__}: {e}); it is a gated "
            f"hub download: accept its licence and run huggingface-cli download {name}"
        ) from None


def _read_safetensors(path: Path) -> dict[str, torch.Tensor]:
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise ValueError(f"{path}: unreadable or corrupted safetensors ({e})") from None


# --- real-time chunking --------------------------------------------------------------------
def rtc_prefix_weights(prefix_len: int, soft_len: int, total: int = C.CHUNK_LEN) -> torch.Tensor:
    """Black et al.'s guidance weights: 1 on the committed prefix, exponential decay over
    ``soft_len`` entries (``c * (e^c - 1) / (e - 1)`` with ``c = (end - i) / (end - d + 1)``),
    0 after.  Equals LeRobot's ``RTCProcessor.get_prefix_weights`` with the EXP schedule."""
    if not (0 <= prefix_len <= total and soft_len >= 0):
        raise ValueError(f"need 0 <= prefix_len <= {total} and soft_len >= 0")
    w = torch.zeros(total)
    w[:prefix_len] = 1.0
    end = min(prefix_len + soft_len, total)
    for i in range(prefix_len, end):
        c = (end - i) / (end - prefix_len + 1)
        w[i] = c * math.expm1(c) / (math.e - 1.0)
    return w


def rtc_guidance_weight(time: float, max_guidance: float) -> float:
    """``min(beta, (1 - tau) / (tau * r_tau^2))`` with ``tau = 1 - time`` (PI05's time runs
    from 1 = noise to 0 = data) and ``r_tau^2 = (1 - tau)^2 / (tau^2 + (1 - tau)^2)``."""
    tau = 1.0 - time
    if tau <= 0.0 or tau >= 1.0:  # the closed form diverges at both ends: clip
        return float(max_guidance)
    inv_r2 = (tau**2 + (1.0 - tau) ** 2) / (1.0 - tau) ** 2
    return float(min(max_guidance, (1.0 - tau) / tau * inv_r2))


def rtc_guided_velocity(velocity, x_t, time: float, target, weights, max_guidance: float):
    """One guided velocity: ``v - w(t) * J^T ((Y - A_hat) * W)`` with ``A_hat = x_t - t * v``.

    ``J = dA_hat / dx_t`` goes through the whole velocity network: ``x_t`` requires grad
    *before* ``velocity`` runs (LeRobot 0.6.1's ``RTCProcessor`` calls the denoiser before
    ``requires_grad_``, which reduces its vector-Jacobian product to ``J = I``).
    """
    x = x_t.detach().requires_grad_(True)
    with torch.enable_grad():
        v = velocity(x)
        a_hat = x - time * v
        err = ((target - a_hat) * weights).detach()
        (vjp,) = torch.autograd.grad(a_hat, x, grad_outputs=err)
    return (v - rtc_guidance_weight(time, max_guidance) * vjp).detach()


# --- the policy ------------------------------------------------------------------------
class PI05ChunkPolicy(ChunkPolicy):
    """pi0.5 + rank-16/32 LoRA as a :class:`ChunkPolicy` (module doc)."""

    policy_type = "pi05"

    def __init__(self, config: Pi05ChunkConfig):
        super().__init__()
        # lazy: lerobot, only on this path
        from lerobot.policies.pi05.modeling_pi05 import PI05Policy

        self.config = config
        base_path = None if config.pretrained is None else resolve_base_weights(config.pretrained)
        self.tokenizer = load_tokenizer(config)
        lr_cfg = pi05_lerobot_config(config)
        with torch.random.fork_rng(devices=[]):  # init randomness from the seed, no leak
            torch.manual_seed(config.seed)
            build = contextlib.nullcontext() if config.tiny is None else _tiny_pi05(config.tiny)
            with build:
                inner = PI05Policy(lr_cfg)
            if base_path is not None:
                _load_base(inner, base_path)
            cfg = lora_config(
                config.lora_rank_language,
                config.lora_rank_action_expert,
                config.lora_alpha,
                config.lora_dropout,
            )
            self.model = apply_lora(
                inner,
                cfg,
                train_projections=config.train_projections,
                train_vision_tower=config.train_vision_tower,
            )
        self.model.to(config.device)

    @classmethod
    def from_config(cls, config: dict, processor: ChunkProcessor | None = None) -> PI05ChunkPolicy:
        """A fresh policy for ``registry.make_policy`` from a (partial) config mapping.

        The Hydra ``policy`` group gives ``name`` and the two LoRA ranks; any other
        :class:`Pi05ChunkConfig` field may be set, the rest keeps its default.  Without
        ``tiny`` dims the base defaults to ``lerobot/pi05_base``; ``image_size`` comes from
        the processor (the dataset's cameras), and a set one must agree with it.
        """
        data = dict(config)
        name = data.pop("name", cls.policy_type)
        if name != cls.policy_type:
            raise ValueError(f"config name {name!r} is not {cls.policy_type!r}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(Pi05ChunkConfig)})
        if unknown:
            raise ValueError(f"unknown pi05 config keys {unknown}")
        if isinstance(data.get("tiny"), dict):
            try:
                data["tiny"] = TinyDims(**data["tiny"])
            except TypeError as e:
                raise ValueError(f"tiny: {e}") from None
        if data.get("tiny") is None and data.get("pretrained") is None:
            data["pretrained"] = PI05_BASE
        if processor is not None:
            size = tuple(processor.image_size)
            if data.get("image_size") is not None and tuple(data["image_size"]) != size:
                raise ValueError(
                    f"config image_size {tuple(data['image_size'])} != the processor's {size}"
                )
            data["image_size"] = size
        return cls(Pi05ChunkConfig(**data))

    # -- plumbing ----------------------------------------------------------------------
    @property
    def inner(self):
        """The LeRobot ``PI05Policy`` (its LoRA layers injected in place)."""
        return self.model.base_model.model

    @property
    def device(self) -> torch.device:
        return next(self.inner.parameters()).device

    def _inputs(self, batch: dict):
        """Images, image masks, prompt tokens and masks in PI05's form."""
        from lerobot.lerobot_types import TransitionKey  # lazy: lerobot, only on this path
        from lerobot.policies.pi05.processor_pi05 import Pi05PrepareStateTokenizerProcessorStep

        dev = self.device
        state = batch[C.OBS_STATE].detach().float().cpu()
        tasks = batch["task"]
        tasks = [tasks] if isinstance(tasks, str) else list(tasks)
        if len(tasks) != state.shape[0]:
            raise ValueError(f"{len(tasks)} instructions for a batch of {state.shape[0]}")
        step = Pi05PrepareStateTokenizerProcessorStep(max_state_dim=self.config.max_state_dim)
        out = step(
            {
                TransitionKey.OBSERVATION: {C.OBS_STATE: state},
                TransitionKey.COMPLEMENTARY_DATA: {"task": tasks},
            }
        )
        prompts = out[TransitionKey.COMPLEMENTARY_DATA]["task"]
        # LeRobot's TokenizerProcessorStep pads right to max_length and truncates silently;
        # here a prompt that does not fit is an error (truncation would cut "Action: ").
        ids = self.tokenizer(prompts)["input_ids"]
        n = self.config.tokenizer_max_length
        if max(map(len, ids)) > n:
            raise ValueError(f"a prompt has {max(map(len, ids))} tokens > tokenizer_max_length={n}")
        tokens = torch.full((len(ids), n), self.tokenizer.pad_token_id, dtype=torch.long)
        masks = torch.zeros((len(ids), n), dtype=torch.bool)
        for i, row in enumerate(ids):
            tokens[i, : len(row)] = torch.tensor(row, dtype=torch.long)
            masks[i, : len(row)] = True
        images, img_masks = self.inner._preprocess_images(
            {k: batch[k].to(dev) for k in (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST)}
        )
        return images, img_masks, tokens.to(dev), masks.to(dev)

    def _noise(self, bsize: int, generator: torch.Generator | None) -> torch.Tensor:
        """(B, 10, max_action_dim) standard-normal noise from ``generator`` (module doc)."""
        shape = (bsize, self.config.chunk_size, self.config.max_action_dim)
        if generator is None:
            return torch.randn(shape, device=self.device)
        return torch.randn(shape, generator=generator, device=generator.device).to(self.device)

    def _time(self, bsize: int, generator: torch.Generator | None) -> torch.Tensor:
        """PI05's Beta(1.5, 1) * 0.999 + 0.001 times; seeded from ``generator`` when given."""
        if generator is None:
            return self.inner.model.sample_time(bsize, self.device)
        g = generator
        seed = int(torch.randint(0, 2**62, (1,), generator=g, device=g.device))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return self.inner.model.sample_time(bsize, "cpu").to(self.device)

    @contextlib.contextmanager
    def _eval(self):
        was = self.training
        self.eval()
        try:
            yield
        finally:
            self.train(was)

    # -- ChunkPolicy ---------------------------------------------------------------------
    def forward(self, batch: dict, *, generator: torch.Generator | None = None):
        """Masked flow-matching loss: mean over real (unpadded) entries and the 8 real dims."""
        # lazy: lerobot, only on this path
        from lerobot.policies.common.vla_utils import pad_vector

        images, img_masks, tokens, masks = self._inputs(batch)
        target = batch[C.TARGET_CHUNK].to(self.device, torch.float32)
        bsize, k = target.shape[0], self.config.action_dim
        actions = pad_vector(target, self.config.max_action_dim)
        losses = self.inner.model.forward(
            images,
            img_masks,
            tokens,
            masks,
            actions,
            self._noise(bsize, generator),
            self._time(bsize, generator),
        )[:, :, :k]
        pad = batch.get(C.TARGET_CHUNK_PAD)
        valid = torch.ones(losses.shape[:2], dtype=torch.bool, device=self.device)
        if pad is not None:
            valid = ~pad.to(self.device, torch.bool)
        n = valid.sum() * k
        loss = (losses * valid[..., None]).sum() / n.clamp_min(1)
        return loss, {"loss": float(loss.detach()), "valid_fraction": float(valid.float().mean())}

    @torch.no_grad()
    def sample_chunk(self, batch, *, generator=None, num_steps=None) -> torch.Tensor:
        with self._eval():
            images, img_masks, tokens, masks = self._inputs(batch)
            noise = self._noise(tokens.shape[0], generator)
            x = self.inner.model.sample_actions(
                images, img_masks, tokens, masks, noise=noise, num_steps=num_steps
            )
        return x[:, :, : self.config.action_dim].float()

    @torch.no_grad()
    def sample_chunk_with_prefix(
        self,
        batch,
        prefix,
        prefix_len,
        *,
        generator=None,
        num_steps=None,
        soft_len=None,
        max_guidance=5.0,
    ) -> torch.Tensor:
        """RTC guided inpainting of ``prefix[:, :prefix_len]`` (base doc).

        ``soft_len=None`` decays over the whole rest of the chunk (LeRobot's default
        ``execution_horizon = chunk_size``).  Guidance acts on the 8 real action dims
        only; the noise is the one :meth:`sample_chunk` draws for the same generator,
        so ``max_guidance=0`` reproduces :meth:`sample_chunk` exactly.
        """
        from lerobot.policies.common.vla_utils import (  # lazy: lerobot, only on this path
            make_att_2d_masks,
            pad_vector,
            prepare_attention_masks_4d,
        )

        h, k = self.config.chunk_size, self.config.action_dim
        if tuple(prefix.shape[1:]) != (h, k):
            raise ValueError(f"prefix must be (B, {h}, {k}), got {tuple(prefix.shape)}")
        if not max_guidance >= 0:
            raise ValueError(f"max_guidance must be >= 0, got {max_guidance}")
        soft_len = h - prefix_len if soft_len is None else soft_len
        weights = rtc_prefix_weights(prefix_len, soft_len, h).to(self.device)[None, :, None]
        weights = weights * (torch.arange(self.config.max_action_dim, device=self.device) < k)
        target = pad_vector(prefix.to(self.device, torch.float32), self.config.max_action_dim)
        steps = num_steps or self.config.num_inference_steps
        m = self.inner.model
        with self._eval():
            images, img_masks, tokens, masks = self._inputs(batch)
            x = self._noise(tokens.shape[0], generator)
            if prefix.shape[0] != x.shape[0]:
                raise ValueError(f"prefix batch {prefix.shape[0]} != batch {x.shape[0]}")
            # the prefix (images + prompt) KV cache, exactly as PI05Pytorch.sample_actions
            embs, pad_masks, att_masks = m.embed_prefix(images, img_masks, tokens, masks)
            att_4d = prepare_attention_masks_4d(make_att_2d_masks(pad_masks, att_masks))
            m.paligemma_with_expert.paligemma.model.language_model.config._attn_implementation = (
                "eager"
            )
            _, cache = m.paligemma_with_expert.forward(
                attention_mask=att_4d,
                position_ids=torch.cumsum(pad_masks, dim=1) - 1,
                past_key_values=None,
                inputs_embeds=[embs, None],
                use_cache=True,
            )
            dt = -1.0 / steps
            for step in range(steps):
                t = 1.0 + step * dt
                tt = torch.full((x.shape[0],), t, dtype=torch.float32, device=self.device)

                def velocity(x_in, tt=tt):
                    return m.denoise_step(pad_masks, cache, x_in, tt)

                v = rtc_guided_velocity(velocity, x, t, target, weights, max_guidance)
                x = x + dt * v
        return x[:, :, :k].float()

    # -- persistence ---------------------------------------------------------------------
    def trainable_state(self) -> dict[str, torch.Tensor]:
        """The tensors a checkpoint holds: every trainable parameter, by its PI05Policy name."""
        return {n: p for n, p in self.inner.named_parameters() if p.requires_grad}

    def save_pretrained(self, directory: Path) -> None:
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors = {n: p.detach().cpu().contiguous() for n, p in self.trainable_state().items()}
        meta = {"policy_type": self.policy_type, "version": str(_VERSION)}
        write_safetensors(directory / WEIGHTS_FILE, save_file, tensors, meta)
        write_json(
            directory / CONFIG_FILE,
            {"policy_type": self.policy_type, "version": _VERSION, "config": self.config.to_dict()},
        )

    @classmethod
    def from_pretrained(cls, directory: Path, *, device: str = "cpu") -> PI05ChunkPolicy:
        directory = Path(directory)
        cfg_path, w_path = directory / CONFIG_FILE, directory / WEIGHTS_FILE
        for p in (cfg_path, w_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p} not found: not a saved pi05 policy folder")
        try:
            data = json.loads(cfg_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{cfg_path}: not valid JSON ({e})") from None
        if not isinstance(data, dict) or data.get("policy_type") != cls.policy_type:
            got = data.get("policy_type") if isinstance(data, dict) else None
            raise ValueError(f"{cfg_path}: policy_type {got!r} is not {cls.policy_type!r}")
        if data.get("version") != _VERSION:
            raise ValueError(f"{cfg_path}: version {data.get('version')!r} != {_VERSION}")
        config = Pi05ChunkConfig.from_dict(data.get("config"), where=str(cfg_path))
        tensors = _read_safetensors(w_path)  # before the (possibly large) base is built
        policy = cls(dataclasses.replace(config, device=device))
        policy.load_trainable(tensors, where=str(w_path))
        return policy

    def load_trainable(self, tensors: dict[str, torch.Tensor], where: str = WEIGHTS_FILE) -> None:
        """Copy saved trainable tensors in; any missing, extra or misshapen tensor is an error."""
        params = self.trainable_state()
        missing, extra = sorted(set(params) - set(tensors)), sorted(set(tensors) - set(params))
        if missing or extra:
            raise ValueError(
                f"{where}: {len(missing)} missing tensors (e.g. {missing[:3]}), "
                f"{len(extra)} unexpected (e.g. {extra[:3]}): saved with another config?"
            )
        bad = [
            (n, tuple(t.shape), tuple(params[n].shape))
            for n, t in tensors.items()
            if t.shape != params[n].shape
        ]
        if bad:
            raise ValueError(f"{where}: shape mismatch (name, saved, expected) {bad[:3]}")
        with torch.no_grad():
            for n, t in tensors.items():
                params[n].copy_(t.to(params[n].dtype))
