"""The aggregate stage's library call: ``aggregate.rounds`` rounds of closed-loop aggregation.

Round r (1-based), under ``<paths.aggregate>/round<r>/``:

1. ``rollouts/<skill>/<seed>/``: the last policy (round 0: the train stage's) rolled
   out and relabelled on the round's fresh seeds (:mod:`.rollouts`, sharded and
   resumable, run on the executor), with ``index.json``;
2. ``dataset/``: the previous dataset plus the kept rollouts (:mod:`.dataset`);
3. ``features/``: the frozen vision features of the appended rows only, a store that
   extends the chain before it (:func:`pipeline.train.features.build_feature_store`);
4. ``policy/``: the policy retrained from scratch on the whole union with the ``train``
   group's recipe (:func:`pipeline.train.stage.train_stage`), so a round costs one
   training run whatever the data size and the normalisation is the union's.

``<paths.deployed_policy>/`` receives the last round's ``final/`` checkpoint and its
dataset's ``stats.json`` (with 0 rounds, the train stage's, and the expert dataset's):
what the bundle ships.  ``<paths.aggregate>/rounds.json`` and ``rounds.png`` show the
rollouts' success (the previous round's policy on fresh training scenes) per round.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.aggregate.dataset import append_round
from pipeline.aggregate.rollouts import ROLLOUT_CODE, condition_of, run_rollout
from pipeline.config import to_dict
from pipeline.data.frames import read_frames_shard
from pipeline.data.stats import STATS_PATH
from pipeline.infra.atomic import replace_dir, write_json
from pipeline.infra.shards import (
    ShardJob,
    code_fingerprint,
    collect_shards,
    crash_entry,
    forced_rebuild,
    shard_hash,
)
from pipeline.train.layout import DEPLOYED_STATS, FINAL_DIR

if TYPE_CHECKING:  # annotations only
    from pipeline.config.schema import (
        AggregateConfig,
        PolicyConfig,
        RenderConfig,
        RuntimeConfig,
        TrainConfig,
    )

ROUNDS_FILE = "rounds.json"
ROUND_MARKER = "round.json"  # in round<r>/, written last: the round's key and summary
# what a round's dataset, features and policy depend on besides their inputs
ROUND_CODE = (
    "pipeline/aggregate/dataset.py",
    "pipeline/aggregate/stage.py",
    "pipeline/data",
    "pipeline/policy",
    "pipeline/train",
)


@dataclass(frozen=True)
class RoundRecipe:
    """What every round reads besides its paths: the rollouts' settings (the ``aggregate``
    group, the skills, the ``runtime`` group, the render settings) and the retraining's
    (the ``train`` and ``policy`` groups, the dataset's ``repo_id`` and video codec)."""

    aggregate: AggregateConfig
    skills: tuple[str, ...]
    runtime: RuntimeConfig
    render: RenderConfig
    train: TrainConfig
    policy: PolicyConfig
    repo_id: str
    vcodec: str


def round_dir(root: Path, r: int) -> Path:
    return Path(root) / f"round{r}"


def rollout_jobs(recipe: RoundRecipe, r: int, root: Path, policy_dir: Path) -> list[ShardJob]:
    """One shard job per (skill, seed) of round ``r`` (module doc), skill by skill."""
    agg, fingerprint = recipe.aggregate, code_fingerprint(ROLLOUT_CODE)
    sha = _policy_sha(policy_dir)
    every = agg.replan_check_every
    jobs = []
    for skill in recipe.skills:
        for j, seed in enumerate(agg.seeds(r)):
            inputs = {
                "round": r,
                "skill": skill,
                "seed": int(seed),
                "condition": condition_of(seed, agg.conditions),
                "method": agg.method,
                "runtime": to_dict(recipe.runtime),
                "policy": str(policy_dir),
                "policy_sha": sha,
                "width": recipe.render.width,
                "height": recipe.render.height,
                "preset": recipe.render.preset,
                "timeout": float(agg.timeout),
                "replan_check": bool(every) and j % every == 0,
            }
            digest = shard_hash(inputs, fingerprint, ignore=("policy",))
            jobs.append(ShardJob(str(root), f"{skill}/{seed}", digest, inputs, run_rollout))
    return jobs


def crashed_rollout(job: ShardJob, reason: str) -> dict:
    """The index entry of a rollout that crashed or timed out: counted, nothing kept."""
    return crash_entry(
        job,
        ("skill", "seed", "condition"),
        instruction="",
        success=False,
        reason=f"crashed: {reason}",
        collision=False,
        unrecoverable=None,
        duration=0.0,
        n_recorded=0,
        n_windows=0,
        crashed=True,
    )


def _policy_sha(policy_dir: Path) -> str:
    """sha256 of a checkpoint's files (names and bytes): the rollouts' cache key."""
    h = hashlib.sha256()
    for f in sorted(p for p in Path(policy_dir).rglob("*") if p.is_file()):
        h.update(f.relative_to(policy_dir).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def round_summary(records: list[dict]) -> dict:
    """Counts of one round's rollouts: success overall and per skill, ends, windows, replans."""
    n = len(records)
    out = {
        "rollouts": n,
        "successes": sum(r["success"] for r in records),
        "collisions": sum(r["collision"] for r in records),
        "unrecoverable": sum(r["unrecoverable"] is not None for r in records),
        "windows": sum(r["n_windows"] for r in records),
        "dropped_windows": sum(r["n_recorded"] - r["n_windows"] for r in records),
        "crashed": sum(bool(r.get("crashed")) for r in records),
    }
    out["success_rate"] = round(out["successes"] / max(n, 1), 4)
    by_skill: dict[str, list[bool]] = {}
    for r in records:
        by_skill.setdefault(r["skill"], []).append(bool(r["success"]))
    out["by_skill"] = {k: [sum(v), len(v)] for k, v in by_skill.items()}
    tried = [r["replan"] for r in records if r.get("replan")]
    checks = [c for c in tried if "pos_m" in c]
    out["replan_failed"] = len(tried) - len(checks)  # no plan from the visited state
    if checks:
        out["replan_checks"] = len(checks)
        for key in ("pos_m", "joint_rad", "grip_agree"):
            vals = np.array([c[key] for c in checks])
            out[f"replan_{key}_p50"] = round(float(np.median(vals)), 4)
            out[f"replan_{key}_mean"] = round(float(vals.mean()), 4)
    return out


def aggregate_stage(
    recipe: RoundRecipe,
    *,
    policy: str | Path,
    dataset: str | Path,
    features: str | Path,
    out: str | Path,
    deployed: str | Path,
    executor,
    tracker=None,
) -> dict:
    """Run every round (module doc) from the final checkpoint ``policy``, its training
    ``dataset`` and that dataset's feature store ``features``, into ``out``; deploy the last
    policy to ``deployed``.  The stage's flat metrics."""
    root, deployed = Path(out), Path(deployed)
    root.mkdir(parents=True, exist_ok=True)
    final, dataset = Path(policy), Path(dataset)
    stores = [Path(features)]
    key = _start_key(final, dataset, stores[0])
    n_rounds = recipe.aggregate.rounds
    rounds, metrics = [], {"rounds": n_rounds}
    for r in range(1, n_rounds + 1):
        summary, cache, key = _one_round(
            recipe, r, root, final, dataset, stores, key, executor, tracker
        )
        rdir = round_dir(root, r)
        final, dataset = rdir / "policy" / FINAL_DIR, rdir / "dataset"
        stores.append(rdir / "features")
        rounds.append(summary)
        figures = {**summary, **cache}
        metrics.update({f"round{r}_{k}": v for k, v in figures.items() if _scalar(v)})
    kept = {round_dir(root, r).name for r in range(1, n_rounds + 1)}
    for stale in sorted(root.glob("round*")):  # rounds a smaller `rounds` no longer runs
        if stale.is_dir() and stale.name[5:].isdigit() and stale.name not in kept:
            shutil.rmtree(stale)
    write_json(root / ROUNDS_FILE, {"rounds": rounds})
    if rounds:
        _plot_rounds(rounds, root / "rounds.png")
    _deploy(final, dataset, deployed, len(rounds))
    return metrics


def _scalar(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _start_key(policy_dir: Path, dataset: Path, store: Path) -> str:
    """What round 1 starts from: the train stage's policy, the dataset and its features."""
    from pipeline.train.features import dataset_identity, read_meta, store_id  # lazy: loads torch

    inputs = {
        "policy": _policy_sha(policy_dir),
        "dataset": dataset_identity(dataset),
        "features": store_id(read_meta(store)),
    }
    return shard_hash(inputs, "")


def _reused(rdir: Path, key: str) -> dict | None:
    """The summary of a round already built with ``key`` (dataset, features, policy kept)."""
    path = rdir / ROUND_MARKER
    try:
        marker = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
    except ValueError:
        marker = None
    parts = ("dataset", "features", f"policy/{FINAL_DIR}")
    if marker is None or marker.get("key") != key or not all((rdir / p).is_dir() for p in parts):
        return None
    return dict(marker["summary"])


def _one_round(recipe, r, root, policy_dir, dataset, stores, prev_key, executor, tracker):
    """Round ``r`` (module doc): its summary, what this run built or reused of it (the
    metrics' ``built``, ``cached``, ``reused``: never in ``rounds.json``, which holds the
    same bytes whatever the cache held) and its key.  A round whose rollouts, inputs,
    settings and code are those it was built with is reused whole, not rebuilt, unless
    ``dvc repro --force`` (or ``$UAM_REBUILD_SHARDS``) asks for the rollouts again."""
    from pipeline.train.features import features_stage  # lazy: loads torch
    from pipeline.train.stage import train_stage  # lazy: loads torch

    rdir = round_dir(root, r)
    rollouts = rdir / "rollouts"
    jobs = rollout_jobs(recipe, r, rollouts, policy_dir)
    desc = f"aggregate round {r}"
    index, built, cached, _ = collect_shards(
        jobs, rollouts, executor, crashed_rollout, desc=desc, key="rollouts"
    )
    records = [{k: v for k, v in e.items() if k != "key"} for e in index]
    key = shard_hash(
        {
            "round": r,
            "previous": prev_key,
            "rollouts": [j.hash for j in jobs],
            "train": to_dict(recipe.train),
            "policy": to_dict(recipe.policy),
            "repo_id": recipe.repo_id,
            "vcodec": recipe.vcodec,
        },
        code_fingerprint(ROUND_CODE),
    )
    summary = None if forced_rebuild(desc) else _reused(rdir, key)
    if summary is not None:
        return summary, {"built": built, "cached": cached, "reused": 1}, key
    (rdir / ROUND_MARKER).unlink(missing_ok=True)  # rebuilt below; written back when whole
    shards = [read_frames_shard(rollouts / e["key"]) for e in index if e["n_windows"]]
    if not shards:
        raise RuntimeError(
            f"aggregate round {r}: no rollout kept a window ({len(jobs)} rolled out)"
        )
    repo_id, union = recipe.repo_id, str(rdir / "dataset")
    figures = append_round(
        dataset, shards, rdir / "dataset", repo_id=repo_id, round_index=r, vcodec=recipe.vcodec
    )
    features_stage(
        union, rdir / "features", repo_id=repo_id, policy_cfg=recipe.policy, extends=list(stores)
    )
    trained = train_stage(
        union,
        rdir / "policy",
        repo_id=repo_id,
        train_cfg=recipe.train,
        policy_cfg=recipe.policy,
        tracker=tracker,
        features=[*stores, rdir / "features"],
    )
    summary = {"round": r, **round_summary(records), **figures}
    kept = (
        "loss_end",
        "offline_pos_l2_m",
        "offline_near_pos_l2_m",
        "offline_grip_event_recall",
        "offline_near_grip_event_recall",
        "n_train_episodes",
        "n_heldout_episodes",
    )
    summary.update({k: trained[k] for k in kept if k in trained})
    write_json(rdir / ROUND_MARKER, {"key": key, "summary": summary})
    return _reused(rdir, key), {"built": built, "cached": cached, "reused": 0}, key


def _deploy(final: Path, dataset: Path, out: Path, n_rounds: int) -> None:
    """``out``/final (the checkpoint) and ``out``/stats.json (its dataset's), atomically."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.tmp-{uuid.uuid4().hex[:8]}"
    try:
        shutil.copytree(final, tmp / "final")
        shutil.copy2(dataset / STATS_PATH, tmp / DEPLOYED_STATS)
        write_json(tmp / "deployed.json", {"rounds": n_rounds, "dataset": str(dataset)})
        replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _plot_rounds(rounds: list[dict], path: Path) -> None:
    """Success of each round's rollouts (the previous round's policy), per skill."""
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

    skills = sorted({k for r in rounds for k in r["by_skill"]})  # as rounds.json has them
    fig, ax = plt.subplots(figsize=(6.5, 3.2))
    width = 0.8 / max(len(rounds), 1)
    for i, r in enumerate(rounds):
        rates = [
            r["by_skill"].get(s, [0, 1])[0] / max(r["by_skill"].get(s, [0, 1])[1], 1)
            for s in skills
        ]
        ax.bar(
            np.arange(len(skills)) + i * width,
            rates,
            width,
            label=f"round {r['round']}: policy {r['round'] - 1}",
        )
    ax.set_xticks(np.arange(len(skills)) + 0.4 - width / 2, skills, rotation=20, fontsize=7)
    ax.set_ylabel("rollout success")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
