"""Configuration of the ``pi05`` chunk policy (paper, Sec. IV): base, LoRA, shapes, runtime.

:class:`Pi05ChunkConfig` is what ``config.json`` of a saved policy holds (under
``"config"``, next to ``"policy_type": "pi05"``).  It says where the frozen base
comes from and how to rebuild the trainable part exactly:

* ``pretrained``: a local checkpoint directory or a hub id (``lerobot/pi05_base``)
  holding LeRobot's ``model.safetensors``; ``None`` builds a random base from
  ``seed``, which only makes sense with ``tiny`` dims (tests, smoke runs).
* ``tiny``: explicit small dimensions (:class:`TinyDims`) for the same LeRobot
  classes; ``None`` means the real PaliGemma 2B + Gemma 300M expert.
* LoRA ranks 16 (language model) / 32 (action expert), ``alpha=None`` = OpenPI's
  ``alpha == rank``; which extras train (projections yes, vision tower no).
* shapes: PaliGemma's 224x224 input (``resolution``; PI05 resizes other camera sizes
  with padding, as LeRobot does), ``chunk_size = n_action_steps = 10``, our 8-D state
  and action padded to LeRobot's ``max_state_dim = max_action_dim = 32``.
  ``image_size`` is the dataset's camera (H, W) recorded from the processor
  (``PI05ChunkPolicy.from_config``), which ``registry.load_policy`` checks.

``to_dict`` / ``from_dict`` round-trip through JSON; unknown or missing keys and
out-of-contract values are a ``ValueError``, never silently defaulted.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pipeline import constants as C

PALIGEMMA_TOKENIZER = "google/paligemma-3b-pt-224"  # what LeRobot's pi05 processor loads
PI05_BASE = "lerobot/pi05_base"
DTYPES = ("float32", "bfloat16")


@dataclass(frozen=True)
class TinyDims:
    """Small dimensions for a random PI05 of the same classes (tests only).

    LeRobot's joint attention hard-codes 8 query heads (``1 * 8 * head_dim``) and
    the two Gemmas must share depth, head count and head_dim; the vision
    projector maps to ``lm_width``.
    """

    lm_width: int = 64
    lm_mlp: int = 128
    expert_width: int = 32
    expert_mlp: int = 64
    depth: int = 2
    head_dim: int = 8
    vision_width: int = 32
    vision_mlp: int = 64
    vision_layers: int = 1
    vision_heads: int = 2
    patch_size: int = 16
    vocab_size: int = 260  # the byte-level tiny tokenizer: 4 specials + 256 bytes

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"TinyDims.{f.name} must be a positive int, got {v!r}")
        if self.vision_width % self.vision_heads:
            raise ValueError("TinyDims: vision_width must be a multiple of vision_heads")


@dataclass(frozen=True)
class Pi05ChunkConfig:
    """Everything needed to rebuild a ``pi05`` chunk policy (module doc)."""

    pretrained: str | None = None  # local dir or hub id with model.safetensors; None = random
    tiny: TinyDims | None = None  # None = real gemma_2b + gemma_300m
    tokenizer: str | None = None  # None: byte-level tiny one if tiny, else PALIGEMMA_TOKENIZER
    seed: int = 0  # the random base init (tiny) and the LoRA init
    # LoRA (paper: 16 on the PaliGemma language model, 32 on the action expert)
    lora_rank_language: int = 16
    lora_rank_action_expert: int = 32
    lora_alpha: float | None = None  # None = alpha == rank per group (OpenPI)
    lora_dropout: float = 0.0
    train_projections: bool = True  # action_in/out_proj, time_mlp_in/out (OpenPI trains them)
    train_vision_tower: bool = False  # OpenPI's LoRA recipe would train SigLIP too
    # shapes
    resolution: int = 224  # PaliGemma's square input (PI05 image_resolution)
    image_size: tuple[int, int] | None = None  # the dataset's camera (H, W); None = unknown
    chunk_size: int = C.CHUNK_LEN
    n_action_steps: int = C.CHUNK_LEN
    state_dim: int = C.STATE_DIM
    action_dim: int = C.ACTION_DIM
    max_state_dim: int = 32
    max_action_dim: int = 32
    tokenizer_max_length: int = 200
    # flow matching / runtime
    num_inference_steps: int = 10
    dtype: str = "float32"  # "bfloat16" for the paper preset on a GPU
    device: str = "cpu"
    gradient_checkpointing: bool = False

    def __post_init__(self):
        if self.chunk_size != C.CHUNK_LEN or self.n_action_steps != C.CHUNK_LEN:
            raise ValueError(
                f"chunk_size and n_action_steps must be CHUNK_LEN={C.CHUNK_LEN} (data contract), "
                f"got {self.chunk_size}, {self.n_action_steps}"
            )
        if self.state_dim != C.STATE_DIM or self.action_dim != C.ACTION_DIM:
            raise ValueError(
                f"state_dim/action_dim must be {C.STATE_DIM}/{C.ACTION_DIM}, "
                f"got {self.state_dim}/{self.action_dim}"
            )
        if self.max_state_dim < self.state_dim or self.max_action_dim < self.action_dim:
            raise ValueError("max_state_dim/max_action_dim must be >= state_dim/action_dim")
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {DTYPES}, got {self.dtype!r}")
        if self.pretrained is None and self.tiny is None:
            raise ValueError(
                "Pi05ChunkConfig: a random base needs tiny dims (a random 3B model is useless); "
                f"set pretrained to a checkpoint directory or hub id (e.g. {PI05_BASE!r})"
            )
        if self.pretrained is not None and self.tiny is not None:
            raise ValueError("Pi05ChunkConfig: pretrained and tiny are exclusive")
        if self.tiny is not None and self.resolution % self.tiny.patch_size:
            raise ValueError("resolution must be a multiple of tiny.patch_size")
        if self.image_size is not None:
            size = tuple(int(v) for v in self.image_size)
            if len(size) != 2 or min(size) < 1:
                raise ValueError(f"image_size must be (H, W), got {self.image_size!r}")
            object.__setattr__(self, "image_size", size)
        if self.num_inference_steps < 1 or self.tokenizer_max_length < 8:
            raise ValueError("num_inference_steps >= 1 and tokenizer_max_length >= 8 required")

    @classmethod
    def tiny_test(cls, **overrides) -> Pi05ChunkConfig:
        """The CPU test configuration: tiny dims, 64x64 images, short prompts, 4 flow steps."""
        base = dict(tiny=TinyDims(), resolution=64, tokenizer_max_length=160, num_inference_steps=4)
        base.update(overrides)
        return cls(**base)

    @property
    def tokenizer_name(self) -> str | None:
        """The tokenizer to load, or None for the built-in byte-level tiny tokenizer."""
        if self.tokenizer is not None:
            return self.tokenizer
        return None if self.tiny is not None else PALIGEMMA_TOKENIZER

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["tiny"] = None if self.tiny is None else dataclasses.asdict(self.tiny)
        return d

    @classmethod
    def from_dict(cls, data: dict, where: str = "config") -> Pi05ChunkConfig:
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{where}: unknown Pi05ChunkConfig keys {unknown}")
        missing = sorted(names - set(data))
        if missing:
            raise ValueError(f"{where}: missing Pi05ChunkConfig keys {missing}")
        data = dict(data)
        try:
            if data["tiny"] is not None:
                data["tiny"] = TinyDims(**data["tiny"])
            return cls(**data)
        except TypeError as e:
            raise ValueError(f"{where}: {e}") from None
