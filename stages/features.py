"""DVC stage ``features``: the frozen vision features of every dataset frame, on disk.

Reads ``<paths.dataset>`` (its AV1 videos, decoded one episode at a time); writes
``<paths.features>/`` (``features.npy``, float32 rows in dataset order, and
``features.json`` with the backbone's fingerprint and the dataset's identity;
:mod:`pipeline.train.features`).  The train stage reads rows from it instead of
decoding the videos and holding the frames in memory; a changed backbone, image
size or grid reruns this stage.  A policy without frozen vision gets a store that
says so, and trains from the images.

    python -m stages.features                    # reads params.yaml (what dvc repro runs)
    python -m stages.features preset=smoke
"""

from __future__ import annotations

from pathlib import Path

from pipeline.infra.workflow import gated, stage_main
from pipeline.train.features import features_stage

STAGE = "features"
PARAMS = (
    "policy.name",
    "policy.vision_grid",
    "policy.vision_layer",
    "dataset.repo_id",
)  # what the features depend on
HEADLINE = ("n_frames",)  # metrics/headline/features.json (dvc metrics show)
# only the store and the decoder of pipeline/train: a change to the training loop or the
# offline evaluation must not recompute the features (about 14 minutes on the default preset)
CODE = (
    "pipeline/constants.py",
    "pipeline/data",
    "pipeline/policy",
    "pipeline/train/data.py",
    "pipeline/train/features.py",
)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [cfg.paths.dataset])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.features]


def run(cfg, tracker) -> dict:
    """Compute and store the features; the store's figures."""
    return features_stage(
        cfg.paths.dataset,
        Path(cfg.paths.features),
        repo_id=cfg.dataset.repo_id,
        policy_cfg=cfg.policy,
    )


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
