"""The aggregate stage's bookkeeping: a round is reused only whole and with the same key."""

from __future__ import annotations

import json

from pipeline.aggregate.stage import ROUND_MARKER, _reused, round_summary


def test_a_round_is_reused_only_with_its_key_and_every_part_present(tmp_path):
    rdir = tmp_path / "round1"
    for part in ("dataset", "features", "policy/final"):
        (rdir / part).mkdir(parents=True)
    assert _reused(rdir, "k1") is None  # no marker: built
    (rdir / ROUND_MARKER).write_text(json.dumps({"key": "k1", "summary": {"round": 1}}))
    assert _reused(rdir, "k1") == {"round": 1}
    assert _reused(rdir, "k2") is None  # other rollouts, settings or code
    (rdir / "policy" / "final").rmdir()
    assert _reused(rdir, "k1") is None  # a part is missing
    (rdir / ROUND_MARKER).write_text("{not json")
    assert _reused(rdir, "k1") is None


def test_the_round_summary_counts_how_rollouts_ended():
    rec = {
        "skill": "store_block",
        "success": False,
        "collision": False,
        "unrecoverable": None,
        "n_windows": 10,
        "n_recorded": 12,
    }
    records = [
        {**rec, "success": True},
        rec,
        {**rec, "collision": True, "skill": "water_plant"},
        {**rec, "crashed": True, "n_windows": 0, "n_recorded": 0},
        {**rec, "replan": {"pos_m": 0.1, "joint_rad": 0.2, "grip_agree": 1.0}},
        {**rec, "replan": {"error": "goal unreachable"}},
    ]
    out = round_summary(records)
    assert out["rollouts"] == 6 and out["successes"] == 1 and out["success_rate"] == 0.1667
    assert out["collisions"] == 1 and out["crashed"] == 1
    assert out["windows"] == 50 and out["dropped_windows"] == 10
    assert out["by_skill"] == {"store_block": [1, 5], "water_plant": [0, 1]}
    assert out["replan_checks"] == 1 and out["replan_failed"] == 1
    assert out["replan_pos_m_p50"] == 0.1
