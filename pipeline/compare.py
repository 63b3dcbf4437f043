"""Compare chosen metrics across MLflow runs: a table on stdout and a bar-chart PNG.

    python -m pipeline.compare --metrics demo.tracking_rms_m,scenes.n_scenes
    python -m pipeline.compare --stage scenes --metrics n_scenes,seconds --params scene.n_per_skill
    python -m pipeline.compare --metrics ... --experiment uam-pipeline --last 10 --plot out.png

Without ``--stage`` the rows are pipeline (parent) runs, whose metrics are
named ``<stage>.<metric>``; with it, that stage's child runs and their plain
metric names.  The backend is the project's (``MLFLOW_TRACKING_URI`` or the
sqlite database of ``tracking.db``); MLflow is reached only through
:mod:`pipeline.infra.tracking`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from pipeline.config import load_config
from pipeline.infra.atomic import write_with
from pipeline.infra.tracking import RunRecord, TrackingError, find_runs, tracking_uri

DEFAULT_PLOT = Path("reports/compare.png")


def run_label(r: RunRecord) -> str:
    """A short row label: the run name (DVC experiment name for pipeline runs) and its id."""
    return f"{r.tags.get('dvc.exp_name') or r.name} ({r.run_id[:6]})"


def table(runs: Sequence[RunRecord], metrics: Sequence[str], params: Sequence[str] = ()) -> str:
    """A plain-text table: one row per run, columns started / preset / params / metrics."""
    head = ["run", "started", "status", "preset", *params, *metrics]
    rows = [head]
    for r in runs:
        started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(r.start_ms / 1000))
        cells = [run_label(r), started, r.status, r.tags.get("preset", "-")]
        cells += [r.params.get(p, "-") for p in params]
        cells += [_fmt(r.metrics.get(m)) for m in metrics]
        rows.append(cells)
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.6g}"


def plot(runs: Sequence[RunRecord], metrics: Sequence[str], path: Path) -> Path:
    """One bar chart per metric, one bar per run; written atomically as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [run_label(r) for r in runs]
    fig, axes = plt.subplots(
        len(metrics), 1, figsize=(max(6, 1.2 * len(runs) + 2), 2.6 * len(metrics)), squeeze=False
    )
    for ax, m in zip(axes[:, 0], metrics, strict=True):
        values = [r.metrics.get(m, float("nan")) for r in runs]
        ax.bar(range(len(runs)), values, color="tab:blue")
        ax.set_title(m)
        ax.set_xticks(range(len(runs)), labels, rotation=20, ha="right", fontsize=8)
    fig.tight_layout()
    write_with(path, lambda p: fig.savefig(p, format="png", dpi=90))
    plt.close(fig)
    return path


def _split(text: str | None) -> list[str]:
    return [x.strip() for x in (text or "").split(",") if x.strip()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.compare", description=__doc__)
    parser.add_argument("--metrics", required=True, help="comma-separated metric names")
    parser.add_argument("--params", help="comma-separated param names to show as columns")
    parser.add_argument("--experiment", help="MLflow experiment (default: tracking.experiment)")
    parser.add_argument("--stage", help="compare this stage's child runs instead of pipeline runs")
    parser.add_argument("--last", type=int, default=20, help="at most this many recent runs")
    parser.add_argument("--plot", type=Path, default=DEFAULT_PLOT, help="PNG to write")
    args = parser.parse_args(argv)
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
    print(table(runs, metrics, _split(args.params)))
    print(f"\nplot: {plot(runs, metrics, args.plot)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
