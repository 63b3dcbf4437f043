"""The closed-loop diagnostic: the policy's chunks against the expert's from the same states.

Every local trial driven by the policy also asks the expert (an
:class:`~pipeline.runtime.episode.sources.OracleSource` of the scene's expert plan, matched to
the observed state) at each observation (:class:`~pipeline.runtime.episode.sources.ShadowedSource`);
:func:`pipeline.eval.local_skills.shadow_bins` keeps, per bin of the TCP's distance to the
interaction goal, the summed base-position error, joint error and gripper agreement.
Pooled over trials (:func:`pool`), this says where along the approach the policy's
chunks part from the expert's: near the goal only (the policy's own states drift from
the demonstrations') or everywhere.  The report gives a table and ``diagnostic.png``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.eval.tables import NAMES

_SUMS = ("n", "pos_sum", "joint_sum", "grip_sum", "expert_closes", "both_close")


def pool(entries: Sequence[Mapping], method: str) -> list[dict]:
    """The bins of every trial of ``method`` with a diagnostic, summed bin by bin."""
    pooled: list[dict] = []
    for e in entries:
        if e["method"] != method or not e.get("shadow"):
            continue
        if not pooled:
            pooled = [
                {"lo": b["lo"], "hi": b["hi"], **dict.fromkeys(_SUMS, 0)} for b in e["shadow"]
            ]
        for acc, b in zip(pooled, e["shadow"], strict=True):
            for k in _SUMS:
                acc[k] += b[k]
    return pooled


def _label(b: Mapping) -> str:
    lo = f"{100 * b['lo']:.0f}"
    return f"{lo}+ cm" if b["hi"] is None else f"{lo}-{100 * b['hi']:.0f} cm"


def markdown(entries: Sequence[Mapping], methods: Sequence[str]) -> list[str]:
    """The diagnostic's table: per method and distance bin, the mean errors."""
    lines = [
        "Closed-loop diagnostic: at every observation of a policy-driven trial the expert "
        "(its plan's reference from the progress that matches the observed state) was "
        "asked too.  Per bin of the TCP's distance to the interaction goal: observations, "
        "mean base-position error of the policy's chunk against the expert's [cm], mean "
        "joint error [rad], share of entries whose gripper command agrees, and of the "
        "observations where the expert's chunk closes the gripper, the share where the "
        "policy's closes it too.",
        "",
        "| Method | distance | obs. | base error [cm] | joint error [rad] | grip agrees "
        "| closes when the expert does |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in methods:
        for b in pool(entries, m):
            if not b["n"]:
                continue
            n, ec = b["n"], b["expert_closes"]
            closes = f"{b['both_close']}/{ec}" if ec else "-"
            lines.append(
                f"| {NAMES.get(m, m)} | {_label(b)} | {n} | "
                f"{100 * b['pos_sum'] / n:.1f} | {b['joint_sum'] / n:.3f} | "
                f"{b['grip_sum'] / n:.2f} | {closes} |"
            )
    return lines


def plot(entries: Sequence[Mapping], methods: Sequence[str], out: Path) -> Path:
    """``diagnostic.png``: mean base error and gripper agreement against the distance bin."""
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(8, 3.2))
    labels = []
    for j, m in enumerate(methods):
        bins = [b for b in pool(entries, m) if b["n"]]
        if not bins:
            continue
        x = range(len(bins))
        labels = [_label(b) for b in bins] if len(bins) > len(labels) else labels
        ax.plot(
            x,
            [100 * b["pos_sum"] / b["n"] for b in bins],
            "o-",
            color=f"C{j}",
            label=NAMES.get(m, m),
        )
        bx.plot(x, [b["grip_sum"] / b["n"] for b in bins], "o-", color=f"C{j}")
    if not labels:
        for a in (ax, bx):
            a.text(0.5, 0.5, "no data", ha="center", va="center", transform=a.transAxes)
    for a in (ax, bx):
        a.set_xticks(range(len(labels)), labels, fontsize=7)
        a.set_xlabel("TCP distance to the interaction goal")
    ax.set_ylabel("policy vs expert chunk: base error [cm]")
    bx.set_ylabel("gripper commands that agree")
    bx.set_ylim(0, 1.05)
    if labels:
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "diagnostic.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def realization_metrics(entries: Sequence[Mapping], methods: Sequence[str]) -> dict:
    """Wall-clock realization time per arriving chunk, pooled per method (issue: p95 20 ms).

    ``entries``: trials with their chunks' ``realize_ms`` (the trial builds' timing, not
    their records: two runs give the same records).  Per method ``m``:
    ``realize_trials_<m>`` (trials timed), ``realize_chunks_<m>``, ``realize_p50_ms_<m>``,
    ``realize_p95_ms_<m>`` and ``realize_max_ms_<m>`` over every chunk but each episode's
    first, and ``realize_first_p50_ms_<m>``, ``realize_first_max_ms_<m>`` over the first:
    it takes over from the hover, and any one-off cost of an episode (kernels, caches)
    lands on it.
    """
    out = {}
    for m in methods:
        times = [e["realize_ms"] for e in entries if e["method"] == m and e.get("realize_ms")]
        rest = np.array([t for ts in times for t in ts[1:]], dtype=float)
        first = np.array([ts[0] for ts in times], dtype=float)
        out[f"realize_trials_{m}"] = len(times)
        out[f"realize_chunks_{m}"] = int(rest.size)
        if rest.size:
            out[f"realize_p50_ms_{m}"] = round(float(np.percentile(rest, 50)), 3)
            out[f"realize_p95_ms_{m}"] = round(float(np.percentile(rest, 95)), 3)
            out[f"realize_max_ms_{m}"] = round(float(rest.max()), 3)
        if first.size:
            out[f"realize_first_p50_ms_{m}"] = round(float(np.median(first)), 3)
            out[f"realize_first_max_ms_{m}"] = round(float(first.max()), 3)
    return out
