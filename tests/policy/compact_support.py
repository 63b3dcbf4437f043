"""Shared helpers of the ``compact`` policy tests: one tiny policy per process, synthetic batches.

Building a policy loads MiniLM and EfficientNet-Lite0 from their wheels (about 2 s), so
tests that do not train share :func:`shared_policy` (eval mode; do not train it).  The
tests run single-threaded (:func:`single_thread`): the policy's ops are small, and on a
shared 2-core machine two OpenMP threads competing with other processes are many
times slower than one.
"""

from __future__ import annotations

import functools
import os

import pytest
import torch

from pipeline import constants as C

os.environ.setdefault("HF_HUB_OFFLINE", "1")

TINY = {
    "image_size": (64, 64),
    "d_model": 64,
    "expert_layers": 2,
    "expert_heads": 2,
    "ff_mult": 2,
    "text_max_len": 16,
}
TASKS = ("grasp the red bottle on the table at site A", "water the plant pot", "store the block")


def make_batch(b: int = 3, *, seed: int = 0, size=(64, 64), target: bool = True) -> dict:
    """A synthetic processed batch (images in [0, 1], normalised state/chunk, instructions);
    the first sample's chunk is padded from entry 7 on."""
    g = torch.Generator().manual_seed(seed)
    batch = {
        C.OBS_IMAGE_BASE: torch.rand(b, 3, *size, generator=g),
        C.OBS_IMAGE_WRIST: torch.rand(b, 3, *size, generator=g),
        C.OBS_STATE: torch.randn(b, C.STATE_DIM, generator=g),
        "task": [TASKS[i % len(TASKS)] for i in range(b)],
    }
    if target:
        chunk = torch.randn(b, C.CHUNK_LEN, C.ACTION_DIM, generator=g).clamp(-2, 2)
        pad = torch.zeros(b, C.CHUNK_LEN, dtype=torch.bool)
        pad[0, 7:] = True
        chunk[0, 7:] = chunk[0, 6]  # padded entries hold the final state, as in the dataset
        batch[C.TARGET_CHUNK], batch[C.TARGET_CHUNK_PAD] = chunk, pad
    return batch


def tiny_config(**overrides):
    from pipeline.policy.compact import CompactConfig

    return CompactConfig.from_dict({**TINY, **overrides})


def new_policy(**overrides):
    from pipeline.policy.compact import CompactPolicy

    return CompactPolicy(tiny_config(**overrides))


@functools.cache
def shared_policy():
    """The process's tiny untrained policy, in eval mode."""
    return new_policy().eval()


@pytest.fixture(scope="module")
def single_thread():
    """Run a test module with one intra-op thread, restoring the setting afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
