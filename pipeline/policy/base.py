"""The one interface every whole-body VLA policy implements (paper, Sec. IV).

A policy maps (base image, wrist image, z_t, instruction) to a (CHUNK_LEN,
ACTION_DIM) = (10, 8) chunk in the dataset's *normalised* trained action space
(``target.action_chunk`` after quantile normalisation).  Everything downstream
(training, MPAR, the baselines, evaluation) sees only this interface and the
processor saved with the policy:

* :class:`ChunkProcessor` (``pipeline/policy/processor.py``): raw batch ->
  normalised model inputs, and normalised chunk -> trained-form chunk; the
  runtime then decodes that with :func:`pipeline.data.encoding.decode_chunk`
  against the measured anchor and theta_t.

The batch a policy receives (after the processor) is a dict of tensors:

    OBS_IMAGE_BASE, OBS_IMAGE_WRIST  (B, 3, H, W) float32 in [0, 1]
    OBS_STATE                        (B, 8) float32, quantile-normalised
    "task"                           list[str] of B instructions
    TARGET_CHUNK                     (B, 10, 8) float32, normalised (training only)
    TARGET_CHUNK_PAD                 (B, 10) bool (training only; padded entries carry no loss)

Policies are ``torch.nn.Module`` subclasses; this module only fixes names and
signatures so the training loop, the server and the runtime can rely on them.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from pathlib import Path

import torch
from torch import nn

CONFIG_FILE = "config.json"  # {"policy_type": ..., ...the policy's config...}
WEIGHTS_FILE = "model.safetensors"  # trainable (or adapter) weights; never pickle
PROCESSOR_FILE = "processor.json"  # the ChunkProcessor: stats, feature keys, image size


def read_config_file(directory: str | Path) -> tuple[Path, object]:
    """(path, parsed JSON) of a checkpoint folder's ``config.json``; errors name the file."""
    path = Path(directory) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: not a policy checkpoint folder")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    return path, data


class ChunkPolicy(nn.Module, ABC):
    """Base class of the policies (module doc)."""

    policy_type: str = ""

    @abstractmethod
    def forward(self, batch: dict) -> tuple[torch.Tensor, dict[str, float]]:
        """Training loss (a scalar tensor) and a dict of logged scalars, for one batch."""

    @abstractmethod
    def sample_chunk(
        self, batch: dict, *, generator: torch.Generator | None = None, num_steps: int | None = None
    ) -> torch.Tensor:
        """(B, 10, 8) normalised chunks; flow sampling noise drawn from ``generator``."""

    @abstractmethod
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
        """(B, 10, 8) chunks whose first ``prefix_len`` actions follow ``prefix`` (B, 10, 8).

        Real-time chunking (Black et al., NeurIPS 2025): guided inpainting of the
        already-committed prefix during flow sampling; entries prefix_len ..
        prefix_len + soft_len get exponentially decaying weights, the rest are free.
        """

    @abstractmethod
    def save_pretrained(self, directory: Path) -> None:
        """Write CONFIG_FILE and WEIGHTS_FILE into ``directory`` (atomic per file)."""

    @classmethod
    @abstractmethod
    def from_pretrained(cls, directory: Path, *, device: str = "cpu") -> ChunkPolicy:
        """Load what :meth:`save_pretrained` wrote; a clear error on any mismatch."""

    def trainable_parameters(self) -> list[nn.Parameter]:
        """The parameters the optimiser updates (LoRA adapters, heads); frozen ones excluded."""
        return [p for p in self.parameters() if p.requires_grad]
