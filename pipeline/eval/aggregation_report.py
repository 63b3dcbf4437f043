"""The report's section on closed-loop aggregation: what each round rolled out and learned.

From the aggregate stage's ``rounds.json`` (:mod:`pipeline.aggregate.stage`): per round,
the rollouts' success (the previous round's policy on fresh training scenes, through the
runtime as evaluated, conditions drawn over C0-C3), how they ended, the windows kept,
the relabel's error against a full replan, and the retrained policy's offline error.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} ({100.0 * k / n:.0f}%)" if n else "n/a"


def _cm(x) -> str:
    return "n/a" if x is None else f"{100.0 * x:.1f}"


def _num(x, digits: int = 2) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def aggregation_section(rounds_file: Path, report_dir: Path) -> list[str]:
    """Markdown lines (and ``rounds.png`` copied beside the report); [] without rounds."""
    rounds_file = Path(rounds_file)
    if not rounds_file.is_file():
        return []
    rounds = json.loads(rounds_file.read_text(encoding="utf-8"))["rounds"]
    if not rounds:
        return []
    skills = list(dict.fromkeys(s for r in rounds for s in r["by_skill"]))
    lines = [
        "## Closed-loop data aggregation",
        "",
        "Each round rolled the previous round's policy out on fresh training scenes "
        "(round 1: the policy trained on the expert's demonstrations alone), relabelled "
        "every 0.25 s window with the expert and retrained from scratch on the union. "
        "Rollout success is therefore the previous policy's, on training-distribution "
        "scenes; the final policy's is Table II's.",
        "",
        "| Round | rollouts | success | " + " | ".join(skills) + " | collisions | "
        "unrecoverable | windows kept (dropped) |",
        "|---" * (6 + len(skills)) + "|",
    ]
    for r in rounds:
        by = [_pct(*r["by_skill"].get(s, [0, 0])) for s in skills]
        lines.append(
            f"| {r['round']} | {r['rollouts']} | {_pct(r['successes'], r['rollouts'])} | "
            + " | ".join(by)
            + f" | {r['collisions']} | {r['unrecoverable']} | "
            f"{r['windows']} ({r['dropped_windows']}) |"
        )
    lines += [
        "",
        "The relabel (the plan's reference from the matched progress) against a full "
        "replan of the skill from the visited state, on one window before the grasp or "
        "release per checked rollout, and the retrained policy's offline error on the "
        "expert dataset's own held-out episodes (the train stage's, so the rounds compare):",
        "",
        "| Round | replan checks | base target P50 [cm] | joint P50 [rad] | grip agrees | "
        "offline pos L2 [cm] | near goal [cm] | grip-event recall |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rounds:
        cells = [
            r["round"],
            r.get("replan_checks", 0),
            _cm(r.get("replan_pos_m_p50")),
            _num(r.get("replan_joint_rad_p50"), 3),
            _num(r.get("replan_grip_agree_mean")),
            _cm(r.get("offline_pos_l2_m")),
            _cm(r.get("offline_near_pos_l2_m")),
            _num(r.get("offline_grip_event_recall")),
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    png = rounds_file.with_name("rounds.png")
    if png.is_file():
        shutil.copy2(png, Path(report_dir) / "aggregation_rounds.png")
        lines += ["", "![aggregation_rounds](aggregation_rounds.png)"]
    return [*lines, ""]
