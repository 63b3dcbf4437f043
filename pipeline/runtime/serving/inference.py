"""One observation in, one decoded (10, 8) world-frame chunk out: what the policy server serves.

:class:`PolicyInference` wraps a checkpoint's (:class:`ChunkPolicy`, :class:`ChunkProcessor`)
pair (:func:`pipeline.policy.registry.load_policy`) behind a plain-numpy interface, so the
server, the in-process client and the runtime never touch tensors:

* the observation (keys below): base and wrist images (H, W, 3) uint8 at the processor's
  image size, z_t (8,), the measured anchor pose [x, y, z, psi] (4,) and the instruction;
* optionally a real-time-chunking prefix: the world-frame targets [theta*, g, p, psi]
  (``constants.WORLD_ACTION_NAMES``) the runtime already committed, aligned to the new
  chunk (entry k = what the previous chunk planned for this chunk's entry k), with
  ``rtc.prefix_len`` committed entries and an optional ``rtc.soft_len``.  The prefix is
  encoded into the trained form against *this* observation's anchor and theta_t
  (:func:`~pipeline.data.encoding.encode_chunk`), normalised, and the chunk is sampled
  with :meth:`ChunkPolicy.sample_chunk_with_prefix` (Black et al., NeurIPS 2025);
* the result: ``actions`` (10, 8) float64 world targets decoded against the measured
  anchor and theta_t (paper, Sec. IV), ``actions_trained`` (10, 8) float32 in the trained
  form (unnormalised), ``policy_timing``.

Every key is validated (a ValueError names the key and what was expected); unknown keys
are refused so that a misspelt optional key is not silently ignored.  Values must be finite
and within generous physical bounds (:data:`BOUNDS`: an angle beyond 2 pi, a speed beyond
50 m/s or a position beyond 10 km is a broken sensor or an attack, not a state), and the
instruction at most :data:`MAX_PROMPT_CHARS` characters (checked before tokenization).
The metadata sent on connect states each key's shape, dtype, bounds and whether it is
required (:func:`observation_spec`).  Randomness is explicit: ``seed`` in the observation
seeds the flow noise; without it the noise comes from a generator seeded by (constructor
seed, call counter), so the same sequence of calls gives the same bytes.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline import constants as C
from pipeline.data.encoding import encode_chunk
from pipeline.policy.base import ChunkPolicy
from pipeline.policy.processor import ChunkProcessor
from pipeline.policy.registry import load_policy

# --- observation keys --------------------------------------------------------------------------
OBS_IMAGE_BASE = C.OBS_IMAGE_BASE  # (H, W, 3) uint8
OBS_IMAGE_WRIST = C.OBS_IMAGE_WRIST  # (H, W, 3) uint8
OBS_STATE = C.OBS_STATE  # (8,) float z_t
OBS_ANCHOR = C.ANCHOR_POSE  # (4,) float measured [x, y, z, psi]
OBS_PROMPT = "prompt"  # str instruction (OpenPI's key)
OBS_TASK = "task"  # alias of OBS_PROMPT (LeRobot's key)
RTC_PREFIX = "rtc.prefix"  # (10, 8) float world targets of the committed chunk
RTC_PREFIX_LEN = "rtc.prefix_len"  # int in [0, 10]
RTC_SOFT_LEN = "rtc.soft_len"  # optional int >= 0 (default: the rest of the chunk)
OBS_SEED = "seed"  # optional int in [0, 2**63): flow noise seed of this call
OBS_KEYS = (
    OBS_IMAGE_BASE,
    OBS_IMAGE_WRIST,
    OBS_STATE,
    OBS_ANCHOR,
    OBS_PROMPT,
    OBS_TASK,
    RTC_PREFIX,
    RTC_PREFIX_LEN,
    RTC_SOFT_LEN,
    OBS_SEED,
)
# --- result keys -------------------------------------------------------------------------------
ACTIONS = "actions"  # (10, 8) float64 world targets [theta*, g, p, psi]
ACTIONS_TRAINED = "actions_trained"  # (10, 8) float32 trained form, unnormalised
POLICY_TIMING = "policy_timing"  # {"infer_ms": float}

_SEED_LIMIT = 2**63
MAX_PROMPT_CHARS = 2048  # an instruction is a sentence; MiniLM keeps 32 word pieces anyway
_ANGLE, _SPEED, _POS, _YAW = 2 * np.pi, 50.0, 1e4, 1e3  # rad, m/s, m, rad (unwrapped yaw)
# (lo, hi) per component of each float key: physical, generous, for refusing garbage
BOUNDS: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    OBS_STATE: ((-_ANGLE,) * 3 + (-_SPEED,) * 3 + (-np.pi,) * 2,
                (_ANGLE,) * 3 + (_SPEED,) * 3 + (np.pi,) * 2),
    OBS_ANCHOR: ((-_POS,) * 3 + (-_YAW,), (_POS,) * 3 + (_YAW,)),
    # the commanded targets a previous chunk planned: the policy's own outputs, looser
    RTC_PREFIX: ((-2 * _ANGLE,) * 3 + (-10.0,) + (-_POS,) * 3 + (-_YAW,),
                 (2 * _ANGLE,) * 3 + (10.0,) + (_POS,) * 3 + (_YAW,)),
}  # fmt: skip
_BOUND_ARRAYS = {k: (np.asarray(lo), np.asarray(hi)) for k, (lo, hi) in BOUNDS.items()}


def float_array(obs: Mapping, key: str, shape: tuple[int, ...]) -> np.ndarray:
    """``obs[key]`` as a finite float64 array of ``shape``; ValueError naming the key."""
    value = obs[key]
    if not isinstance(value, np.ndarray) or value.dtype.kind != "f":
        got = value.dtype if isinstance(value, np.ndarray) else type(value).__name__
        raise ValueError(f"{key}: expected a float numpy array of shape {shape}, got {got}")
    if value.shape != shape:
        raise ValueError(f"{key}: shape {value.shape}, expected {shape}")
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{key}: contains NaN or inf")
    if key in _BOUND_ARRAYS:  # built once: this runs on every observation
        lo, hi = _BOUND_ARRAYS[key]
        bad = np.argwhere((value < lo) | (value > hi))
        if bad.size:
            idx = tuple(int(i) for i in bad[0])
            c = idx[-1]
            raise ValueError(
                f"{key}{list(idx)}: {float(value[idx]):.6g} is outside the physical bounds "
                f"[{lo[c]:.6g}, {hi[c]:.6g}]"
            )
    return value.astype(np.float64)


def int_value(obs: Mapping, key: str, lo: int, hi: int) -> int:
    """``obs[key]`` as an int in [lo, hi]; ValueError naming the key."""
    value = obs[key]
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ValueError(f"{key}: expected an int, got {type(value).__name__}")
    if not lo <= int(value) <= hi:
        raise ValueError(f"{key}: {int(value)} is outside [{lo}, {hi}]")
    return int(value)


def image_array(obs: Mapping, key: str, size: tuple[int, int]) -> np.ndarray:
    """``obs[key]`` checked to be an (H, W, 3) uint8 image of ``size`` = (H, W)."""
    img = obs[key]
    h, w = size
    want = f"a ({h}, {w}, 3) uint8 numpy array (HWC RGB)"
    if not isinstance(img, np.ndarray):
        raise ValueError(f"{key}: expected {want}, got {type(img).__name__}")
    if img.dtype != np.uint8:
        raise ValueError(f"{key}: dtype {img.dtype}, expected {want}")
    if img.ndim != 3 or img.shape[2] != 3:
        hint = " (channels first? send HWC)" if img.ndim == 3 and img.shape[0] == 3 else ""
        raise ValueError(f"{key}: shape {img.shape}, expected {want}{hint}")
    if img.shape[:2] != (h, w):
        raise ValueError(f"{key}: image size {img.shape[:2]}, the policy expects ({h}, {w})")
    return img


def prompt_text(obs: Mapping) -> str:
    """The instruction under ``prompt`` or its alias ``task`` (exactly one of them)."""
    keys = [k for k in (OBS_PROMPT, OBS_TASK) if k in obs]
    if not keys:
        raise ValueError(f"{OBS_PROMPT}: missing (the instruction; {OBS_TASK!r} also works)")
    if len(keys) == 2:
        raise ValueError(f"give one of {OBS_PROMPT!r} and {OBS_TASK!r}, not both")
    text = obs[keys[0]]
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{keys[0]}: expected a non-empty str, got {text!r:.60}")
    if len(text) > MAX_PROMPT_CHARS:
        raise ValueError(f"{keys[0]}: {len(text)} characters, at most {MAX_PROMPT_CHARS}")
    return text


def rtc_fields(obs: Mapping) -> dict[str, Any]:
    """The validated RTC prefix keys of ``obs`` (empty without a prefix)."""
    has_prefix, has_len = RTC_PREFIX in obs, RTC_PREFIX_LEN in obs
    if has_prefix != has_len:
        missing = RTC_PREFIX_LEN if has_prefix else RTC_PREFIX
        raise ValueError(f"{missing}: missing ({RTC_PREFIX} and {RTC_PREFIX_LEN} go together)")
    if RTC_SOFT_LEN in obs and not has_prefix:
        raise ValueError(f"{RTC_SOFT_LEN}: given without {RTC_PREFIX}")
    if not has_prefix:
        return {}
    soft = RTC_SOFT_LEN in obs
    return {
        RTC_PREFIX: float_array(obs, RTC_PREFIX, (C.CHUNK_LEN, C.ACTION_DIM)),
        RTC_PREFIX_LEN: int_value(obs, RTC_PREFIX_LEN, 0, C.CHUNK_LEN),
        RTC_SOFT_LEN: int_value(obs, RTC_SOFT_LEN, 0, C.CHUNK_LEN) if soft else None,
    }


def validate_observation(obs: Any, image_size: tuple[int, int]) -> dict[str, Any]:
    """Every key of an observation checked (module doc); ValueError naming the bad key."""
    if not isinstance(obs, Mapping):
        raise ValueError(f"observation: expected a dict, got {type(obs).__name__}")
    unknown = sorted(str(k) for k in obs if k not in OBS_KEYS)
    if unknown:
        raise ValueError(f"unknown observation keys {unknown} (known: {list(OBS_KEYS)})")
    for key in (OBS_IMAGE_BASE, OBS_IMAGE_WRIST, OBS_STATE, OBS_ANCHOR):
        if key not in obs:
            raise ValueError(f"{key}: missing")
    return {
        OBS_IMAGE_BASE: image_array(obs, OBS_IMAGE_BASE, image_size),
        OBS_IMAGE_WRIST: image_array(obs, OBS_IMAGE_WRIST, image_size),
        OBS_STATE: float_array(obs, OBS_STATE, (C.STATE_DIM,)),
        OBS_ANCHOR: float_array(obs, OBS_ANCHOR, (4,)),
        OBS_PROMPT: prompt_text(obs),
        OBS_SEED: int_value(obs, OBS_SEED, 0, _SEED_LIMIT - 1) if OBS_SEED in obs else None,
        **rtc_fields(obs),
    }


def check_seed(seed: Any) -> int:
    """A constructor seed: an int in [0, 2**63)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < _SEED_LIMIT:
        raise ValueError(f"seed must be an int in [0, 2**63), got {seed!r}")
    return seed


def call_seed(seed: int, calls: int) -> int:
    """The noise seed of the ``calls``-th unseeded inference of a ``seed``-ed server."""
    return int(np.random.SeedSequence([seed, calls]).generate_state(1, np.uint64)[0])


def contract_metadata(policy_type: str, image_size) -> dict[str, Any]:
    """The data contract a client needs before its first observation (sent on connect)."""
    h, w = image_size
    return {
        "policy_type": policy_type,
        "image_size": [int(h), int(w)],
        "chunk_len": C.CHUNK_LEN,
        "action_dim": C.ACTION_DIM,
        "action_names": list(C.WORLD_ACTION_NAMES),
        "trained_action_names": list(C.ACTION_NAMES),
        "chunk_dt": C.CHUNK_DT,
        "state_names": list(C.STATE_NAMES),
        "image_keys": [OBS_IMAGE_BASE, OBS_IMAGE_WRIST],
        "observation_keys": list(OBS_KEYS),
        "observation_spec": observation_spec(image_size),
        "max_prompt_chars": MAX_PROMPT_CHARS,
    }


def observation_spec(image_size) -> dict[str, dict[str, Any]]:
    """Per observation key: required or not, dtype, shape and bounds (or length)."""
    h, w = (int(v) for v in image_size)

    def image() -> dict[str, Any]:
        return {"required": True, "dtype": "uint8", "shape": [h, w, 3]}

    def floats(key: str, shape: list[int], required: bool) -> dict[str, Any]:
        lo, hi = BOUNDS[key]
        bounds = {"low": [float(v) for v in lo], "high": [float(v) for v in hi]}
        return {"required": required, "dtype": "float", "shape": shape, **bounds}

    def integer(high: int, **extra: str) -> dict[str, Any]:
        return {"required": False, "dtype": "int", "shape": [], "low": 0, "high": high, **extra}

    text = {"dtype": "str", "shape": [], "max_chars": MAX_PROMPT_CHARS}
    return {
        OBS_IMAGE_BASE: image(),
        OBS_IMAGE_WRIST: image(),
        OBS_STATE: floats(OBS_STATE, [C.STATE_DIM], True),
        OBS_ANCHOR: floats(OBS_ANCHOR, [4], True),
        OBS_PROMPT: {"required": True, **text, "or": OBS_TASK},
        OBS_TASK: {"required": False, **text, "alias_of": OBS_PROMPT},
        RTC_PREFIX: floats(RTC_PREFIX, [C.CHUNK_LEN, C.ACTION_DIM], False),
        RTC_PREFIX_LEN: integer(C.CHUNK_LEN, needs=RTC_PREFIX),
        RTC_SOFT_LEN: integer(C.CHUNK_LEN, needs=RTC_PREFIX),
        OBS_SEED: integer(_SEED_LIMIT - 1),
    }


class PolicyInference:
    """A loaded policy answering observation dicts with decoded chunks (module doc)."""

    def __init__(
        self,
        policy: ChunkPolicy,
        processor: ChunkProcessor,
        *,
        seed: int = 0,
        num_steps: int | None = None,
    ):
        check_seed(seed)
        if num_steps is not None and (isinstance(num_steps, bool) or num_steps < 1):
            raise ValueError(f"num_steps must be None or >= 1, got {num_steps!r}")
        self.policy = policy.eval()
        self.processor = processor
        self.seed = seed
        self.num_steps = num_steps
        self.calls = 0  # inferences without an explicit seed so far (the noise counter)

    @property
    def _device(self) -> torch.device:
        """Where the policy's weights are now (read per call: the policy may be moved)."""
        device = getattr(self.policy, "device", None)
        if device is None:
            device = next(iter(self.policy.parameters()), torch.empty(0)).device
        return torch.device(device)

    @classmethod
    def from_checkpoint(
        cls,
        directory: str | Path,
        device: str = "cpu",
        seed: int = 0,
        num_steps: int | None = None,
    ) -> PolicyInference:
        """The policy and processor saved in ``directory`` (any registered policy_type)."""
        policy, processor = load_policy(directory, device=device)
        return cls(policy, processor, seed=seed, num_steps=num_steps)

    @property
    def metadata(self) -> dict[str, Any]:
        """What a client needs to know before its first observation (sent on connect)."""
        return contract_metadata(self.policy.policy_type, self.processor.image_size)

    # -- validation ---------------------------------------------------------------------------
    def _validate(self, obs: Any) -> dict[str, Any]:
        return validate_observation(obs, self.processor.image_size)

    # -- inference ----------------------------------------------------------------------------
    def _generator(self, seed: int | None) -> torch.Generator:
        if seed is None:
            seed = call_seed(self.seed, self.calls)
            self.calls += 1
        return torch.Generator().manual_seed(seed)

    def _batch(self, v: dict[str, Any]) -> dict[str, Any]:
        def image(img: np.ndarray) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(img)).to(self._device)
            return t.permute(2, 0, 1).unsqueeze(0).float().div_(255.0)

        state = torch.as_tensor(v[OBS_STATE], dtype=torch.float32, device=self._device)
        raw = {
            OBS_IMAGE_BASE: image(v[OBS_IMAGE_BASE]),
            OBS_IMAGE_WRIST: image(v[OBS_IMAGE_WRIST]),
            OBS_STATE: state.unsqueeze(0),
            "task": [v[OBS_PROMPT]],
        }
        return self.processor(raw)

    def _sample(self, v: dict[str, Any], batch: dict, generator: torch.Generator) -> torch.Tensor:
        if RTC_PREFIX not in v:
            with torch.no_grad():
                return self.policy.sample_chunk(
                    batch, generator=generator, num_steps=self.num_steps
                )
        theta = v[OBS_STATE][0:3]
        trained = encode_chunk(v[RTC_PREFIX], v[OBS_ANCHOR], theta)
        norm = self.processor.normalize_chunk(trained.astype(np.float64))
        prefix = torch.as_tensor(norm, dtype=torch.float32, device=self._device).unsqueeze(0)
        return self.policy.sample_chunk_with_prefix(
            batch,
            prefix,
            v[RTC_PREFIX_LEN],
            generator=generator,
            num_steps=self.num_steps,
            soft_len=v[RTC_SOFT_LEN],
        )

    def infer(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """The decoded chunk for one observation (module doc); ValueError on a bad observation."""
        v = self._validate(obs)
        start = time.perf_counter()
        generator = self._generator(v[OBS_SEED])
        chunk = self._sample(v, self._batch(v), generator)[0].detach().cpu().double().numpy()
        if chunk.shape != (C.CHUNK_LEN, C.ACTION_DIM) or not np.all(np.isfinite(chunk)):
            raise RuntimeError(f"policy returned a chunk of shape {chunk.shape} or non-finite")
        theta = v[OBS_STATE][0:3]
        actions = self.processor.decode(chunk, v[OBS_ANCHOR], theta)
        trained = self.processor.unnormalize_chunk(chunk).astype(np.float32)
        return {
            ACTIONS: np.ascontiguousarray(actions, dtype=np.float64),
            ACTIONS_TRAINED: trained,
            POLICY_TIMING: {"infer_ms": (time.perf_counter() - start) * 1e3},
        }
