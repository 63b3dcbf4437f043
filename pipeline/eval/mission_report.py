"""The mission part of the evaluation report: Tables I and IV beside the paper's, plots.

:func:`mission_section` returns the markdown lines (Table I, Table IV, the
failure analysis) and writes ``mission_stages.png`` (stage-level success rate
per variant) and one ``mission_<family>.png`` per family (the first full-system
trial's plot: scene, free-space cells, route, handoff region and the executed
trajectory) into the report folder.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.eval.mission_tables import (
    DETECTIONS,
    FAMILY_NAMES,
    PAPER_ABLATION,
    PAPER_CROSS_SITE,
    SHOWN_VARIANTS,
    STAGES,
    VARIANT_NAMES,
    VERDICTS,
)


def _frac(pair) -> str:
    k, n = pair
    return f"{k}/{n}" if n else "N/A"


def cross_site_markdown(table: Mapping) -> list[str]:
    rec = table["overall"].get("recovery") is not None  # the full+recovery column
    head = "| Task | Whole-task VLA | Ours |" + (" Ours + recovery |" if rec else "")
    lines = [head + " paper (whole-task, ours) |", "|---" * (5 if rec else 4) + "|"]
    for f, row in table["family"].items():
        base = row["baseline"]
        b = f"{base.successes}/{base.trials}" if base else "not run"
        o, r = row["ours"], row.get("recovery")
        extra = (f" {r.successes}/{r.trials} |" if r else " not run |") if rec else ""
        paper = ", ".join(PAPER_CROSS_SITE.get(f, ("-", "-")))
        lines.append(
            f"| {FAMILY_NAMES.get(f, f)} | {b} | {o.successes}/{o.trials} |{extra} {paper} |"
        )
    ov = table["overall"]
    base = str(ov["baseline"]) if ov["baseline"] else "not run"
    extra = f" {ov['recovery']} |" if rec else ""
    paper = "0/50, 21/50 (42.0%, 95% CI 29.4-55.8)"
    lines.append(f"| **Overall** | {base} | {ov['ours']} |{extra} {paper} |")
    return lines


def recovery_markdown(table: Mapping) -> list[str]:
    """The full+recovery section: beyond the paper, so no paper column."""
    k, n = table["missions_retrying"]
    second = _frac(table["second_try"])
    triggers = ", ".join(f"{t} {c}" for t, c in table["triggers"].items()) or "none"
    refused = ", ".join(f"{t} ({c})" for t, c in table["not_retried"].items()) or "none"
    return [
        "## Full system with recovery (beyond the paper)",
        "",
        "On a local failure the onboard monitor detected, the executor retreats, "
        "re-observes (depth + segmentation, the online Scene Graph update), re-grounds the "
        "target, flies to a new verified handoff and tries again (`runtime.recovery`).",
        "",
        "| | Full | Full + recovery |",
        "|---|---|---|",
        f"| Mission success (same scenes) | {table['full']} | {table['success']} |",
        f"| Missions with a retry | - | {k}/{n} |",
        "| Local-skill tries per mission | {:.2f} | {:.2f} |".format(*table["attempts"]),
        f"| Retries by trigger | - | {triggers} |",
        f"| Retries refused (why) | - | {refused} |",
        f"| Success of the try after a retry | - | {second} |",
        "",
    ]


def detection_markdown(table: Mapping[str, Mapping[str, int]]) -> list[str]:
    """The onboard failure monitor against the predicates, over every local-skill try."""
    lines = [
        "## Onboard failure detection (beyond the paper)",
        "",
        "Every local-skill try of every mission trial: the failure monitor's first detection "
        "(gripper joints, pad forces and the robot's state only) against the success "
        "predicate's verdict. Without recovery the detections decide nothing.",
        "",
        "| First detection | " + " | ".join(v.capitalize() for v in VERDICTS) + " | Total |",
        "|---" * (len(VERDICTS) + 2) + "|",
    ]
    for k in DETECTIONS:
        row = [table[k][v] for v in VERDICTS]
        lines.append(f"| {k} | " + " | ".join(map(str, row)) + f" | {sum(row)} |")
    return [*lines, ""]


def ablation_markdown(table: Mapping, families: Sequence[str]) -> list[str]:
    variants = [v for v in SHOWN_VARIANTS if v in table]
    head = " | ".join(VARIANT_NAMES[v] for v in variants)
    blank = " |" * (len(variants) + 1)
    lines = [
        f"| Metric | {head} | paper (-G, -R, -H, Full) |",
        "|---" * (len(variants) + 2) + "|",
        "| *stage-level* |" + blank,
    ]
    for s in STAGES:
        ours = " | ".join(_frac(table[v][s]) for v in variants)
        lines.append(f"| {s.capitalize()} | {ours} | {', '.join(PAPER_ABLATION[s])} |")
    lines.append("| *episode-level* |" + " |" * (len(variants) + 1))
    rows = [
        ("interface", "Interface"),
        *((f, FAMILY_NAMES.get(f, f)) for f in families),
        ("mission", "Mission"),
        ("nav_collision", "Nav. collision"),
    ]
    for key, label in rows:
        ours = " | ".join(_frac(table[v][key]) for v in variants)
        paper = ", ".join(PAPER_ABLATION.get(key, ("-",) * 4))
        lines.append(f"| {label} | {ours} | {paper} |")
    return lines


def stage_plot(table: Mapping, out: Path) -> Path:
    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path

    variants = [v for v in SHOWN_VARIANTS if v in table]
    keys = [*STAGES, "interface", "mission"]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    width = 0.8 / max(len(variants), 1)
    for i, v in enumerate(variants):
        rates = [table[v][k][0] / table[v][k][1] if table[v][k][1] else np.nan for k in keys]
        ax.bar(np.arange(len(keys)) + i * width, rates, width, label=VARIANT_NAMES[v])
    ax.set_xticks(np.arange(len(keys)) + 0.4 - width / 2, keys)
    ax.set_ylim(0, 1.3)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_ylabel("success / entered")
    ax.legend(ncols=len(variants), loc="upper center")
    fig.tight_layout()
    path = out / "mission_stages.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def mission_section(
    out: Path,
    entries: Sequence[Mapping],
    root: Path,
    cross: Mapping,
    ablation: Mapping | None,
    failures: Mapping,
    families: Sequence[str],
    ablation_families: Sequence[str],
) -> list[str]:
    """The report's mission lines; writes the mission plots into ``out`` (module doc)."""
    n_full = sum(e["variant"] == "full" for e in entries)
    lines = [
        "## Cross-site missions (Table I)",
        "",
        f"{n_full} full-system missions (local skills from the `{entries[0]['source']}` "
        "source, MPAR).  Success needs every milestone's predicate, in order, on "
        "simulator state, with no collision, payload loss or terminated step.  The "
        "whole-task VLA is the monolithic policy trained on complete missions with the "
        "same recipe, run from the mission start with the mission instruction through "
        'MPAR and judged by the same milestone predicates in order ("not run" where '
        "it was not).",
        "",
        *cross_site_markdown(cross),
        "",
    ]
    if ablation:
        lines += [
            "## Scene-graph ablation (Table IV)",
            "",
            "Paired scenes (the first of each ablation family); grounding is counted per "
            "target reference, transfer per Navigate entered, handoff per completed "
            "transfer, local per skill invoked.",
            "",
            *ablation_markdown(ablation, ablation_families),
            "",
            f"![mission_stages]({stage_plot(ablation, out).name})",
            "",
        ]
    lines += ["### Mission failures by stage and reason", "", "| Variant | failures |", "|---|---|"]
    for v, counts in failures.items():
        lines.append(
            f"| {VARIANT_NAMES.get(v, v)} | "
            + ", ".join(f"{k} {n}" for k, n in counts.items())
            + " |"
        )
    lines.append("")
    for f in families:
        first = next((e for e in entries if e["mission"] == f and e["variant"] == "full"), None)
        src = root / first["key"] / "mission.png" if first else None
        if src is not None and src.is_file():
            dst = out / f"mission_{f}.png"
            shutil.copyfile(src, dst)
            verdict = "success" if first["success"] else f"failed: {first['failure'][0]}"
            lines += [
                f"{FAMILY_NAMES.get(f, f)}, seed {first['seed']} ({verdict}):",
                "",
                f"![mission_{f}]({dst.name})",
                "",
            ]
            video = root / first["key"] / "mission.mp4"
            if video.is_file():
                shutil.copyfile(video, out / f"mission_{f}.mp4")
                lines += [f"Rollout video: [mission_{f}.mp4](mission_{f}.mp4)", ""]
    return lines
