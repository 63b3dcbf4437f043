"""Aggregation and printing of ``bench_mpar``'s episode records (the paper's Table II / III
layouts, paired bootstrap differences, timing and failure tables)."""

from __future__ import annotations

import math

import numpy as np

from pipeline.eval.stats import episode_first
from pipeline.eval.stats import paired_bootstrap as bootstrap

AIM_MS = 20.0  # issue 7: realization per chunk on one core
BOOTSTRAP = 2000
REDUCED = ("phase_p50_s", "phase_p95_s", "skipped_arc_cm", "repeated_arc_cm", "rejection_pct")


# -- aggregation --------------------------------------------------------------------
def task_balanced(eps: list[dict], key: str, scale: float = 1.0) -> float:
    """Median over each task's episodes, then the median across tasks (NaNs left out)."""
    by_task: dict[str, list[float]] = {}
    for e in eps:
        by_task.setdefault(e["task"], []).append(e[key] * scale)
    return episode_first(by_task)


def cell_figures(eps: list[dict]) -> dict:
    chunks = sum(e["chunks"] for e in eps)
    rejected = sum(e["rejected"] for e in eps)
    handoffs = sum(e["handoffs"] for e in eps)
    return {
        "episodes": len(eps),
        "success": sum(e["success"] for e in eps),
        "phase_p50_s": task_balanced(eps, "phase_p50"),
        "phase_p95_s": task_balanced(eps, "phase_p95"),
        "skipped_arc_cm": task_balanced(eps, "skipped_arc", 100.0),
        "repeated_arc_cm": task_balanced(eps, "repeated_arc", 100.0),
        "chunks": chunks,
        "rejected": rejected,
        "rejection_pct": 100.0 * rejected / chunks if chunks else math.nan,
        "collision_runs": sum(e["collisions"] > 0 for e in eps),
        "unsafe_publications": sum(e["unsafe_publications"] for e in eps),
        "handoffs": handoffs,
        "projected_pct": 100.0 * sum(e["projected"] for e in eps) / handoffs
        if handoffs
        else math.nan,
    }


def paired_bootstrap(
    eps: list[dict], key: str, conditions, seed: int = 0, scale: float = 1.0
) -> dict:
    """Nominal - MPAR of one episode metric over paired episodes, with a 95 % bootstrap CI."""
    by = {(e["task"], e["seed"], e["condition"], e["method"]): e[key] for e in eps}
    pairs = [
        (scale * v, scale * by[(t, sd, c, "mpar")])
        for (t, sd, c, m), v in by.items()
        if m == "nominal_time" and c in conditions and (t, sd, c, "mpar") in by
    ]
    nom, mp = zip(*pairs, strict=True) if pairs else ((), ())
    d = bootstrap(nom, mp, np.random.default_rng(seed), BOOTSTRAP)
    return {"pairs": d.n, "mean": d.mean, "ci95": [d.low, d.high]}


def _ms_acc(e: dict):
    return e["realize_ms"], e["accepted"]


def _pct(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


def chunk_timing(eps: list[dict], methods, t_lead: float) -> dict:
    out = {}
    for m in methods:
        ms = [t for e in eps if e["method"] == m for t in e["realize_ms"]]
        pairs = [p for e in eps if e["method"] == m for p in zip(*_ms_acc(e), strict=True)]
        acc = [t for t, a in pairs if a]
        row = {
            "chunks": len(ms),
            "p50": _pct(ms, 50),
            "p95": _pct(ms, 95),
            "max": max(ms) if ms else math.nan,
            "accepted_p95": _pct(acc, 95),
        }
        row["p95_over_aim"] = row["p95"] / AIM_MS
        row["p95_over_t_lead"] = row["p95"] / (1e3 * t_lead)
        out[m] = row
    return out


def _reason_key(reason: str) -> str:
    return reason.split(":")[0].strip()


def failure_reasons(eps: list[dict], methods) -> dict:
    out = {}
    for m in methods:
        counts: dict[str, int] = {}
        for e in eps:
            if e["method"] == m and not e["success"]:
                k = "mujoco warning" if e["warning"] else _reason_key(e["reason"])
                counts[k] = counts.get(k, 0) + 1
        out[m] = dict(sorted(counts.items(), key=lambda kv: -kv[1]))
    return out


def rejection_reasons(eps: list[dict], methods) -> dict:
    out = {}
    for m in methods:
        counts: dict[str, int] = {}
        for e in eps:
            if e["method"] == m:
                for k, n in e["rejection_reasons"].items():
                    counts[k] = counts.get(k, 0) + n
        out[m] = counts
    return out


# -- printing -----------------------------------------------------------------------
def _f(v: float, fmt: str = ".3f") -> str:
    return format(v, fmt) if isinstance(v, int | float) and math.isfinite(v) else "-"


def print_timing(timing: dict, iso: dict | None, t_lead: float) -> None:
    print(
        f"\n== Realization time per chunk (one core), ms; aim {AIM_MS:.0f} ms, "
        f"T_lead {1e3 * t_lead:.0f} ms =="
    )
    print(
        f"{'method':<14}{'chunks':>8}{'p50':>9}{'p95':>9}{'max':>9}{'acc p95':>9}"
        f"{'p95/aim':>9}{'p95/Tlead':>10}"
    )
    for m, r in timing.items():
        print(
            f"{m:<14}{r['chunks']:>8}{_f(r['p50'], '.2f'):>9}{_f(r['p95'], '.2f'):>9}"
            f"{_f(r['max'], '.2f'):>9}{_f(r['accepted_p95'], '.2f'):>9}"
            f"{_f(r['p95_over_aim'], '.2f'):>9}"
            f"{_f(r['p95_over_t_lead'], '.2f'):>10}"
        )
    if not iso:
        return
    if "error" in iso:
        print(f"isolated timing: {iso['error']}")
        return
    print(
        f"\n== One recorded {iso['method']} takeover (t_o {iso['t_obs']:.2f} s, t_r "
        f"{iso['t_arrive']:.2f} s, {iso['iterations']} L-BFGS iterations), median of "
        f"{iso['repeats']} runs =="
    )
    print(
        f"recorded in the episode {iso['recorded_ms']:.2f} ms (wall); the re-run matches the "
        f"record: {iso['rerun_matches_record']}"
    )
    print(f"{'':<48}{'wall ms':>9}{'CPU ms':>9}{'CPU %':>8}")
    inside = iso["inside_ms"]
    total = inside["total"][1]

    def row(label: str, v) -> None:
        print(f"{label:<48}{v[0]:>9.2f}{v[1]:>9.2f}{100 * v[1] / total:>7.1f}%")

    row("Takeover.__call__", iso["takeover_ms"])
    row("  instrumented call (parts timed inside)", inside["total"])
    groups = (
        (
            "projection + bridge",
            "projection_bridge",
            ("predict_handoff", "align_phase", "search_bridge"),
        ),
        ("realization", "realization", ("ProgressProblem", "solve")),
        ("dense check", "dense_check", ("check_feasibility", "nearby_scene", "with_clearance")),
        ("rest (path, trajectory, bookkeeping)", "rest", ()),
    )
    for label, g, names in groups:
        row("    " + label, inside.get(g, [math.nan, math.nan]))
        for n in names:
            if n in inside:
                row("      " + n, inside[n])
    for name, v in iso["alone_ms"].items():
        row("  alone, same process: " + name, v)


def print_cells(cells: dict, methods, conditions) -> None:
    print("\n== Per method and condition (task-balanced medians; rejection pooled) ==")
    head = (
        f"{'cond':<5}{'method':<14}{'succ':>7}{'P50 s':>8}{'P95 s':>8}{'skip cm':>9}"
        f"{'rep cm':>8}{'rej %':>7}{'coll':>6}{'unsafe':>7}{'handoffs':>9}"
        f"{'proj %':>8}"
    )
    print(head)
    for c in conditions:
        for m in methods:
            r = cells[m][c]
            print(
                f"{c:<5}{m:<14}{r['success']:>3}/{r['episodes']:<3}{_f(r['phase_p50_s']):>8}"
                f"{_f(r['phase_p95_s']):>8}{_f(r['skipped_arc_cm'], '.1f'):>9}"
                f"{_f(r['repeated_arc_cm'], '.1f'):>8}{_f(r['rejection_pct'], '.1f'):>7}"
                f"{r['collision_runs']:>6}{r['unsafe_publications']:>7}{r['handoffs']:>9}"
                f"{_f(r['projected_pct'], '.0f'):>8}"
            )


def print_reductions(red: dict) -> None:
    print("\n== Reduction of MPAR vs nominal-time per condition, % (nominal - MPAR) / nominal ==")
    print(f"{'cond':<6}" + "".join(f"{k.rsplit('_', 1)[0]:>16}" for k in REDUCED))
    for c, row in red.items():
        print(f"{c:<6}" + "".join(f"{_f(row[k], '.1f'):>16}" for k in REDUCED))


def print_table3(table3: dict) -> None:
    conds = table3["conditions"]
    tag = "/".join(conds)
    print(f"\n== Table III layout: nominal-time vs MPAR, task-balanced {tag} ==")
    print(f"{'Metric':<20}{'Nominal-time':>18}{'MPAR':>18}{'Reduction %':>18}")
    for name, row in table3["rows"].items():
        fmt = ".1f" if "cm" in name or "%" in name else ".3f"
        nom = "/".join(_f(row["nominal_time"][c], fmt) for c in conds)
        mp = "/".join(_f(row["mpar"][c], fmt) for c in conds)
        red = "/".join(_f(row["reduction_pct"][c], ".1f") for c in conds)
        print(f"{name:<20}{nom:>18}{mp:>18}{red:>18}")
    rp = table3["rejection_pooled"]
    print(
        f"{'Rejection [%] pooled':<20}{_f(rp['nominal_time'], '.2f'):>18}"
        f"{_f(rp['mpar'], '.2f'):>18}{_f(rp['reduction_pct'], '.1f'):>18}"
    )


def print_table2(table2: dict, methods) -> None:
    print("\n== Table II layout: successes ==")
    print(f"{'Task/condition':<20}" + "".join(f"{m:>16}" for m in methods))
    for group in ("tasks", "conditions"):
        for name, row in table2[group].items():
            print(f"{name:<20}" + "".join(f"{row[m]:>16}" for m in methods))
    print(f"{'all':<20}" + "".join(f"{table2['all'][m]:>16}" for m in methods))
    cis = [table2["wilson95"][m] for m in methods]
    print(
        f"{'all, Wilson 95%':<20}"
        + "".join(f"{f'[{_f(100 * lo, ".1f")}, {_f(100 * hi, ".1f")}]%':>16}" for lo, hi in cis)
    )


def print_paired(paired: dict) -> None:
    if not paired:
        return
    conds = "+".join(paired["conditions"])
    print(
        f"\n== Paired nominal - MPAR episode differences over {conds} "
        f"(mean, 95% bootstrap CI, {BOOTSTRAP} resamples) =="
    )
    for name, r in paired["metrics"].items():
        lo, hi = r["ci95"]
        print(f"{name:<20} n={r['pairs']:<4} mean {_f(r['mean'])}  CI [{_f(lo)}, {_f(hi)}]")
