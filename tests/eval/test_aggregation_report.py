"""The report's aggregation section: one row per round from the aggregate stage's rounds.json."""

from __future__ import annotations

import json

from pipeline.eval.aggregation_report import aggregation_section


def _round(r: int, wins: int) -> dict:
    return {
        "round": r,
        "rollouts": 4,
        "successes": wins,
        "collisions": 1,
        "unrecoverable": 1,
        "windows": 120,
        "dropped_windows": 3,
        "by_skill": {"grasp_bottle": [wins, 2], "store_block": [0, 2]},
        "replan_checks": 2,
        "replan_pos_m_p50": 0.0937,
        "replan_joint_rad_p50": 0.1488,
        "replan_grip_agree_mean": 0.9,
        "offline_pos_l2_m": 0.05,
        "offline_near_pos_l2_m": 0.021,
        "offline_grip_event_recall": 0.6789,
    }


def test_each_round_is_a_row_and_the_plot_is_copied_beside_the_report(tmp_path):
    agg, report = tmp_path / "aggregate", tmp_path / "report"
    agg.mkdir()
    report.mkdir()
    (agg / "rounds.json").write_text(json.dumps({"rounds": [_round(1, 1), _round(2, 2)]}))
    (agg / "rounds.png").write_bytes(b"\x89PNG")
    lines = aggregation_section(agg / "rounds.json", report)
    text = "\n".join(lines)
    assert lines[0] == "## Closed-loop data aggregation"
    assert "| 1 | 4 | 1/4 (25%) | 1/2 (50%) | 0/2 (0%) | 1 | 1 | 120 (3) |" in text
    assert "| 2 | 4 | 2/4 (50%) | 2/2 (100%) |" in text
    assert "| 1 | 2 | 9.4 | 0.149 | 0.90 | 5.0 | 2.1 | 0.68 |" in text
    assert (report / "aggregation_rounds.png").read_bytes() == b"\x89PNG"
    assert "![aggregation_rounds](aggregation_rounds.png)" in text


def test_no_rounds_or_no_file_gives_no_section(tmp_path):
    assert aggregation_section(tmp_path / "missing.json", tmp_path) == []
    (tmp_path / "rounds.json").write_text(json.dumps({"rounds": []}))
    assert aggregation_section(tmp_path / "rounds.json", tmp_path) == []
