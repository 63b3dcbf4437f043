"""The evaluate stage's report: the paper's tables laid out as in the paper, ours beside theirs.

:func:`write_report` writes ``report.md`` with Table II (local-skill
success by task and by condition, per method, as counts with Wilson
intervals), Table III (the C2/C3 mechanism figures of nominal-time and
MPAR with reductions and paired bootstrap differences), the collision and
failure analysis (failure classes; where the failures ended: the TCP's
closest approach to the interaction goal, per trial in a folded table), and
plots (``success.png``: success rate by condition and method;
``phase_error.png``: the per-episode P50 phase-error distributions;
``approach.png``: every trial's closest approach, successes and failures), and for
policy-driven trials the closed-loop diagnostic (:mod:`pipeline.eval.diagnostic`: the
policy's chunks against the expert's from the same states, ``diagnostic.png``).
The paper's own figures are quoted from its tables.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.eval import diagnostic
from pipeline.eval.tables import MECHANISM, NAMES, approach_table
from pipeline.infra.atomic import write_text

TASK_NAMES = {"grasp_rect_block": "Grasp Rect", "water_plant": "Watering", "store_block": "Storage"}
# Table II and III of the paper (RTC-Direct, nominal-time, MPAR)
PAPER_SUCCESS = {
    "grasp_rect_block": ("11/40", "14/40", "12/40"), "water_plant": ("24/40", "27/40", "32/40"),
    "store_block": ("19/40", "30/40", "34/40"), "C0": ("18/30", "21/30", "19/30"),
    "C1": ("10/30", "17/30", "20/30"), "C2": ("14/30", "17/30", "16/30"),
    "C3": ("12/30", "16/30", "23/30"),
}  # fmt: skip
PAPER_MECHANISM = {  # (nominal C2/C3, MPAR C2/C3)
    "phase_p50": ("0.510/0.459", "0.310/0.273"), "phase_p95": ("0.830/0.831", "0.444/0.508"),
    "skipped_arc": ("8.8/8.7", "3.7/3.1"), "repeated_arc": ("12.1/10.3", "7.8/5.2"),
    "rejection_pct": ("17.42", "12.81"),
}  # fmt: skip


def _f(x: float, digits: int = 3) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _count(p) -> str:
    return f"{p.successes}/{p.trials}" if p.trials else "-"


def success_markdown(table: Mapping, methods: Sequence[str]) -> list[str]:
    head = " | ".join(NAMES.get(m, m) for m in methods)
    lines = [
        f"| Task/condition | {head} | paper ({', '.join(NAMES[m] for m in NAMES)}) |",
        "|---" * (len(methods) + 2) + "|",
    ]
    for group in ("task", "condition"):
        lines.append(f"| *{group}-wise* |" + " |" * (len(methods) + 1))
        for key, row in table[group].items():
            ours = " | ".join(_count(row[m]) for m in methods)
            paper = ", ".join(PAPER_SUCCESS.get(key, ("-",) * 3))
            lines.append(f"| {TASK_NAMES.get(key, key)} | {ours} | {paper} |")
    overall = " | ".join(str(table["overall"][m]) for m in methods)
    lines.append(f"| **all** | {overall} | 54/120, 71/120, 78/120 |")
    return lines


def mechanism_markdown(mech: Mapping) -> list[str]:
    conds = [c for c in mech if c.startswith("C")]
    lines = [
        "| Metric | Nominal-time | MPAR | Reduction | paper nominal | paper MPAR |",
        "|---|---|---|---|---|---|",
    ]
    for name, label, _ in MECHANISM:
        vals = [mech[c][name] for c in conds]
        nom = "/".join(_f(v["nominal_time"], 3) for v in vals)
        ours = "/".join(_f(v["mpar"], 3) for v in vals)
        red = "/".join(_pct(v["reduction_pct"]) for v in vals)
        p = PAPER_MECHANISM[name]
        lines.append(f"| {label} ({'/'.join(conds)}) | {nom} | {ours} | {red} | {p[0]} | {p[1]} |")
    r = mech["rejection_pct"]
    p = PAPER_MECHANISM["rejection_pct"]
    lines.append(
        f"| Rejection [%] (pooled) | {_f(r['nominal_time'], 2)} | {_f(r['mpar'], 2)} | "
        f"{_pct(r['reduction_pct'])} | {p[0]} | {p[1]} |"
    )
    lines += [
        "",
        "Paired differences nominal-time - MPAR over C2+C3 episodes "
        "(phase in s, arcs in cm; mean, 95% bootstrap CI): "
        + "; ".join(
            f"{k} {_f(v['mean'])} [{_f(v['low'])}, {_f(v['high'])}] (n={v['n']})"
            for k, v in mech["paired"].items()
        ),
    ]
    return lines


def _pct(x) -> str:
    """A percentage with its sign, or ``n/a`` (no ``n/a%``) where it is undefined."""
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.1f}%"


def _cm(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


def approach_markdown(entries: Sequence[Mapping], methods: Sequence[str]) -> list[str]:
    """Where the failures ended: the TCP's closest approach to the interaction goal."""
    tasks = list(dict.fromkeys(e["task"] for e in entries))
    table = approach_table(entries, methods, tasks)
    lines = [
        "Closest approach of the TCP to the interaction goal's TCP position (the grasp "
        "pose at the block, the pour pose over the pot, the release pose over the box): "
        "failed trials, those that never came within 5 cm, those whose gripper was never "
        "commanded closed, and the median closest approach [cm] of the failures and of "
        "the successes.",
        "",
        "| Task | Method | failed | > 5 cm short | never closed | closest P50, failed "
        "| closest P50, succeeded |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in tasks:
        for m in methods:
            r = table[task][m]
            lines.append(
                f"| {TASK_NAMES.get(task, task)} | {NAMES.get(m, m)} | {r['failed']} | "
                f"{r['short']} | {r['never_closed']} | {_cm(r['closest_p50'])} | "
                f"{_cm(r['closest_p50_success'])} |"
            )
    failed = [e for e in entries if not e["success"] and e.get("approach")]
    if failed:
        lines += [
            "",
            f"<details><summary>The {len(failed)} failed trials</summary>",
            "",
            "Per failed trial: closest approach and when, final distance, when the grip "
            "was first commanded closed (and the TCP's distance then), how many chunks "
            "asked for a close, how far the last chunk asked the base to go.",
            "",
            "| Trial | class | closest [cm] at t [s] | final [cm] | grip closed at t [s] "
            "(TCP [cm]) | chunks closing / all | last reach [cm] | reason |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for e in failed:
            a = e["approach"]
            close = (
                "never"
                if a["t_close"] is None
                else (f"{a['t_close']:.2f} ({_cm(a['close_dist'])})")
            )
            n = (e.get("metrics") or {}).get("chunks", "?")
            lines.append(
                f"| {e['task']}/{e['seed']}/{e['condition']}/{e['method']} | "
                f"{e.get('failure')} | {_cm(a['closest'])} at {a['t_closest']:.2f} | "
                f"{_cm(a['final'])} | {close} | {a.get('close_chunks', '?')}/{n} | "
                f"{_cm(a.get('last_reach'))} | {e['reason'][:90]} |"
            )
        lines += ["", "</details>"]
    return lines


def no_data(ax, message: str) -> None:
    """Say on the axes that there is nothing to draw, rather than leave them empty."""
    ax.text(
        0.5,
        0.5,
        f"no data: {message}",
        ha="center",
        va="center",
        transform=ax.transAxes,
        fontsize=10,
        color="0.35",
        wrap=True,
    )


def approach_plot(entries: Sequence[Mapping], methods, out: Path) -> Path:
    """``approach.png``: every trial's closest approach by task and method, o success, x not."""
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

    tasks = list(dict.fromkeys(e["task"] for e in entries))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    rng = np.random.default_rng(0)  # horizontal jitter only
    for i, task in enumerate(tasks):
        for j, m in enumerate(methods):
            x0 = i * (len(methods) + 1) + j
            for e in entries:
                if e["task"] == task and e["method"] == m and e.get("approach"):
                    x = x0 + rng.uniform(-0.25, 0.25)
                    ok = bool(e["success"])
                    style = {"marker": "o", "facecolors": "none"} if ok else {"marker": "x"}
                    ax.scatter(x, 100 * e["approach"]["closest"], color=f"C{j}", s=22, **style)
    ticks = [i * (len(methods) + 1) + j for i in range(len(tasks)) for j in range(len(methods))]
    labels = [f"{TASK_NAMES.get(t, t)}\n{NAMES.get(m, m)}" for t in tasks for m in methods]
    ax.set_xticks(ticks, labels, fontsize=8, rotation=30, ha="right")
    ax.axhline(5.0, color="0.6", lw=0.8, ls="--", label="5 cm")
    ax.set_ylabel("closest TCP approach to the goal [cm]")
    if not any(e.get("approach") for e in entries):
        no_data(ax, "no trial recorded its approach (oracle or crashed trials only)")
    else:
        ax.scatter([], [], marker="o", facecolors="none", color="0.3", label="succeeded")
        ax.scatter([], [], marker="x", color="0.3", label="failed")
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    path = out / "approach.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plots(entries: Sequence[Mapping], methods, conditions, out: Path) -> list[Path]:
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    width = 0.8 / max(len(methods), 1)
    for i, m in enumerate(methods):
        rates = []
        for c in conditions:
            cell = [e for e in entries if e["method"] == m and e["condition"] == c]
            rates.append(np.mean([bool(e["success"]) for e in cell]) if cell else np.nan)
        ax.bar(np.arange(len(conditions)) + i * width, rates, width, label=NAMES.get(m, m))
    ax.set_xticks(np.arange(len(conditions)) + 0.4 - width / 2, conditions)
    ax.set_ylim(0, 1)
    ax.set_ylabel("success rate")
    if not entries:
        no_data(ax, "no local-skill trials")
    else:
        ax.legend()
    fig.tight_layout()
    paths.append(out / "success.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    data, labels = [], []
    for m in ("nominal_time", "mpar"):
        for c in conditions:
            v = [
                e["metrics"].get("phase_p50")
                for e in entries
                if e["method"] == m and e["condition"] == c and e.get("metrics")
            ]
            data.append([x for x in v if x is not None and math.isfinite(x)] or [np.nan])
            labels.append(f"{NAMES[m]}\n{c}")
    ax.boxplot(data, tick_labels=labels)
    ax.set_ylabel("episode P50 phase error [s]")
    if all(np.isnan(d).all() for d in data):
        no_data(ax, "no nominal-time or MPAR trial measured a phase error")
    fig.tight_layout()
    paths.append(out / "phase_error.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


REALIZATION_NOTE = (
    "Realization times per chunk are wall-clock figures, so they are kept out of this "
    "report and the trial records, which two runs write byte for byte the same: they are "
    "the evaluate stage's metrics (`metrics/evaluate.json`, `realize_*`, over the trials "
    "run this time) and its MLflow run."
)


def write_report(
    out: Path,
    entries,
    success,
    mech,
    failures,
    collisions,
    info: Mapping,
    extra: Sequence[str] = (),
) -> Path:
    """report.md and its plots under ``out`` (created); ``extra``: more markdown lines (the
    missions' section) before the local-skill plots.  Returns the report's path."""
    out.mkdir(parents=True, exist_ok=True)
    methods, conditions = info["methods"], info["conditions"]
    pngs = plots(entries, methods, conditions, out)
    if any(e.get("approach") for e in entries):
        pngs.append(approach_plot(entries, methods, out))
    shadowed = any(e.get("shadow") for e in entries)
    if shadowed:
        pngs.append(diagnostic.plot(entries, methods, out))
    lines = [
        "# Evaluation report",
        "",
        f"Preset `{info.get('preset')}`, chunk source `{info['source']}`, "
        f"{info['trials_per_cell']} paired trial(s) per task, method and condition "
        f"({len(entries)} trials).  Success is decided by the task predicates on "
        "simulator state.",
        "",
        "## Local skills under runtime disturbances (Table II)",
        "",
        *success_markdown(success, methods),
        "",
        "## Mechanism: nominal-time vs MPAR, C2/C3 (Table III)",
        "",
        *(mechanism_markdown(mech) if mech else ["Needs both nominal_time and mpar."]),
        "",
        "## Safety and failure analysis",
        "",
        "Collision-bearing runs: "
        + ", ".join(
            f"{NAMES.get(m, m)} {n}/{sum(e['method'] == m for e in entries)}"
            for m, n in collisions.items()
        ),
        "",
        "| Method | failures by class |",
        "|---|---|",
    ]
    crashes = sorted({e["reason"] for e in entries if e.get("failure") == "crash"})
    lines += [f"- crash: {r[:300]}" for r in crashes[:5]]
    for m, counts in failures.items():
        lines.append(
            f"| {NAMES.get(m, m)} | " + ", ".join(f"{k} {v}" for k, v in counts.items()) + " |"
        )
    if any(e.get("approach") for e in entries):
        lines += ["", *approach_markdown(entries, methods)]
    if shadowed:
        lines += ["", *diagnostic.markdown(entries, methods)]
    lines += ["", REALIZATION_NOTE]
    lines += ["", *(f"![{p.stem}]({p.name})" for p in pngs), "", *extra]
    return write_text(out / "report.md", "\n".join(lines))
