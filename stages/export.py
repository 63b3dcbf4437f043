"""DVC stage ``export``: the LeRobot v3.0 dataset, with exact quantile statistics.

Reads ``<paths.frames>/index.json`` and its shards; writes ``<paths.dataset>/``
with LeRobot's own API (``LeRobotDataset.create`` / ``add_frame`` /
``save_episode`` / ``finalize``; AV1 or H.264 videos through PyAV), then
replaces the numeric entries of ``meta/stats.json`` with exact global
statistics over exactly what the policy trains on.  The dataset is built in a
temporary folder and renamed into place, so it is either whole or absent.
Publishing is separate: ``uam-publish`` (``python -m pipeline.cli.publish``).

    python -m stages.export                      # reads params.yaml (what dvc repro runs)
    python -m stages.export preset=smoke
"""

from __future__ import annotations

from pathlib import Path

from pipeline.data.lerobot_export import export_frame_set
from pipeline.infra.workflow import gated, stage_main

STAGE = "export"
PARAMS = ("dataset",)  # config keys read (dvc.yaml params: their leaf keys)
HEADLINE = ("n_episodes", "mb_on_disk")  # metrics/headline/export.json (dvc metrics show)
CODE = ("pipeline/constants.py", "pipeline/data")  # library code (dvc.yaml: the same deps)


def inputs(cfg) -> list[str]:
    """Data this stage reads (dvc.yaml deps beyond code)."""
    return gated(cfg, [cfg.paths.frames])


def outputs(cfg) -> list[str]:
    """Data folders this stage writes (dvc.yaml outs), besides its metrics file."""
    return [cfg.paths.dataset]


def run(cfg, tracker) -> dict:
    """Export the rendered episodes and return the dataset's figures."""
    ds = cfg.dataset
    report = export_frame_set(
        cfg.paths.frames,
        cfg.paths.dataset,
        repo_id=ds.repo_id,
        fps=ds.fps,
        vcodec=ds.vcodec,
        max_windows=ds.target_windows,
        progress=True,
    )
    tracker.log_artifact(Path(cfg.paths.dataset) / "meta" / "stats.json")
    tracker.log_artifact(Path(cfg.paths.dataset) / "meta" / "info.json")
    return {
        "n_episodes": report.n_episodes,
        "n_windows": report.n_windows,
        "mb_on_disk": round(report.n_bytes / 1e6, 3),
        "mb_per_1000_windows": round(report.n_bytes / 1e3 / max(report.n_windows, 1), 3),
        "windows_per_second": round(report.n_windows / max(report.seconds, 1e-9), 2),
    }


def main(argv: list[str] | None = None) -> int:
    return stage_main(STAGE, PARAMS, run, argv, HEADLINE)


if __name__ == "__main__":
    raise SystemExit(main())
