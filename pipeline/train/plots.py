"""The training-loss plot saved beside the checkpoints and logged as an MLflow artifact."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.infra.atomic import write_with


def smooth(values: Sequence[float], window: int) -> np.ndarray:
    """Trailing moving average over ``window`` steps (shorter at the start)."""
    v = np.asarray(values, dtype=np.float64)
    if window <= 1 or len(v) == 0:
        return v
    c = np.cumsum(np.insert(v, 0, 0.0))
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def plot_loss(
    steps: Sequence[int], losses: Sequence[float], lrs: Sequence[float], path: str | Path, title=""
) -> Path:
    """Loss per update (raw and smoothed, log scale) with the learning rate on a twin axis.

    Uses matplotlib's object API with the Agg canvas, so no global backend is touched.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # lazy: matplotlib
    from matplotlib.figure import Figure  # lazy: matplotlib, only on this path

    fig = Figure(figsize=(7.0, 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    s = np.asarray(steps)
    loss = np.asarray(losses, dtype=np.float64)
    ax.plot(s, loss, color="tab:blue", alpha=0.3, lw=0.8, label="loss")
    ax.plot(s, smooth(loss, max(1, len(loss) // 50)), color="tab:blue", lw=1.6, label="smoothed")
    if len(loss) and np.all(loss > 0):
        ax.set_yscale("log")
    ax.set_xlabel("update")
    ax.set_ylabel("training loss")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(s, np.asarray(lrs), color="tab:orange", lw=1.0, label="lr")
    ax2.set_ylabel("learning rate", color="tab:orange")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "training loss")
    fig.tight_layout()
    return write_with(path, lambda p: fig.savefig(p, format="png"))
