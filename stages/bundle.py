"""DVC stage ``bundle``: the deployable runtime bundle of the trained policy.

Reads ``<paths.deployed_policy>/final/`` (the last aggregation round's checkpoint, or the train
stage's, less its optimizer state), its ``stats.json`` and the mission scenes' Scene Graphs;
writes ``<paths.bundle>/`` (policy + processor, stats, the UAM's MJCF and parameters, the
``runtime`` group as JSON, a manifest with the commit, versions and every file's sha256:
:mod:`pipeline.runtime.bundle.core`) and its deterministic tar, then loads the tar back as the
robot would.  Metrics: files, bytes, verification time, the manifest's sha256 (an artifact).

    python -m stages.bundle                      # reads params.yaml (what dvc repro runs)
    python -m stages.bundle preset=smoke
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple

from pipeline.config import config_hash, to_dict
from pipeline.infra.tracking import git_commit
from pipeline.infra.workflow import gated, stage_main
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.bundle.core import build_bundle, indexed_scene_graphs, timed_load, write_tar
from pipeline.runtime.bundle.manifest import MANIFEST_FILE
from pipeline.train.checkpoint import TRAINING_ONLY_FILES
from pipeline.train.layout import DEPLOYED_STATS, FINAL_DIR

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


class Inputs(NamedTuple):  # the data this stage reads by name; in order, dvc.yaml's deps
    policy: str  # the aggregate stage's deployed checkpoint: the last round's policy
    stats: str  # its dataset's stats
    missions: str  # the mission scenes (their Scene Graphs)

    @classmethod
    def of(cls, cfg) -> Inputs:
        deployed = cfg.paths.deployed_policy
        return cls(f"{deployed}/{FINAL_DIR}", f"{deployed}/{DEPLOYED_STATS}", cfg.paths.missions)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code), the gate's file last."""
    return gated(cfg, Inputs.of(cfg))


def outputs(cfg) -> list[str]:
    """Data this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.bundle, f"{cfg.paths.bundle}.tar"]


def run(cfg, tracker) -> dict:
    """Build, pack and verify the bundle; return its figures."""
    data, (out, tar) = Inputs.of(cfg), (Path(p) for p in outputs(cfg))
    graphs = indexed_scene_graphs(data.missions)
    commit = git_commit(Path.cwd())  # "unknown" outside a git checkout: recorded as null
    manifest = build_bundle(
        out,
        policy_dir=data.policy,
        stats_path=data.stats,
        runtime=to_dict(cfg.runtime),
        params=ROBOTS[cfg.robot.name],
        scene_graphs=graphs,
        leave_out=TRAINING_ONLY_FILES,
        extra_info={"config_hash": config_hash(cfg), "preset": cfg.preset},
        commit=None if commit == "unknown" else commit,
    )
    write_tar(out, tar)
    verify_s, load_s = timed_load(tar)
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
