"""The paper's local-skill tables from trial index entries (Sec. VII-C, Tables II and III).

Entries are the :func:`pipeline.eval.local_skills.summary` records (task,
seed, condition, method, success, failure, metrics).  :func:`success_table`
counts successes per task and per condition for each method with Wilson
intervals; :func:`mechanism_table` aggregates the phase error and arc
lengths episode-first and task-balanced (per-episode P50/P95 and sums, the
median over each task's episodes, the median across tasks), pools the
rejection rate, and gives paired bootstrap differences nominal - MPAR;
:func:`failure_counts` classifies every failed trial.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.eval.stats import episode_first, paired_bootstrap, reduction, wilson

NAMES = {"rtc_direct": "RTC-Direct", "nominal_time": "Nominal-time", "mpar": "MPAR"}  # methods

MECHANISM = (
    ("phase_p50", "Phase P50 [s]", 1.0),
    ("phase_p95", "Phase P95 [s]", 1.0),
    ("skipped_arc", "Skipped arc [cm]", 100.0),
    ("repeated_arc", "Repeated arc [cm]", 100.0),
)


def _cell(entries, **match) -> list[Mapping]:
    return [e for e in entries if all(e.get(k) == v for k, v in match.items())]


def success_table(entries: Sequence[Mapping], methods, tasks, conditions) -> dict:
    """{"task": {task: {method: Proportion}}, "condition": {...}, "overall": {method: ...}}."""
    out: dict = {"task": {}, "condition": {}, "overall": {}}
    for group, values in (("task", tasks), ("condition", conditions)):
        for v in values:
            out[group][v] = {
                m: wilson(sum(bool(e["success"]) for e in cell), len(cell))
                for m in methods
                for cell in [_cell(entries, method=m, **{group: v})]
            }
    for m in methods:
        cell = _cell(entries, method=m)
        out["overall"][m] = wilson(sum(bool(e["success"]) for e in cell), len(cell))
    return out


def _metric(e: Mapping, name: str) -> float:
    v = e.get("metrics", {}).get(name)
    return float(v) if v is not None else float("nan")


def mechanism_table(
    entries: Sequence[Mapping], conditions=("C2", "C3"), methods=("nominal_time", "mpar"), rng=None
) -> dict:
    """Table III: per condition, per metric, the two methods' aggregates and the reduction."""
    rng = np.random.default_rng(0) if rng is None else rng
    out: dict = {}
    for cond in conditions:
        rows = {}
        for name, _, scale in MECHANISM:
            agg = {}
            for m in methods:
                per_task: dict[str, list[float]] = {}
                for e in _cell(entries, method=m, condition=cond):
                    per_task.setdefault(e["task"], []).append(scale * _metric(e, name))
                agg[m] = episode_first(per_task)
            agg["reduction_pct"] = reduction(agg[methods[0]], agg[methods[1]])
            rows[name] = agg
        out[cond] = rows
    rej = {}
    for m in methods:
        cell = [e for e in entries if e["method"] == m and e["condition"] in conditions]
        chunks = sum(e.get("metrics", {}).get("chunks", 0) for e in cell)
        rejected = sum(e.get("metrics", {}).get("rejected", 0) for e in cell)
        rej[m] = 100.0 * rejected / chunks if chunks else float("nan")
    rej["reduction_pct"] = reduction(rej[methods[0]], rej[methods[1]])
    out["rejection_pct"] = rej
    out["paired"] = _paired(entries, conditions, methods, rng)
    return out


def _paired(entries, conditions, methods, rng) -> dict:
    """Paired (same task, seed, condition) differences baseline - ours of P50 and P95."""
    base, ours = methods
    scale = {name: s for name, _, s in MECHANISM}
    by_key = {(e["task"], e["seed"], e["condition"], e["method"]): e for e in entries}
    out = {}
    for name in ("phase_p50", "phase_p95", "skipped_arc", "repeated_arc"):
        a, b = [], []
        for (task, seed, cond, m), e in by_key.items():
            if m == base and cond in conditions and (task, seed, cond, ours) in by_key:
                a.append(scale[name] * _metric(e, name))
                b.append(scale[name] * _metric(by_key[(task, seed, cond, ours)], name))
        d = paired_bootstrap(a, b, rng)
        out[name] = {"mean": d.mean, "low": d.low, "high": d.high, "n": d.n}
    return out


def collision_runs(entries: Sequence[Mapping], methods) -> dict[str, int]:
    return {m: sum(bool(e.get("collision")) for e in _cell(entries, method=m)) for m in methods}


def failure_counts(entries: Sequence[Mapping]) -> dict[str, dict[str, int]]:
    """Failed trials counted by method and failure class, most frequent first."""
    out: dict[str, Counter] = {}
    for e in entries:
        if not e["success"]:
            out.setdefault(e["method"], Counter())[e.get("failure") or "unknown"] += 1
    return {m: dict(c.most_common()) for m, c in out.items()}


def approach_table(entries: Sequence[Mapping], methods, tasks, near: float = 0.05) -> dict:
    """Per task and method, how near the failed trials' TCP came to the interaction goal.

    {task: {method: {"failed", "short" (closest > ``near`` m), "never_closed" (grip never
    commanded closed), "closest_p50" [m] of the failures, "closest_p50_success"}}} from the
    entries' ``approach`` records (:func:`pipeline.eval.local_skills.approach`); entries
    without one (crashed trials) count as failed but not in the distances.
    """
    out: dict = {}
    for task in tasks:
        out[task] = {}
        for m in methods:
            cell = _cell(entries, task=task, method=m)
            failed = [e for e in cell if not e["success"]]
            near_f = [e["approach"]["closest"] for e in failed if e.get("approach")]
            near_s = [e["approach"]["closest"] for e in cell if e["success"] and e.get("approach")]
            out[task][m] = {
                "failed": len(failed),
                "short": sum(d > near for d in near_f),
                "never_closed": sum(
                    e["approach"]["t_close"] is None for e in failed if e.get("approach")
                ),
                "closest_p50": float(np.median(near_f)) if near_f else float("nan"),
                "closest_p50_success": float(np.median(near_s)) if near_s else float("nan"),
            }
    return out
