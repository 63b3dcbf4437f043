"""A tiny real LeRobot ACT on our dataset's features, saved as lerobot-train saves it.

:func:`save_tiny_act` writes a ``pretrained_model`` folder (config.json,
model.safetensors and the pre/post processors made from stats) of an untrained ACT
with tiny transformer dims and no pretrained backbone, its input and output features
those of our dataset (``pipeline.data.lerobot_export.dataset_features``): both cameras
(3, SIZE, SIZE), ``observation.state`` (8,) and ``action`` (8,), ``chunk_size`` 10 (10
frames at the dataset's 4 fps: the chunk's k * 0.25 s, k = 0..9).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline import constants as C

SIZE = 32
# The world targets' scale: joints ~0.5 rad, grip [0, 1], positions ~1-2 m, yaw ~1 rad.
ACTION_MEAN = np.array([0.5, 0.5, 0.2, 0.5, 1.0, -1.0, 1.2, 0.0])
ACTION_STD = np.array([0.3, 0.3, 0.3, 0.4, 0.8, 0.8, 0.3, 1.2])


def tiny_config(**overrides):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig

    image = PolicyFeature(FeatureType.VISUAL, (3, SIZE, SIZE))
    inputs = {
        C.OBS_IMAGE_BASE: image,
        C.OBS_IMAGE_WRIST: image,
        C.OBS_STATE: PolicyFeature(FeatureType.STATE, (C.STATE_DIM,)),
    }
    kw = dict(
        input_features=inputs,
        output_features={C.ACTION: PolicyFeature(FeatureType.ACTION, (C.ACTION_DIM,))},
        chunk_size=10,
        n_action_steps=10,
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        n_encoder_layers=1,
        n_decoder_layers=1,
        n_vae_encoder_layers=1,
        latent_dim=8,
        pretrained_backbone_weights=None,
        device="cpu",
        push_to_hub=False,
    )
    kw.update(overrides)
    return ACTConfig(**kw)


def stats() -> dict:
    import torch

    img = {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.25)}
    return {
        C.OBS_IMAGE_BASE: img,
        C.OBS_IMAGE_WRIST: dict(img),
        C.OBS_STATE: {"mean": torch.zeros(C.STATE_DIM), "std": torch.full((C.STATE_DIM,), 0.5)},
        C.ACTION: {
            "mean": torch.tensor(ACTION_MEAN, dtype=torch.float32),
            "std": torch.tensor(ACTION_STD, dtype=torch.float32),
        },
    }


def save_tiny_act(folder: Path, seed: int = 0, **overrides) -> Path:
    """An untrained tiny ACT (weights from ``seed``) and its processors into ``folder``."""
    import torch
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    config = tiny_config(**overrides)
    torch.manual_seed(seed)
    policy = ACTPolicy(config)
    pre, post = make_pre_post_processors(config, dataset_stats=stats())
    policy.save_pretrained(folder)
    pre.save_pretrained(folder)
    post.save_pretrained(folder)
    return Path(folder)


def observation(data_seed: int = 0, /, **extra) -> dict:
    """A valid observation for the tiny ACT (SIZE x SIZE images), plus ``extra`` keys."""
    rng = np.random.default_rng(data_seed)
    obs = {
        C.OBS_IMAGE_BASE: rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8),
        C.OBS_IMAGE_WRIST: rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8),
        C.OBS_STATE: (0.2 * rng.standard_normal(C.STATE_DIM)).astype(np.float32),
        C.ANCHOR_POSE: np.array([1.0, -2.0, 1.2, 2.9]),
        "prompt": "grasp the red bottle on the table at site A",
    }
    obs.update(extra)
    return obs
