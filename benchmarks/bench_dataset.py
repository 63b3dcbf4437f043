"""Dataset throughput: windows per second through render -> frames shard -> LeRobot export.

Plans and executes a few expert episodes once (not timed), then, on one core
and in one process, times for each image size (the default preset's 128x128
and the paper's 224x224):

* render only: both cameras from the recorded states (the physical limit here);
* render stage: render + the frames shard (PNG + safetensors) per episode;
* export stage: LeRobot ``add_frame`` / ``save_episode`` / ``finalize`` with
  AV1 video encoding, plus the exact stats;

and prints windows per second per core for each, the end-to-end rate, the
on-disk size per 1,000 windows and the projected time of the paper's 39,200
windows here (the render stage spread over the cores, the export serial).
Run with ``python -m benchmarks.bench_dataset``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.data.frames import read_frames_shard, write_frames_shard
from pipeline.data.lerobot_export import export_dataset
from pipeline.data.windows import build_windows
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.compiler import compile_stage
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.stage import write_stage
from pipeline.sim.expert import ExecutionOptions, execute_plan
from pipeline.sim.replay import render_states
from pipeline.sim.synthesis import plan_for

PAPER_WINDOWS = 39_200
EPISODES = (("grasp_bottle", 7), ("water_plant", 300_001), ("store_block", 400_002))


def episodes(workdir: Path) -> list[tuple[str, Path, dict]]:
    """(name, stage path, rollout arrays) of the benchmark's kept expert episodes."""
    out = []
    for task, seed in EPISODES:
        layout = layout_for_seed(task, seed)
        stage = write_stage(layout, workdir / f"{task}_{seed}" / "scene")
        plan, error, _ = plan_for(layout, DEFAULT_PARAMS, None)
        if error is not None:
            print(f"  skip {task}/{seed}: {error}")
            continue
        rollout = execute_plan(compile_stage(stage, offscreen=(64, 64)), plan, ExecutionOptions())
        if rollout.kept:
            out.append((f"{task}/{seed}", stage, rollout.arrays))
    return out


def measure(eps, size: int, workdir: Path) -> dict[str, float]:
    """Seconds of each step over all episodes at ``size`` x ``size``; n windows."""
    folders, n, render_s, shard_s = write_frames(eps, size, workdir)
    t0 = time.perf_counter()
    shards = [read_frames_shard(f) for f in folders]
    report = export_dataset(shards, workdir / f"ds{size}", repo_id="bench/uam", progress=False)
    export_s = time.perf_counter() - t0
    return {
        "n": n,
        "render": render_s,
        "shard": shard_s,
        "export": export_s,
        "bytes": report.n_bytes,
    }


def write_frames(eps, size: int, workdir: Path) -> tuple[list[Path], int, float, float]:
    """The episodes' frame shards at ``size`` x ``size`` under ``workdir``: (their folders,
    windows, seconds rendering, seconds rendering and writing)."""
    render_s = shard_s = 0.0
    folders, n = [], 0
    for name, stage, arrays in eps:
        windows = build_windows(arrays, name=name)
        model = compile_stage(stage, offscreen=(size, size)).model
        qpos = np.asarray(arrays["qpos"])[windows.record_index]
        t0 = time.perf_counter()
        base, wrist = render_states(model, qpos, size, size, "fast")
        t1 = time.perf_counter()
        folder = workdir / f"frames{size}" / name.replace("/", "_")
        folder.mkdir(parents=True)
        task, seed = name.split("/")
        meta = {
            "task": task,
            "seed": int(seed),
            "instruction": f"do {task}",
            "width": size,
            "height": size,
            "preset": "fast",
        }
        write_frames_shard(folder, windows, base, wrist, meta)
        render_s += t1 - t0
        shard_s += time.perf_counter() - t0
        folders.append(folder)
        n += len(windows)
    return folders, n, render_s, shard_s


def main() -> None:
    cores = os.cpu_count() or 1
    workdir = Path(tempfile.mkdtemp(prefix="bench_dataset_"))
    try:
        eps = episodes(workdir)
        measure(eps[:1], 32, workdir / "warmup")  # first-use costs (codecs, lazy imports)
        print(f"{len(eps)} expert episodes; rates are windows/s on one core")
        for size in (128, 224):
            m = measure(eps, size, workdir)
            n = m["n"]
            end = m["shard"] + m["export"]
            print(f"{size}x{size}: {n} windows")
            print(f"  render only         {n / m['render']:8.1f} windows/s")
            print(f"  render stage        {n / m['shard']:8.1f} windows/s (render + PNG shard)")
            print(f"  export stage        {n / m['export']:8.1f} windows/s (LeRobot + AV1 + stats)")
            print(
                f"  end to end          {n / end:8.1f} windows/s = "
                f"{m['render'] / end:.2f} of the render-only rate"
            )
            print(f"  dataset on disk     {m['bytes'] / 1e6 / n * 1000:8.2f} MB per 1000 windows")
            # the render stage fans out over the cores; the export is one LeRobot writer
            minutes = PAPER_WINDOWS / n * (m["shard"] / cores + m["export"]) / 60
            print(
                f"  {PAPER_WINDOWS} windows, render on {cores} cores + export: "
                f"{minutes:.1f} min (projected)"
            )
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
