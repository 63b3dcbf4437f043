"""Measure the ``compact`` policy on this machine: sizes, inference latency, training step.

``python -m benchmarks.bench_policy [--sizes 128 224] [--threads 1 2]`` prints one
JSON object: parameter counts; batch-1 ``sample_chunk`` latency p50/p95 (wall and
process CPU time, 10 flow steps, instruction features cached as in a running episode,
and the RTC-guided variant); the training step (forward + backward + AdamW) at batch 8
with images and with cached frozen features, whose ratio is the cache's speedup, and
with MiniLM frozen too (``lora_rank`` 0: its text features cached), against the same
cached step, and that step with the 4 x 4 vision grid (``grid4_cost``, the ratio); the peak
resident memory.  With one thread the CPU time approximates the
uncontended wall time on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

import numpy as np
import torch

from pipeline import constants as C
from pipeline.policy.compact.backbones import FEATURES_VISION, describe
from pipeline.policy.compact.configuration_compact import CompactConfig
from pipeline.policy.compact.modeling_compact import CompactPolicy

TASKS = (
    "grasp the red bottle on the table at site A",
    "water the plant pot with the green bottle",
    "store the blue block in the storage box",
    "discard the empty bottle into the trash bin",
    "grasp the leftmost yellow block",
    "grasp the fan block nearest to the white cup",
)


def synthetic_batch(b: int, size: tuple[int, int], seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {
        C.OBS_IMAGE_BASE: torch.rand(b, 3, *size, generator=g),
        C.OBS_IMAGE_WRIST: torch.rand(b, 3, *size, generator=g),
        C.OBS_STATE: torch.randn(b, C.STATE_DIM, generator=g),
        "task": [TASKS[i % len(TASKS)] for i in range(b)],
        C.TARGET_CHUNK: torch.randn(b, C.CHUNK_LEN, C.ACTION_DIM, generator=g),
        C.TARGET_CHUNK_PAD: torch.zeros(b, C.CHUNK_LEN, dtype=torch.bool),
    }


def _timed(fn, repeats: int, warmup: int = 2) -> dict[str, float]:
    wall, cpu = [], []
    for i in range(warmup + repeats):
        w, c = time.perf_counter(), time.process_time()
        fn()
        if i >= warmup:
            wall.append(time.perf_counter() - w)
            cpu.append(time.process_time() - c)
    w, c = np.array(wall) * 1e3, np.array(cpu) * 1e3
    return {
        "wall_p50_ms": round(float(np.percentile(w, 50)), 1),
        "wall_p95_ms": round(float(np.percentile(w, 95)), 1),
        "cpu_p50_ms": round(float(np.percentile(c, 50)), 1),
    }


def _train_step(policy):
    """One training update (forward, backward, AdamW) of ``policy`` on a batch, as a function."""
    policy.train()
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=1e-4)

    def step(batch):
        loss, _ = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step


def _ratio(out: dict, slow: str, fast: str) -> float:
    return round(out[slow]["wall_p50_ms"] / out[fast]["wall_p50_ms"], 2)


def bench_size(size: int, threads: int, repeats: int, config: dict) -> dict:
    torch.set_num_threads(threads)
    policy = CompactPolicy(CompactConfig(**{**config, "image_size": (size, size)}))
    policy.eval()
    one = synthetic_batch(1, (size, size))
    prefix = policy.sample_chunk(one)
    out = {
        "sample_chunk": _timed(lambda: policy.sample_chunk(one), repeats),
        "sample_chunk_with_prefix(4)": _timed(
            lambda: policy.sample_chunk_with_prefix(one, prefix, 4), repeats
        ),
        "vision_features": _timed(lambda: policy.vision_features(one), repeats),
    }
    batch = synthetic_batch(8, (size, size))
    with torch.no_grad():
        feats = policy.vision_features(batch)
    cached = {k: v for k, v in batch.items() if "images" not in k}
    cached[FEATURES_VISION] = feats
    n = max(3, repeats // 4)
    step = _train_step(policy)
    out["train_step_b8_images"] = _timed(lambda: step(batch), n)
    out["train_step_b8_cached"] = _timed(lambda: step(cached), n)
    out["cache_speedup"] = _ratio(out, "train_step_b8_images", "train_step_b8_cached")
    # the same cached-feature step with MiniLM frozen (lora_rank 0, the default preset's):
    # its text features are cached too, so no MiniLM pass at all after the first
    frozen = CompactPolicy(CompactConfig(**{**config, "image_size": (size, size), "lora_rank": 0}))
    frozen_step = _train_step(frozen)
    out["train_step_b8_cached_frozen_language"] = _timed(lambda: frozen_step(cached), n)
    out["frozen_language_speedup"] = _ratio(
        out, "train_step_b8_cached", "train_step_b8_cached_frozen_language"
    )
    # the default preset's step: MiniLM frozen and the 4 x 4 vision grid (16 tokens per camera)
    fine = CompactPolicy(
        CompactConfig(**{**config, "image_size": (size, size), "lora_rank": 0, "vision_grid": 4})
    )
    with torch.no_grad():
        fine_cached = {**cached, FEATURES_VISION: fine.vision_features(batch)}
    fine_step = _train_step(fine)
    out["train_step_b8_cached_frozen_language_grid4"] = _timed(lambda: fine_step(fine_cached), n)
    out["grid4_cost"] = _ratio(
        out, "train_step_b8_cached_frozen_language_grid4", "train_step_b8_cached_frozen_language"
    )
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[128, 224])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--config", type=json.loads, default={}, help="CompactConfig overrides")
    args = parser.parse_args(argv)
    policy = CompactPolicy(CompactConfig(**args.config))
    report = {
        "parameters": {
            "total": describe(policy)["total"],
            "trainable": describe(policy)["trainable"],
            "vision": describe(policy.vision)["total"],
            "language": describe(policy.language)["total"],
            "lora": sum(p.numel() for n, p in policy.named_parameters() if ".lora_" in n),
            "expert": describe(policy.expert)["total"],
        },
        "runs": {},
    }
    for threads in args.threads:
        for size in args.sizes:
            key = f"{size}x{size}/threads={threads}"
            report["runs"][key] = bench_size(size, threads, args.repeats, args.config)
            print(key, json.dumps(report["runs"][key]), flush=True)
    report["peak_rss_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
