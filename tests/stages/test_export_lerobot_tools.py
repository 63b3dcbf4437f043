"""LeRobot's own dataset tools (``lerobot-edit-dataset``) on the smoke export, and each result
loaded back with stock LeRobot: info, delete_episodes, split, merge and recompute_stats.

``info`` runs the installed command; the others run its entry function in this process with
the same command line (``sys.argv``), which saves the 8 s import of a fresh process each.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.config import load_config
from pipeline.data.encoding import chunk_from_stock
from pipeline.data.lerobot_read import chunk_of, load_dataset
from pipeline.policy.processor import ChunkProcessor

SMOKE = load_config(["preset=smoke"])
REPO = SMOKE.dataset.repo_id
EDIT = Path(sys.executable).with_name("lerobot-edit-dataset")


def edit_command(tmp: Path, *args: str) -> str:
    """Run the ``lerobot-edit-dataset`` command offline (its home in ``tmp``); its output."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_LEROBOT_HOME": str(tmp / "home")}
    p = subprocess.run(
        [str(EDIT), *args], capture_output=True, text=True, env=env, timeout=300, check=False
    )
    assert p.returncode == 0, f"{args}:\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p.stdout + p.stderr


def edit(monkeypatch, *args: str) -> None:
    """``lerobot-edit-dataset ARGS`` in this process (module doc); every output has a root."""
    from lerobot.scripts import lerobot_edit_dataset

    monkeypatch.setattr(sys, "argv", [str(EDIT), *args])
    lerobot_edit_dataset.edit_dataset()


def check_loads(root: Path, n_episodes: int) -> None:
    """Stock LeRobot loads ``root``; its chunk (stored flat) is the stock action re-anchored."""
    ds = load_dataset(root, REPO, chunk=True)
    assert ds.num_episodes == n_episodes
    for i in (0, len(ds) - 1):
        s = ds[i]
        again = chunk_from_stock(
            s[C.ACTION].numpy(), s[C.ANCHOR_POSE].numpy(), s[C.OBS_STATE].numpy()
        )
        assert np.array_equal(chunk_of(s[C.TARGET_CHUNK].numpy()), again), (root, i)
        assert s[C.OBS_IMAGE_BASE].shape[0] == 3


@pytest.fixture(scope="module")
def source(smoke_run, tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("tools") / "src"
    shutil.copytree(smoke_run.root / SMOKE.paths.dataset, src)
    return src


def test_info(source, tmp_path):
    out = edit_command(tmp_path, f"--repo_id={REPO}", f"--root={source}", "--operation.type=info")
    total = json.loads((source / "meta" / "info.json").read_text())["total_frames"]
    assert f"Total frame(Actual Count): {total}({total})" in out


def test_delete_episodes_then_the_exact_stats_back(source, tmp_path, monkeypatch):
    out = tmp_path / "deleted"
    edit(
        monkeypatch,
        f"--repo_id={REPO}",
        f"--root={source}",
        "--new_repo_id=local/deleted",
        f"--new_root={out}",
        "--operation.type=delete_episodes",
        "--operation.episode_indices=[0]",
    )
    n = json.loads((source / "meta" / "info.json").read_text())["total_episodes"]
    check_loads(out, n - 1)
    with pytest.raises(ValueError, match="uam-stats"):  # the tool dropped the per-action stats
        ChunkProcessor.from_dataset(out)
    from pipeline.cli.stats import main

    assert main([str(out)]) == 0
    chunk = chunk_of(
        np.stack(load_dataset(out, REPO).hf_dataset.with_format("numpy")[:][C.TARGET_CHUNK])
    )
    pad = np.stack(load_dataset(out, REPO).hf_dataset.with_format("numpy")[:][C.TARGET_CHUNK_PAD])
    proc = ChunkProcessor.from_dataset(out)
    valid = chunk[~pad.astype(bool)].astype(np.float64)
    assert np.array_equal(proc.chunk_q99, np.quantile(valid, 0.99, axis=0))


def test_split_then_merge(source, tmp_path, monkeypatch):
    edit(
        monkeypatch,
        f"--repo_id={REPO}",
        f"--root={source}",
        f"--new_root={tmp_path / 'split'}",
        "--operation.type=split",
        '--operation.splits={"train": 0.5, "val": 0.5}',
    )
    parts = [tmp_path / "split" / name for name in ("train", "val")]
    counts = [json.loads((p / "meta" / "info.json").read_text())["total_episodes"] for p in parts]
    for part, n in zip(parts, counts, strict=True):
        check_loads(part, n)
    merged = tmp_path / "merged"
    edit(
        monkeypatch,
        "--new_repo_id=local/merged",
        f"--new_root={merged}",
        "--operation.type=merge",
        '--operation.repo_ids=["local/train", "local/val"]',
        f'--operation.roots=["{parts[0]}", "{parts[1]}"]',
    )
    check_loads(merged, sum(counts))


def test_recompute_stats(source, tmp_path, monkeypatch):
    root = tmp_path / "restats"
    shutil.copytree(source, root)
    edit(
        monkeypatch,
        f"--repo_id={REPO}",
        f"--root={root}",
        f"--new_root={tmp_path / 'recomputed'}",
        "--operation.type=recompute_stats",
    )
    recomputed = tmp_path / "recomputed"
    n = json.loads((source / "meta" / "info.json").read_text())["total_episodes"]
    check_loads(recomputed, n)
    stats = json.loads((recomputed / "meta" / "stats.json").read_text())
    assert len(stats[C.TARGET_CHUNK]["mean"]) == C.CHUNK_LEN * C.ACTION_DIM


DIFFUSION_ARGS = (  # a CPU-sized stock diffusion policy (docs/stock_lerobot.md), two steps
    "--policy.type=diffusion", "--policy.device=cpu", "--policy.push_to_hub=false",
    "--policy.pretrained_backbone_weights=null", "--policy.use_group_norm=true",
    "--policy.crop_shape=null", "--policy.n_obs_steps=2", "--policy.horizon=8",
    "--policy.n_action_steps=4", "--policy.down_dims=[16,32]", "--policy.kernel_size=3",
    "--policy.diffusion_step_embed_dim=16", "--policy.num_train_timesteps=10",
    "--policy.spatial_softmax_num_keypoints=8", "--dataset.video_backend=pyav",
    "--batch_size=4", "--steps=2", "--save_freq=2", "--log_freq=1", "--num_workers=0",
    "--wandb.enable=false", "--seed=0",
)  # fmt: skip


def test_stock_diffusion_policy_trains_on_the_smoke_export(source, tmp_path):
    """``lerobot-train --policy.type=diffusion`` (LeRobot's ``diffusion`` extra, installed
    with the project): 2 CPU steps, then the checkpoint loads as a stock policy."""
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

    out = tmp_path / "diffusion"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-train")),
        *DIFFUSION_ARGS,
        f"--dataset.repo_id={REPO}",
        f"--dataset.root={source}",
        f"--output_dir={out}",
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "WANDB_MODE": "disabled"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    model = out / "checkpoints" / "000002" / "pretrained_model"
    policy = DiffusionPolicy.from_pretrained(model)
    assert set(policy.config.input_features) == {C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST, C.OBS_STATE}
    assert policy.config.output_features[C.ACTION].shape == (8,)
