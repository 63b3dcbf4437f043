"""Compare chosen metrics across MLflow runs: a plain-text table and a bar-chart PNG.

:func:`table` and :func:`plot` lay out :class:`~pipeline.infra.tracking.RunRecord` s, one
row (bar) per run; ``uam-compare`` (:mod:`pipeline.cli.compare`) is their command line.
Pipeline (parent) runs have metrics named ``<stage>.<metric>``, a stage's child runs
their plain metric names.  MLflow is reached only through :mod:`pipeline.infra.tracking`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from pipeline.infra.atomic import write_with
from pipeline.infra.tracking import RunRecord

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
