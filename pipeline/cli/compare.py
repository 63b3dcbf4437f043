"""Compare chosen metrics across MLflow runs: a table on stdout and a bar-chart PNG.

    uam-compare --metrics demo.tracking_rms_m,scenes.n_scenes
    uam-compare --stage scenes --metrics n_scenes,seconds --params scene.n_per_skill
    uam-compare --metrics ... --experiment uam-pipeline --last 10 --plot out.png

Without ``--stage`` the rows are pipeline (parent) runs, whose metrics are
named ``<stage>.<metric>``; with it, that stage's child runs and their plain
metric names.  Rows are labelled ``<experiment or workspace>@<commit>(<run id>)``; after
the table come the params that differ between the runs shown, and a metric that no run has
is warned about (with the closest known name).  The backend is the project's
(``MLFLOW_TRACKING_URI`` or the sqlite database of ``tracking.db``); MLflow is reached only
through :mod:`pipeline.infra.tracking`.  ``python -m pipeline.cli.compare`` is the same command.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.compare import DEFAULT_PLOT, param_diff, plot, table, unknown_metrics
from pipeline.config import load_config
from pipeline.infra.tracking import TrackingError, find_runs, tracking_uri

PROG = "python -m pipeline.cli.compare"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__)
    p.add_argument("--metrics", required=True, help="comma-separated metric names")
    p.add_argument("--params", help="comma-separated param names to show as columns")
    p.add_argument("--experiment", help="MLflow experiment (default: tracking.experiment)")
    p.add_argument("--stage", help="compare this stage's child runs instead of pipeline runs")
    p.add_argument("--last", type=int, default=20, help="at most this many recent runs")
    p.add_argument("--plot", type=Path, default=DEFAULT_PLOT, help="PNG to write")
    return p


def _split(text: str | None) -> list[str]:
    return [x.strip() for x in (text or "").split(",") if x.strip()]


def main(argv: list[str] | None = None) -> int:
    """Print the table of the recent runs and write their plot; the exit status."""
    args = parser().parse_args(argv)
    cfg = load_config()
    metrics = _split(args.metrics)
    try:
        uri = tracking_uri(cfg, Path.cwd())
        runs = find_runs(uri, args.experiment or cfg.tracking.experiment, args.stage, args.last)
    except TrackingError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not runs:
        print("no runs found", file=sys.stderr)
        return 1
    for name, hint in unknown_metrics(runs, metrics).items():
        print(f"warning: no run shown has a metric {name!r}{hint}", file=sys.stderr)
    print(table(runs, metrics, _split(args.params)))
    print()
    print(param_diff(runs))
    print(f"\nplot: {plot(runs, metrics, args.plot)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
