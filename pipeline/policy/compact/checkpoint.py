"""Strict reading of a ``compact`` checkpoint folder (``config.json`` + ``model.safetensors``).

Every check raises ValueError naming the file and what differs, before any weight is
copied, so a checkpoint is loaded whole or not at all:

* ``config.json``: readable JSON, ``policy_type`` equal to the class's, the backbone wheels
  and versions equal to the installed ones (the adapters were trained against those frozen
  weights), every :class:`CompactConfig` key present and none unknown;
* ``model.safetensors``: a readable safetensors file (a truncated or corrupted file is
  reported as such), ``policy_type`` in its metadata, exactly the expected tensor names
  (missing and unexpected ones listed), and each tensor's shape and dtype.
"""

from __future__ import annotations

from pathlib import Path

import torch
from safetensors import safe_open

from pipeline.policy.base import read_config_file
from pipeline.policy.compact.backbones import backbone_identity
from pipeline.policy.compact.configuration_compact import CompactConfig


def _short(names: list[str], n: int = 8) -> str:
    return ", ".join(names[:n]) + (f", ... ({len(names)} in all)" if len(names) > n else "")


def read_config(directory: Path, policy_type: str) -> CompactConfig:
    """The checked :class:`CompactConfig` of a checkpoint folder (module doc)."""
    path, data = read_config_file(directory)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object, got {type(data).__name__}")
    found = data.pop("policy_type", None)
    if found != policy_type:
        raise ValueError(
            f"{path}: policy_type {found!r}, expected {policy_type!r} "
            "(load it with pipeline.policy.registry.load_policy)"
        )
    saved, current = data.pop("backbones", None), backbone_identity()
    if saved != current:
        raise ValueError(
            f"{path}: trained against backbone wheels {saved}, installed are "
            f"{current}: the frozen weights may differ"
        )
    return CompactConfig.from_dict(data, strict=True, where=str(path))


def read_weights(
    path: Path, expected: dict[str, torch.Tensor], policy_type: str
) -> dict[str, torch.Tensor]:
    """All tensors of ``path``, checked against ``expected`` (name -> parameter)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: not a policy checkpoint folder")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as exc:  # safetensors raises its own error types for bad files
        raise ValueError(f"{path}: corrupted or truncated safetensors file ({exc})") from exc
    if meta.get("policy_type") != policy_type:
        raise ValueError(
            f"{path}: weights of policy_type {meta.get('policy_type')!r}, expected {policy_type!r}"
        )
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    problems = []
    if missing:
        problems.append(f"missing tensors: {_short(missing)}")
    if unexpected:
        problems.append(f"unexpected tensors: {_short(unexpected)}")
    for name in sorted(set(expected) & set(tensors)):
        want, got = expected[name], tensors[name]
        if tuple(got.shape) != tuple(want.shape):
            problems.append(
                f"shape mismatch for {name}: file {tuple(got.shape)}, model {tuple(want.shape)}"
            )
        elif got.dtype != want.dtype:
            problems.append(f"dtype mismatch for {name}: file {got.dtype}, model {want.dtype}")
    if problems:
        raise ValueError(f"{path}: does not match the model: " + "; ".join(problems))
    return tensors
