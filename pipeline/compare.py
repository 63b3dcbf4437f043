"""Compare chosen metrics across MLflow runs: a plain-text table and a bar-chart PNG.

:func:`table` and :func:`plot` lay out :class:`~pipeline.infra.tracking.RunRecord` s, one
row (bar) per run, each labelled the same way (:func:`run_label`); :func:`param_diff` lists
the params whose values differ between the runs (what changed between two experiments), and
:func:`unknown_metrics` the asked-for metrics no run has, with the closest known name.
``uam-compare`` (:mod:`pipeline.cli.compare`) is their command line.
Pipeline (parent) runs have metrics named ``<stage>.<metric>``, a stage's child runs
their plain metric names.  MLflow is reached only through :mod:`pipeline.infra.tracking`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

from pipeline.config.errors import suggest
from pipeline.infra.atomic import write_with
from pipeline.infra.tracking import RunRecord

DEFAULT_PLOT = Path("reports/compare.png")


def run_label(r: RunRecord) -> str:
    """One label for every row, pipeline or stage run: the DVC experiment's name (or
    ``workspace`` for a plain ``dvc repro``), the commit and the run id."""
    name = r.tags.get("dvc.exp_name") or "workspace"
    commit = (r.tags.get("git.commit") or "")[:7] or "-"
    return f"{name}@{commit}({r.run_id[:6]})"


def unknown_metrics(runs: Sequence[RunRecord], metrics: Sequence[str]) -> dict[str, str]:
    """Each asked-for metric that no run has -> a ``" (did you mean ...)"`` hint or ``""``."""
    known = sorted({k for r in runs for k in r.metrics})
    return {m: suggest(m, known) for m in metrics if m not in known}


def param_diff(runs: Sequence[RunRecord], limit: int = 40) -> str:
    """A plain-text table of the params whose values differ between ``runs`` (or a line
    saying there are none); at most ``limit`` params."""
    names = sorted({k for r in runs for k in r.params})
    differ = [n for n in names if len({r.params.get(n, "-") for r in runs}) > 1]
    if not differ:
        return "params: the same in every run shown"
    head = ["param", *(run_label(r) for r in runs)]
    rows = [head] + [[n, *(r.params.get(n, "-") for r in runs)] for n in differ[:limit]]
    rows = [[c if len(c) <= 30 else c[:27] + "..." for c in row] for row in rows]
    widths = [max(len(row[i]) for row in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    more = f"\n... and {len(differ) - limit} more" if len(differ) > limit else ""
    return f"params that differ ({len(differ)}):\n" + "\n".join(lines) + more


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
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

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
