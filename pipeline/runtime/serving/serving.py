"""What a policy server serves: a verified bundle's policy, or a bare checkpoint folder's.

* :func:`make_server`: the :class:`~pipeline.runtime.serving.server.PolicyServer` (not started) of a
  verified bundle's policy, or of a stock LeRobot ``pretrained_model`` folder
  (:mod:`pipeline.runtime.serving.lerobot_stock`) beside the bundle, with the bundle's provenance
  and runtime parameters (:func:`bundle_metadata`) added to the metadata a client receives
  on connect: what ``uam-serve`` (:mod:`pipeline.cli.serve`) runs.
* :func:`checkpoint_inference`: the inference of a policy checkpoint folder or of a stock
  LeRobot ``pretrained_model`` folder, with no bundle around it:
  ``python -m pipeline.cli.serve_checkpoint``.

The server, the inference and LeRobot are imported lazily, when a policy is loaded.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from pipeline.policy.base import CONFIG_FILE
from pipeline.runtime.bundle.core import Bundle
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.runtime.serving.inference import PolicyInference
from pipeline.runtime.serving.lerobot_stock import LeRobotInference
from pipeline.runtime.serving.server import PolicyServer


def bundle_metadata(bundle: Bundle) -> dict:
    """The bundle's provenance and runtime parameters, for the server's metadata."""
    manifest = bundle.manifest
    return {
        "manifest_sha256": hashlib.sha256((bundle.root / MANIFEST_FILE).read_bytes()).hexdigest(),
        "format_version": manifest.format_version,
        "created": manifest.created,
        "versions": manifest.versions,
        "runtime": bundle.runtime,
    }


def make_server(
    bundle: Bundle,
    *,
    host: str = "127.0.0.1",
    port: int = 8000,
    device: str = "cpu",
    seed: int = 0,
    num_steps: int | None = None,
    lerobot_policy: str | None = None,
    token: str | None = None,
):
    """A :class:`~pipeline.runtime.serving.server.PolicyServer` of the bundle's policy (not
    started), or of the stock LeRobot checkpoint ``lerobot_policy``; ``token``: the server's API
    key."""
    if lerobot_policy:
        inference = LeRobotInference.from_pretrained(lerobot_policy, device, seed=seed)
    else:
        policy, processor = bundle.load_policy(device=device)
        inference = PolicyInference(policy, processor, seed=seed, num_steps=num_steps)
    metadata = {**inference.metadata, "bundle": bundle_metadata(bundle)}
    return PolicyServer(inference, host=host, port=port, metadata=metadata, token=token)


def checkpoint_inference(
    policy: str | Path | None = None,
    *,
    lerobot_policy: str | Path | None = None,
    device: str = "cpu",
    seed: int = 0,
    num_steps: int | None = None,
):
    """The inference of the checkpoint folder ``policy`` or of the stock LeRobot folder
    ``lerobot_policy`` (exactly one), on ``device``, its flow noise seeded by ``seed``.

    ValueError if both or neither are given, or if ``policy`` is not a checkpoint folder.
    """
    if bool(policy) == bool(lerobot_policy):
        raise ValueError(
            f"serve exactly one of a checkpoint folder (got {policy!r}) and a stock LeRobot "
            f"pretrained_model folder (got {lerobot_policy!r})"
        )
    if lerobot_policy:
        return LeRobotInference.from_pretrained(lerobot_policy, device, seed=seed)

    directory = Path(policy)
    if not (directory / CONFIG_FILE).is_file():
        raise ValueError(f"{directory} is not a policy checkpoint folder (no {CONFIG_FILE})")
    return PolicyInference.from_checkpoint(directory, device=device, seed=seed, num_steps=num_steps)
