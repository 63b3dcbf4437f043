"""DVC stage ``bundle``: the deployable runtime bundle of the trained policy.

Reads ``<paths.deployed_policy>/final/`` (the checkpoint the aggregate stage deploys: the last
aggregation round's, or the train stage's with no round; its optimizer state is left out), its
dataset's ``stats.json`` and the mission scenes' Scene Graphs (``<paths.missions>/index.json``
names them; the bundle carries them under ``scene_graphs/``); writes ``<paths.bundle>/``
(policy + processor, stats, the UAM's MJCF and parameters, the ``runtime`` group as JSON, a
manifest with the commit, versions and the sha256 of every file;
:mod:`pipeline.runtime.bundle.core`) and its deterministic tar ``<paths.bundle>.tar``, then
loads the tar back as the robot would (hashes, versions, the policy itself).  Metrics: files,
bytes, tar bytes, verification time, the manifest's sha256 (an MLflow artifact).

    python -m stages.bundle                      # reads params.yaml (what dvc repro runs)
    python -m stages.bundle preset=smoke
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

from pipeline.config import config_hash, to_dict
from pipeline.infra.tracking import git_commit
from pipeline.infra.workflow import gated, stage_main
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.bundle.core import build_bundle, indexed_scene_graphs, load_bundle, write_tar
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.train.checkpoint import TRAINING_ONLY_FILES
from pipeline.train.stage import DEPLOYED_STATS, FINAL_DIR

STAGE = "bundle"
PARAMS = ("runtime", "robot")  # config keys read (dvc.yaml params: their leaf keys)
HEADLINE = ("tar_bytes",)  # metrics/headline/bundle.json (dvc metrics show)
CODE = (  # library code (dvc.yaml: the same deps)
    "pipeline/constants.py",
    "pipeline/mj.py",
    "pipeline/robot",
    "pipeline/data",
    "pipeline/policy",
    "pipeline/train",
    "pipeline/runtime/bundle",
)
ROBOTS = {"uam": DEFAULT_PARAMS}  # robot.name -> its parameters


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    deployed = cfg.paths.deployed_policy  # the aggregate stage's: the last round's policy
    return gated(
        cfg, [f"{deployed}/{FINAL_DIR}", f"{deployed}/{DEPLOYED_STATS}", cfg.paths.missions]
    )


def outputs(cfg) -> list[str]:
    """Data this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.bundle, f"{cfg.paths.bundle}.tar"]


def run(cfg, tracker) -> dict:
    """Build, pack and verify the bundle; return its figures."""
    policy, stats, missions, _gate = inputs(cfg)
    graphs = indexed_scene_graphs(missions)
    out, tar = (Path(p) for p in outputs(cfg))
    commit = git_commit(Path.cwd())  # "unknown" outside a git checkout: recorded as null
    manifest = build_bundle(
        out,
        policy_dir=policy,
        stats_path=stats,
        runtime=to_dict(cfg.runtime),
        params=ROBOTS[cfg.robot.name],
        scene_graphs=graphs,
        extra_info={"config_hash": config_hash(cfg), "preset": cfg.preset},
        commit=None if commit == "unknown" else commit,
        leave_out=TRAINING_ONLY_FILES,
    )
    write_tar(out, tar)
    t0 = time.perf_counter()
    with load_bundle(tar) as bundle:
        verify_s = time.perf_counter() - t0
        bundle.load_policy(device="cpu")
        load_s = time.perf_counter() - t0 - verify_s
    tracker.log_artifact(out / MANIFEST_FILE)
    return {
        "n_files": len(manifest.files),
        "n_scene_graphs": len(graphs),
        "bytes": manifest.n_bytes,
        "tar_bytes": tar.stat().st_size,
        "verify_seconds": round(verify_s, 3),
        "policy_load_seconds": round(load_s, 3),
        "manifest_sha256": hashlib.sha256((out / MANIFEST_FILE).read_bytes()).hexdigest(),
    }


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
