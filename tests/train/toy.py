"""A tiny ChunkPolicy for the training tests: a conv on both images, an MLP on z_t, flow matching.

Deliberately independent of the project's real policies.  The loss is the rectified-flow
one: x_t = (1 - t) x_0 + t x_1 with x_0 ~ N(0, I) drawn from the global torch RNG (as a
real policy's ``forward`` does), velocity target x_1 - x_0, padded entries excluded.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from pipeline import constants as C
from pipeline.policy.base import CONFIG_FILE, WEIGHTS_FILE, ChunkPolicy

FEATURES_KEY = "features.vision"
FLAT = C.CHUNK_LEN * C.ACTION_DIM


class ToyPolicy(ChunkPolicy):
    """Conv image encoder + state MLP + velocity head (module doc)."""

    policy_type = "toy"

    def __init__(self, image_size=(32, 32), hidden: int = 32, freeze_vision: bool = False):
        super().__init__()
        self.config = {
            "image_size": list(image_size),
            "hidden": hidden,
            "freeze_vision": freeze_vision,
        }
        self.vision = nn.Sequential(
            nn.Conv2d(6, 4, 8, stride=8), nn.ReLU(), nn.AdaptiveAvgPool2d(2)
        )
        self.state = nn.Linear(C.STATE_DIM, hidden)
        self.head = nn.Sequential(
            nn.Linear(16 + hidden + FLAT + 1, hidden), nn.Tanh(), nn.Linear(hidden, FLAT)
        )
        if freeze_vision:
            self.vision.requires_grad_(False)

    def encode(self, base: torch.Tensor, wrist: torch.Tensor) -> torch.Tensor:
        return self.vision(torch.cat([base, wrist], dim=1)).flatten(1)

    def _features(self, batch: dict) -> torch.Tensor:
        if FEATURES_KEY in batch:
            return batch[FEATURES_KEY]
        return self.encode(batch[C.OBS_IMAGE_BASE], batch[C.OBS_IMAGE_WRIST])

    def velocity(self, batch: dict, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        h = torch.cat(
            [self._features(batch), self.state(batch[C.OBS_STATE]), x.flatten(1), t[:, None]], 1
        )
        return self.head(h).view(-1, C.CHUNK_LEN, C.ACTION_DIM)

    def forward(self, batch: dict):
        x1 = batch[C.TARGET_CHUNK]
        x0 = torch.randn_like(x1)
        t = torch.rand(x1.shape[0], device=x1.device)
        xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * x1
        err = (self.velocity(batch, xt, t) - (x1 - x0)).pow(2).mean(-1)
        keep = (~batch[C.TARGET_CHUNK_PAD]).float()
        loss = (err * keep).sum() / keep.sum().clamp(min=1.0)
        return loss, {"loss": float(loss.detach())}

    def sample_chunk(self, batch, *, generator=None, num_steps=None):
        n = batch[C.OBS_STATE].shape[0]
        dev = batch[C.OBS_STATE].device
        x = torch.randn(n, C.CHUNK_LEN, C.ACTION_DIM, generator=generator, device=dev)
        steps = num_steps or 4
        for i in range(steps):
            t = torch.full((n,), i / steps, device=dev)
            x = x + self.velocity(batch, x, t) / steps
        return x

    def sample_chunk_with_prefix(self, batch, prefix, prefix_len, **kwargs):
        out = self.sample_chunk(batch, generator=kwargs.get("generator"))
        out[:, :prefix_len] = prefix[:, :prefix_len]
        return out

    def save_pretrained(self, directory: Path) -> None:
        directory = Path(directory)
        (directory / CONFIG_FILE).write_text(
            json.dumps({"policy_type": self.policy_type, **self.config})
        )
        save_file(
            {k: v.contiguous() for k, v in self.state_dict().items()}, str(directory / WEIGHTS_FILE)
        )

    @classmethod
    def from_pretrained(cls, directory: Path, *, device: str = "cpu"):
        directory = Path(directory)
        cfg = json.loads((directory / CONFIG_FILE).read_text())
        if cfg.pop("policy_type") != cls.policy_type:
            raise ValueError(f"{directory}: not a {cls.policy_type} checkpoint")
        policy = cls(**cfg)
        policy.load_state_dict(load_file(str(directory / WEIGHTS_FILE)))
        return policy.to(device)


class ToyFeaturePolicy(ToyPolicy):
    """The toy with a frozen image encoder exposing the frozen-feature hook."""

    policy_type = "toy_features"

    def __init__(self, image_size=(32, 32), hidden: int = 32, freeze_vision: bool = True):
        super().__init__(image_size, hidden, freeze_vision=True)

    def precompute_features(self, images_base, images_wrist):
        return self.encode(images_base, images_wrist)


class OtherPolicy(ToyPolicy):
    """Same weights layout, another policy type (for the wrong-type checks)."""

    policy_type = "other"


class OraclePolicy(ToyPolicy):
    """Returns the stored normalised chunk of each frame (looked up by the dataset row)."""

    policy_type = "oracle"

    def __init__(self, chunks_norm: torch.Tensor):
        super().__init__()
        self.table = chunks_norm

    def sample_chunk(self, batch, *, generator=None, num_steps=None):
        return self.table[batch["index"]].clone()


class ToyGeneratorPolicy(ToyPolicy):
    """Draws its flow noise from its own ``torch.Generator`` (as the compact policy does)."""

    policy_type = "toy_generator"

    def __init__(self, image_size=(32, 32), hidden: int = 32, freeze_vision: bool = False):
        super().__init__(image_size, hidden, freeze_vision)
        self.train_generator = torch.Generator().manual_seed(11)

    def forward(self, batch: dict):
        x1 = batch[C.TARGET_CHUNK]
        x0 = torch.randn(x1.shape, generator=self.train_generator)
        t = torch.rand(x1.shape[0], generator=self.train_generator)
        xt = (1 - t[:, None, None]) * x0 + t[:, None, None] * x1
        err = (self.velocity(batch, xt, t) - (x1 - x0)).pow(2).mean(-1)
        keep = (~batch[C.TARGET_CHUNK_PAD]).float()
        loss = (err * keep).sum() / keep.sum().clamp(min=1.0)
        return loss, {}
