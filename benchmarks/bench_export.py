"""Export throughput side by side: this tree's LeRobot export against a reference commit's.

The same frame shards (``--frames``: a render stage's ``data/frames``, its first
``--episodes`` with the skills interleaved as the export stage takes them; by default
:mod:`benchmarks.bench_dataset`'s expert episodes rendered at 128x128) are exported by this
tree's ``export_dataset`` and by the one of ``--ref`` (default fe87c5f, issue 20's baseline;
checked out in a temporary ``git worktree``), each in a fresh process with LeRobot's import
untimed, the two taking turns ``--repeat`` times.  Prints windows per second, the cores
each kept busy (CPU seconds over wall seconds: the video encoder has threads of its own)
and the ratio of the medians.  Run with ``python -m benchmarks.bench_export``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from pipeline.infra.blas import pin_blas

REPO = Path(__file__).resolve().parent.parent
CHILD = """
import importlib, json, os, sys, time
importlib.import_module("lerobot.datasets.lerobot_dataset")
from pipeline.data.lerobot_export import export_dataset
paths, out = json.loads(sys.argv[1]), sys.argv[2]
c0, t0 = os.times(), time.perf_counter()
r = export_dataset(paths, out, repo_id="bench/uam", progress=False)
c1, wall = os.times(), time.perf_counter() - t0
cpu = c1.user - c0.user + c1.system - c0.system
print(json.dumps({"windows": r.n_windows, "wall": wall, "cpu": cpu}))
"""


def frame_folders(frames: Path | None, n: int, workdir: Path) -> list[str]:
    """The shard folders to export (module doc)."""
    if frames is None:
        from benchmarks.bench_dataset import episodes, write_frames

        return [str(f) for f in write_frames(episodes(workdir), 128, workdir)[0]]
    from pipeline.data.frames import load_frame_index, read_frames_shard
    from pipeline.data.lerobot_export import round_robin

    shards = round_robin([read_frames_shard(frames / e["key"]) for e in load_frame_index(frames)])
    return [str(s.folder) for s in shards[:n]]


def export_once(tree: Path, folders: list[str], out: Path) -> dict:
    """One export by the code of ``tree`` in a fresh process; its windows, wall and CPU s."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-c", CHILD, json.dumps(folders), str(out)]
    p = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"the export of {tree} failed:\n{p.stderr[-3000:]}")
    shutil.rmtree(out)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=Path, default=None)
    ap.add_argument("--episodes", type=int, default=48)
    ap.add_argument("--ref", default="fe87c5f")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    pin_blas()  # the stages' BLAS variables, which the exports inherit
    workdir = Path(tempfile.mkdtemp(prefix="bench_export_"))
    ref = workdir / "ref"
    try:
        add = ["git", "-C", str(REPO), "worktree", "add", "-q", "--detach", str(ref), args.ref]
        subprocess.run(add, check=True)
        folders = frame_folders(args.frames, args.episodes, workdir)
        runs: dict[str, list[dict]] = {"this tree": [], args.ref: []}
        for _ in range(args.repeat):
            runs["this tree"].append(export_once(REPO, folders, workdir / "out"))
            runs[args.ref].append(export_once(ref, folders, workdir / "out"))
        n = runs["this tree"][0]["windows"]
        print(f"{len(folders)} episodes, {n} windows, {args.repeat} exports each")
        rate = {}
        for name, rs in runs.items():
            rate[name] = statistics.median(r["windows"] / r["wall"] for r in rs)
            cores = statistics.median(r["cpu"] / r["wall"] for r in rs)
            print(f"  {name:<10} {rate[name]:7.1f} windows/s  ({cores:.2f} cores busy)")
        print(f"  this tree / {args.ref}: {rate['this tree'] / rate[args.ref]:.2f}x")
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(ref)])
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
