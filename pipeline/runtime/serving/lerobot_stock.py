"""A stock LeRobot policy (the `pretrained_model` folder of lerobot-train) as the inference.

:class:`LeRobotInference` has :class:`~pipeline.runtime.serving.inference.PolicyInference`'s
interface (``metadata``, ``infer(obs) -> {"actions", "actions_trained",
"policy_timing"}``, the same observation keys and validators), so it plugs into
:class:`~pipeline.runtime.serving.client.InProcessClient`, the policy server and the runtime
unchanged.  The checkpoint is loaded with LeRobot's own loaders, as ``lerobot-eval``
does: the config (``PreTrainedConfig.from_pretrained``), the policy class of its type
(``get_policy_class``) and the saved pre/post processors (``make_pre_post_processors``).

A stock policy trained on the dataset predicts the per-frame ``action`` feature (the
world targets [theta*, g, p, psi] at t + 0.25 s) for the frames t, t + 1/fps, ...
(``predict_action_chunk``, unnormalised by the postprocessor).  The paper's chunk
gathers that sequence at k * 0.25 s, k = 0..9 (``delta_timestamps`` of
:func:`~pipeline.data.encoding.chunk_from_stock`: entry k is the target at
t + (k + 1) 0.25 s), re-anchors it into the trained form against the measured anchor
and theta_t (``actions_trained``) and decodes it back to world targets (``actions``),
so the runtime gets exactly what ``target.action_chunk`` would decode to.

A stock policy cannot condition on a real-time-chunking prefix: when an observation
carries one, the committed entries are blended in afterwards, in the trained form, with
the RTC weights (:func:`~pipeline.runtime.episode.sources.inpaint`, the oracle's ideal), which
``metadata["rtc"]`` says.  Randomness is explicit: each call runs under its own torch
seed (the observation's ``seed``, else (constructor seed, call counter)) in a forked RNG,
so the global torch state is untouched and the same calls give the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline import constants as C
from pipeline.data.encoding import chunk_from_stock, decode_chunk, encode_chunk64
from pipeline.runtime.episode.sources import inpaint
from pipeline.runtime.serving import inference as I

CONFIG_FILE = "config.json"  # LeRobot's policy config (with its "type")
WEIGHTS_FILE = "model.safetensors"
PROCESSOR_FILES = ("policy_preprocessor.json", "policy_postprocessor.json")
IMAGE_KEYS = (C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST)
INPUT_KEYS = (*IMAGE_KEYS, C.OBS_STATE)  # the stock inputs the runtime provides


def check_checkpoint(path: str | Path) -> Path:
    """``path`` if it is a LeRobot ``pretrained_model`` folder, else ValueError saying why."""
    folder = Path(path)
    if not folder.is_dir():
        raise ValueError(f"{folder}: no such folder (a LeRobot pretrained_model folder)")
    missing = [
        f for f in (CONFIG_FILE, WEIGHTS_FILE, *PROCESSOR_FILES) if not (folder / f).is_file()
    ]
    if missing:
        raise ValueError(f"{folder}: not a LeRobot checkpoint, {missing} missing")
    try:
        kind = json.loads((folder / CONFIG_FILE).read_text(encoding="utf-8")).get("type")
    except (json.JSONDecodeError, AttributeError) as exc:
        raise ValueError(f"{folder / CONFIG_FILE}: not a LeRobot policy config ({exc})") from exc
    if not isinstance(kind, str):
        raise ValueError(f"{folder / CONFIG_FILE}: no policy 'type'")
    return folder


def checkpoint_digest(path: str | Path) -> str:
    """sha256 over the checkpoint's files (names and bytes): what keys cached results."""
    folder = check_checkpoint(path)
    h = hashlib.sha256()
    for f in sorted(p for p in folder.iterdir() if p.is_file()):
        h.update(f.name.encode() + b"\0" + hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def stock_steps(fps: float, needed: int | None = None) -> np.ndarray:
    """Indices into a per-frame sequence at ``fps`` of the entries at k * CHUNK_DT, k = 0..9."""
    step = fps * C.CHUNK_DT
    if not (step >= 1 and abs(step - round(step)) < 1e-9):
        raise ValueError(f"fps {fps}: {C.CHUNK_DT} s is not a whole number of frames")
    idx = np.arange(C.CHUNK_LEN) * round(step)
    if needed is not None and needed <= idx[-1]:
        raise ValueError(f"the policy predicts {needed} actions, the chunk needs {idx[-1] + 1}")
    return idx


def _image_size(config) -> tuple[int, int]:
    """The (H, W) of the policy's image inputs; ValueError for inputs the runtime lacks."""
    feats = dict(config.input_features)
    unknown = sorted(set(feats) - set(INPUT_KEYS))
    if unknown:
        raise ValueError(f"input features {unknown} are not provided (known: {list(INPUT_KEYS)})")
    action = config.output_features.get(C.ACTION)
    if action is None or tuple(action.shape) != (C.ACTION_DIM,):
        raise ValueError(f"output feature {C.ACTION!r}: {action}, expected shape ({C.ACTION_DIM},)")
    shapes = {tuple(feats[k].shape) for k in IMAGE_KEYS if k in feats}
    if len(shapes) != 1 or len(next(iter(shapes))) != 3:
        raise ValueError(f"image inputs: shapes {sorted(shapes)}, expected one (3, H, W)")
    _, h, w = next(iter(shapes))
    return int(h), int(w)


class LeRobotInference:
    """A loaded stock LeRobot policy answering observation dicts (module doc)."""

    def __init__(
        self, policy, preprocessor, postprocessor, *, seed: int = 0, fps: float = 1.0 / C.CHUNK_DT
    ) -> None:
        self.seed = I.check_seed(seed)
        config = policy.config
        if getattr(config, "n_obs_steps", 1) != 1:
            raise ValueError(f"n_obs_steps {config.n_obs_steps}: one observation per call only")
        self.image_size = _image_size(config)
        self.steps = stock_steps(fps, getattr(config, "chunk_size", None))
        self.policy, self.pre, self.post = policy.eval(), preprocessor, postprocessor
        self.fps, self.calls = float(fps), 0

    @classmethod
    def from_pretrained(
        cls, path: str | Path, device: str = "cpu", seed: int = 0, fps: float = 1.0 / C.CHUNK_DT
    ) -> LeRobotInference:
        """The policy and processors of a ``pretrained_model`` folder, as lerobot-eval loads."""
        # lazy: lerobot, only on this path
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.factory import (  # lazy: lerobot, only on this path
            get_policy_class,
            make_pre_post_processors,
        )

        folder = check_checkpoint(path)
        config = PreTrainedConfig.from_pretrained(folder)
        config.device = device
        policy = get_policy_class(config.type).from_pretrained(folder, config=config)
        over = {"device_processor": {"device": device}}
        pre, post = make_pre_post_processors(
            config, pretrained_path=str(folder), preprocessor_overrides=over
        )
        return cls(policy, pre, post, seed=seed, fps=fps)

    @property
    def metadata(self) -> dict[str, Any]:
        """:class:`PolicyInference`'s metadata, with the stock policy's type and sampling."""
        from lerobot import __version__  # lazy: lerobot, only on this path

        return {
            **I.contract_metadata(f"lerobot.{self.policy.config.type}", self.image_size),
            "lerobot_version": str(__version__),
            "stock_fps": self.fps,
            "stock_steps": self.steps.tolist(),
            "rtc": "post_hoc_blend",
        }

    @property
    def _device(self) -> torch.device:
        return torch.device(getattr(self.policy.config, "device", None) or "cpu")

    def _batch(self, v: Mapping[str, Any]) -> dict[str, Any]:
        device = self._device
        raw: dict[str, Any] = {"task": [v[I.OBS_PROMPT]]}
        for key in self.policy.config.input_features:
            if key == C.OBS_STATE:
                raw[key] = torch.as_tensor(v[key], dtype=torch.float32).unsqueeze(0)
            else:
                img = torch.from_numpy(np.ascontiguousarray(v[key])).permute(2, 0, 1)
                raw[key] = img.unsqueeze(0).float().div_(255.0)
        return self.pre({k: x.to(device) if torch.is_tensor(x) else x for k, x in raw.items()})

    def predict(self, v: Mapping[str, Any], seed: int) -> np.ndarray:
        """The postprocessed stock action sequence (T, 8) float64 for validated ``v``."""
        devices = [self._device] if self._device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices), torch.inference_mode():
            torch.manual_seed(seed)
            seq = self.post(self.policy.predict_action_chunk(self._batch(v)))
        seq = seq.detach().cpu().double().numpy()
        if seq.ndim != 3 or seq.shape[0] != 1 or seq.shape[2] != C.ACTION_DIM:
            raise RuntimeError(f"policy returned actions of shape {seq.shape}, not (1, T, 8)")
        if len(seq[0]) <= self.steps[-1] or not np.all(np.isfinite(seq)):
            raise RuntimeError(
                f"policy returned {len(seq[0])} actions (the chunk needs "
                f"{self.steps[-1] + 1}) or non-finite ones"
            )
        return seq[0]

    def infer(self, obs: Mapping[str, Any]) -> dict[str, Any]:
        """The decoded chunk for one observation (module doc); ValueError on a bad observation."""
        v = I.validate_observation(obs, self.image_size)
        start = time.perf_counter()
        seed = v[I.OBS_SEED]
        if seed is None:
            seed, self.calls = I.call_seed(self.seed, self.calls), self.calls + 1
        seq = self.predict(v, seed)
        anchor, state = v[I.OBS_ANCHOR], v[I.OBS_STATE]
        trained = chunk_from_stock(seq[self.steps], anchor, state)
        if I.RTC_PREFIX in v:
            trained = self._blend(trained, v)
        return {
            I.ACTIONS: np.ascontiguousarray(decode_chunk(trained, anchor, state[0:3])),
            I.ACTIONS_TRAINED: trained.astype(np.float32),
            I.POLICY_TIMING: {"infer_ms": (time.perf_counter() - start) * 1e3},
        }

    @staticmethod
    def _blend(trained: np.ndarray, v: Mapping[str, Any]) -> np.ndarray:
        """The committed prefix blended in, in the trained form (module doc)."""
        n = v[I.RTC_PREFIX_LEN]
        soft = C.CHUNK_LEN - n if v[I.RTC_SOFT_LEN] is None else v[I.RTC_SOFT_LEN]
        prefix = encode_chunk64(v[I.RTC_PREFIX], v[I.OBS_ANCHOR], v[I.OBS_STATE][0:3])
        return inpaint(trained.astype(np.float64), prefix, n, soft).astype(np.float32)
