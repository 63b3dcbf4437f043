"""Replay kept rollouts and render the base and wrist cameras at every window (paper, Sec. IV).

The render stage's library call.  :func:`render_episode` is a pure function
from one episode spec (its rollout record, its USD stage, the image size and
render preset) to one shard ``<root>/<skill>/<seed>/``: it builds the
episode's windows (:func:`pipeline.data.windows.build_windows`), compiles the
scene, sets the *recorded* physical state of each window time (the whole
``qpos``: robot, arm, fingers and every free object) and renders both cameras
from exactly that state with :class:`~.render.MultiViewRenderer`, then writes
images and windows with :func:`pipeline.data.frames.write_frames_shard`.
Nothing is re-simulated, so the images are the rollout's own states.

Workers: each shard runs in an executor worker (a local process pool, or
Ray), and a worker keeps one renderer at a time (the GL context is tied to the
compiled scene, so it is rebuilt per episode and closed after it).  Shards
are cached by the hash of the rollout, the render settings and the code.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from pipeline import constants as C
from pipeline.data.frames import read_frames_shard, write_frames_shard
from pipeline.data.windows import build_windows
from pipeline.infra.atomic import write_json, write_with
from pipeline.infra.executor import Executor
from pipeline.infra.shards import (
    TIMING,
    ShardJob,
    code_fingerprint,
    content_digest,
    read_index,
    run_shards,
    shard_hash,
)
from pipeline.mj import mujoco
from pipeline.scene.batch import INDEX_FILE
from pipeline.scene.compiler import compile_stage
from pipeline.sim.render import MultiViewRenderer
from pipeline.sim.rollouts import ROLLOUT_CODE, ShardSetReport
from pipeline.sim.synthesis import load_record

PREVIEW_FILE = "preview.png"  # a contact sheet of the first episode of every skill
LABEL_BAND_PX = 14  # the contact sheet's label band above each episode's row
# The code a rendered shard depends on (dvc.yaml lists the same paths as the render deps).
FRAMES_CODE = (
    *ROLLOUT_CODE,
    "pipeline/sim/render.py",
    "pipeline/sim/replay.py",
    *(f"pipeline/data/{m}.py" for m in ("encoding", "windows", "frames")),
)


class FrameSetReport(ShardSetReport):
    """What one render stage run did (a :class:`ShardSetReport` of rendered episodes)."""

    @property
    def n_windows(self) -> int:
        return sum(e["n_windows"] for e in self.index)


def render_states(model, qpos: np.ndarray, width: int, height: int, preset: str):
    """(base, wrist) uint8 arrays (n, H, W, 3) rendered from each row of ``qpos``."""
    data = mujoco.MjData(model)
    base, wrist = [], []
    with MultiViewRenderer(model, width, height, preset) as renderer:
        for row in qpos:
            data.qpos[:] = row
            images = renderer.render(data)
            base.append(images[C.CAMERA_BASE])
            wrist.append(images[C.CAMERA_WRIST])
    return np.stack(base), np.stack(wrist)


def render_episode(folder: Path, inputs: Mapping) -> dict:
    """Render one kept rollout's windows into the shard ``folder`` (module doc)."""
    name = f"{inputs['task']}/{inputs['seed']}"
    meta, record = load_record(Path(inputs["rollout"]))
    if (meta["task"], int(meta["seed"])) != (inputs["task"], int(inputs["seed"])):
        raise ValueError(f"{name}: rollout file holds {meta['task']}/{meta['seed']}")
    if "qpos" not in record:
        raise ValueError(f"{name}: rollout record has no field 'qpos'")
    windows = build_windows(record, name=name)
    width, height = inputs["width"], inputs["height"]
    scene = compile_stage(Path(inputs["stage"]), offscreen=(width, height))
    qpos = np.asarray(record["qpos"], dtype=float)[windows.record_index]
    if qpos.shape[1] != scene.model.nq:
        raise ValueError(
            f"{name}: qpos has {qpos.shape[1]} columns, the scene has {scene.model.nq}"
        )
    t0 = time.perf_counter()
    base, wrist = render_states(scene.model, qpos, width, height, inputs["preset"])
    render_s = time.perf_counter() - t0
    shard_meta = {
        "task": inputs["task"],
        "seed": int(inputs["seed"]),
        "instruction": meta["instruction"],
        "width": width,
        "height": height,
        "preset": inputs["preset"],
    }
    record_out = dict(write_frames_shard(folder, windows, base, wrist, shard_meta))
    return {**record_out, "n_windows": len(windows), TIMING: {"render_s": round(render_s, 4)}}


def frame_jobs(
    rollout_index: list[dict], rollouts_root: Path, root: Path, render
) -> list[ShardJob]:
    """One shard job per kept rollout of the plan stage's index, in its order."""
    fingerprint = code_fingerprint(FRAMES_CODE)
    jobs = []
    for entry in rollout_index:
        if not entry["kept"]:
            continue
        marker = json.loads((Path(rollouts_root) / entry["key"] / "shard.json").read_text())
        inputs = {
            "task": entry["task"],
            "seed": int(entry["seed"]),
            "rollout": str(Path(rollouts_root) / entry["key"] / entry["file"]),
            "rollout_hash": content_digest(marker),  # the rollout's files, not its inputs
            "stage": marker["inputs"]["stage"],
            "width": render.width,
            "height": render.height,
            "preset": render.preset,
        }
        digest = shard_hash(inputs, fingerprint, ignore=("rollout", "stage"))  # not locations
        jobs.append(ShardJob(str(root), entry["key"], digest, inputs, render_episode))
    return jobs


def load_rollout_index(rollouts_root: Path) -> list[dict]:
    """The plan stage's index, with a clear error when the stage has not run."""
    return read_index(rollouts_root, "episodes", "plan")


def build_frame_set(rollouts_root: Path, root: Path, render, executor: Executor) -> FrameSetReport:
    """Render (or reuse) every kept rollout under ``rollouts_root`` into ``root``."""
    t0 = time.perf_counter()
    root = Path(root)
    jobs = frame_jobs(load_rollout_index(rollouts_root), rollouts_root, root, render)
    run = run_shards(jobs, root, executor, "render", [INDEX_FILE, PREVIEW_FILE])
    firsts = {j.inputs["task"]: j.key for j in reversed(jobs)}  # first episode of each skill
    contact_sheet(
        [read_frames_shard(root / k) for k in reversed(firsts.values())], root / PREVIEW_FILE
    )
    index = [
        {
            "key": j.key,
            "task": j.inputs["task"],
            "seed": j.inputs["seed"],
            "hash": j.hash,
            **m["result"],
        }
        for j, m in zip(jobs, run.markers, strict=True)
    ]
    write_json(root / INDEX_FILE, {"episodes": index})
    seconds = time.perf_counter() - t0
    return FrameSetReport(
        index, run.built, run.cached, run.pruned, seconds, run.timings, run.repaired
    )


def contact_sheet(shards, path: Path, per_episode: int = 4) -> Path:
    """A PNG grid to look at: per episode a dark band with its name, then a row of
    ``per_episode`` windows, base | wrist each (the label never covers a frame)."""
    if not shards:
        raise ValueError("contact_sheet: no episodes to show")
    parts = []
    for shard in shards:
        n = len(shard)
        picks = np.unique(np.linspace(0, n - 1, per_episode).round().astype(int))
        cells = [np.concatenate(shard.images(int(i)), axis=1) for i in picks]
        cells += [np.zeros_like(cells[0])] * (per_episode - len(cells))
        row = np.concatenate(cells, axis=1)
        band = Image.new("RGB", (row.shape[1], LABEL_BAND_PX), (24, 24, 24))
        ImageDraw.Draw(band).text((4, 2), shard.name, fill=(255, 230, 0))
        parts += [np.asarray(band), row]
    sheet = Image.fromarray(np.concatenate(parts, axis=0))
    return write_with(Path(path), lambda tmp: sheet.save(tmp, format="PNG"))
