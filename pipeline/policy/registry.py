"""Policy types by name: build a fresh policy, or load a checkpoint folder by its policy_type.

:data:`POLICIES` maps a ``policy_type`` to ``"module:Class"``; the module is imported only
when that type is used, so a policy's heavy dependencies (e.g. pi0.5's) are not loaded
for another.  **Registering a policy**: add its entry here; the class must subclass
:class:`~pipeline.policy.base.ChunkPolicy`, set ``policy_type`` to the same name, and
provide

* ``from_config(config: dict, processor: ChunkProcessor) -> ChunkPolicy`` (a classmethod
  building a fresh policy from its config mapping; the processor fixes the dataset's
  image size), and
* ``from_pretrained(directory, *, device)`` (the base interface).

A checkpoint folder holds ``config.json`` (with ``policy_type``), ``model.safetensors`` and
the processor's ``processor.json`` (:mod:`pipeline.policy.base`).
"""

from __future__ import annotations

import importlib
from pathlib import Path

from pipeline.policy.base import ChunkPolicy, read_config_file
from pipeline.policy.processor import ChunkProcessor

POLICIES: dict[str, str] = {
    "compact": "pipeline.policy.compact.modeling_compact:CompactPolicy",
    # pi0.5 (paper, Sec. IV), written in pipeline/policy/pi05/ by its own issue.
    "pi05": "pipeline.policy.pi05.modeling_pi05:PI05ChunkPolicy",
}


def policy_class(policy_type: str) -> type[ChunkPolicy]:
    """The class registered for ``policy_type`` (imported now); ValueError if unknown."""
    try:
        target = POLICIES[policy_type]
    except KeyError:
        raise ValueError(
            f"unknown policy_type {policy_type!r} (known: {sorted(POLICIES)})"
        ) from None
    module_name, _, attr = target.partition(":")
    try:
        cls = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ImportError(f"policy_type {policy_type!r}: cannot import {target} ({exc})") from exc
    if not (isinstance(cls, type) and issubclass(cls, ChunkPolicy)):
        raise TypeError(f"{target} is not a ChunkPolicy subclass")
    if cls.policy_type != policy_type:
        raise TypeError(
            f"{target}.policy_type is {cls.policy_type!r}, registered as {policy_type!r}"
        )
    return cls


def make_policy(policy_type: str, config_dict: dict, processor: ChunkProcessor) -> ChunkPolicy:
    """A fresh policy of ``policy_type`` from its config mapping and the dataset's processor."""
    cls = policy_class(policy_type)
    build = getattr(cls, "from_config", None)
    if build is None:
        raise TypeError(
            f"{cls.__name__} has no from_config(config, processor) classmethod "
            "(see pipeline/policy/registry.py)"
        )
    return build(dict(config_dict), processor)


def read_policy_type(directory: str | Path) -> str:
    """The ``policy_type`` recorded in a checkpoint folder's ``config.json``."""
    path, data = read_config_file(directory)
    if not isinstance(data, dict) or not isinstance(data.get("policy_type"), str):
        raise ValueError(f"{path}: no 'policy_type' string")
    return data["policy_type"]


def load_policy(
    directory: str | Path, *, device: str = "cpu"
) -> tuple[ChunkPolicy, ChunkProcessor]:
    """The policy and processor saved in ``directory``, the class picked by its policy_type."""
    directory = Path(directory)
    cls = policy_class(read_policy_type(directory))
    processor = ChunkProcessor.load(directory)
    policy = cls.from_pretrained(directory, device=device)
    size = getattr(getattr(policy, "config", None), "image_size", None)
    if size is not None and tuple(size) != tuple(processor.image_size):
        raise ValueError(
            f"{directory}: policy image_size {tuple(size)} != processor "
            f"image_size {tuple(processor.image_size)}"
        )
    return policy, processor
