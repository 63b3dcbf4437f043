"""The local-skill report's failure analysis: closest approach by task and method, per trial."""

from __future__ import annotations

import math

import pytest

from pipeline.eval.report import write_report
from pipeline.eval.tables import approach_table, collision_runs, failure_counts, success_table

METHODS = ("nominal_time", "mpar")


def _entry(task, seed, method, success, closest, t_close):
    return {
        "task": task,
        "seed": seed,
        "condition": "C0",
        "method": method,
        "success": success,
        "reason": "success" if success else "gripper not commanded closed (g=0.00)",
        "failure": None if success else "gripper_not_closed",
        "collision": False,
        "metrics": {},
        "approach": {
            "closest": closest,
            "t_closest": 3.0,
            "final": closest,
            "t_close": t_close,
            "close_dist": t_close and closest,
            "close_chunks": 2 if t_close else 0,
            "last_reach": 0.015,
        },
    }


@pytest.fixture
def entries():
    return [
        _entry("grasp_rect_block", 0, "mpar", False, 0.22, None),
        _entry("grasp_rect_block", 1, "mpar", False, 0.03, 4.0),
        _entry("grasp_rect_block", 2, "mpar", True, 0.01, 3.5),
        _entry("grasp_rect_block", 0, "nominal_time", False, 0.30, None),
        _entry("store_block", 0, "mpar", True, 0.02, 2.0),
        {
            **_entry("store_block", 0, "nominal_time", False, 0.0, None),
            "approach": None,
            "failure": "crash",
            "reason": "crashed: timeout",
        },
    ]


def test_approach_table_counts_the_short_and_never_closed_failures(entries):
    t = approach_table(entries, METHODS, ("grasp_rect_block", "store_block"))
    g = t["grasp_rect_block"]["mpar"]
    assert (g["failed"], g["short"], g["never_closed"]) == (2, 1, 1)
    assert g["closest_p50"] == pytest.approx(0.125) and g["closest_p50_success"] == 0.01
    crash = t["store_block"]["nominal_time"]  # failed, but no distances to count
    assert (crash["failed"], crash["short"]) == (1, 0) and math.isnan(crash["closest_p50"])
    assert t["store_block"]["mpar"]["failed"] == 0


def test_the_report_has_the_approach_table_and_plot(entries, tmp_path):
    info = {
        "methods": list(METHODS),
        "conditions": ["C0"],
        "source": "policy",
        "trials_per_cell": 1,
        "preset": "test",
    }
    tasks = ("grasp_rect_block", "store_block")
    success = success_table(entries, METHODS, tasks, ["C0"])
    path = write_report(
        tmp_path,
        entries,
        success,
        None,
        failure_counts(entries),
        collision_runs(entries, METHODS),
        info,
    )
    text = path.read_text()
    assert "| Grasp Rect | MPAR | 2 | 1 | 1 | 12.5 | 1.0 |" in text
    assert "The 3 failed trials" in text  # the crash has no approach record
    row = "| grasp_rect_block/{}/C0/mpar | gripper_not_closed | {} |"
    assert row.format(0, "22.0 at 3.00 | 22.0 | never | 0/? | 1.5") in text
    assert row.format(1, "3.0 at 3.00 | 3.0 | 4.00 (3.0) | 2/? | 1.5") in text
    assert (tmp_path / "approach.png").stat().st_size > 1000 and "![approach](approach.png)" in text


def test_the_diagnostic_pools_the_bins_of_every_trial_of_a_method(entries, tmp_path):
    from pipeline.eval import diagnostic
    from pipeline.eval.local_skills import shadow_bins

    def errs(*rows):  # (dist, pos, grip, expert closes, policy closes)
        return [
            {
                "dist": d,
                "pos": p,
                "joint": 0.1,
                "grip": g,
                "expert_close": 3 if ec else None,
                "close": 5 if pc else None,
            }
            for d, p, g, ec, pc in rows
        ]

    shadowed = [
        {**entries[0], "shadow": shadow_bins(errs((0.3, 0.02, 1.0, 0, 0)))},
        {
            **entries[1],
            "shadow": shadow_bins(errs((0.03, 0.10, 0.5, 1, 0), (0.04, 0.06, 0.7, 1, 1))),
        },
        {**entries[3], "shadow": shadow_bins(errs((0.5, 0.2, 1.0, 0, 0)))},
    ]
    pooled = diagnostic.pool(shadowed, "mpar")
    assert [b["n"] for b in pooled] == [2, 0, 0, 1, 0]
    assert pooled[0]["pos_sum"] == pytest.approx(0.16) and pooled[0]["both_close"] == 1
    text = "\n".join(diagnostic.markdown(shadowed, METHODS))
    assert "| MPAR | 0-5 cm | 2 | 8.0 | 0.100 | 0.60 | 1/2 |" in text
    assert "| MPAR | 20-40 cm | 1 | 2.0 | 0.100 | 1.00 | - |" in text
    assert "| Nominal-time | 40+ cm | 1 | 20.0 |" in text
    assert diagnostic.plot(shadowed, METHODS, tmp_path).stat().st_size > 1000
    (tmp_path / "none").mkdir()
    empty = diagnostic.plot(entries, METHODS, tmp_path / "none")  # no trial has a diagnostic
    assert empty.stat().st_size > 1000  # "no data" on the figure, not empty axes


def test_realization_times_are_pooled_with_each_episodes_first_chunk_apart(entries):
    from pipeline.eval import diagnostic

    timed = [
        {**entries[1], "realize_ms": [300.0, 10.0, 30.0]},
        {**entries[2], "realize_ms": [250.0, 20.0]},
        {**entries[3], "realize_ms": [5.0]},
    ]
    got = diagnostic.realization_metrics(timed, METHODS)
    assert [entries[i]["method"] for i in (1, 2, 3)] == ["mpar", "mpar", "nominal_time"]
    assert got["realize_trials_mpar"] == 2 and got["realize_chunks_mpar"] == 3
    assert (got["realize_p50_ms_mpar"], got["realize_p95_ms_mpar"]) == (20.0, 29.0)
    assert got["realize_max_ms_mpar"] == 30.0
    assert (got["realize_first_p50_ms_mpar"], got["realize_first_max_ms_mpar"]) == (275.0, 300.0)
    assert got["realize_chunks_nominal_time"] == 0 and "realize_p50_ms_nominal_time" not in got
    assert got["realize_first_p50_ms_nominal_time"] == 5.0


def test_an_undefined_reduction_reads_n_a_without_a_percent_sign():
    from pipeline.eval.report import _pct, mechanism_markdown

    assert _pct(float("nan")) == "n/a" and _pct(None) == "n/a" and _pct(-2.94) == "-2.9%"
    cell = {"nominal_time": 0.0, "mpar": 0.0, "reduction_pct": float("nan")}
    mech = {
        "C2": {
            name: dict(cell) for name in ("phase_p50", "phase_p95", "skipped_arc", "repeated_arc")
        },
        "rejection_pct": dict(cell),
        "paired": {},
    }
    text = "\n".join(mechanism_markdown(mech))
    assert "n/a%" not in text and "| n/a |" in text


def test_empty_figures_say_no_data_and_full_ones_draw(entries, tmp_path, monkeypatch):
    import numpy as np
    from PIL import Image

    from pipeline.eval import report

    said = []
    real = report.no_data
    monkeypatch.setattr(report, "no_data", lambda ax, msg: (said.append(msg), real(ax, msg)))
    (tmp_path / "empty").mkdir()
    (tmp_path / "full").mkdir()
    report.plots([], list(METHODS), ["C0"], tmp_path / "empty")
    report.approach_plot([], list(METHODS), tmp_path / "empty")
    assert said == [
        "no local-skill trials",
        "no nominal-time or MPAR trial measured a phase error",
        "no trial recorded its approach (oracle or crashed trials only)",
    ]
    said.clear()
    with_phase = [{**e, "metrics": {"phase_p50": 0.1 * k}} for k, e in enumerate(entries)]
    report.plots(with_phase, list(METHODS), ["C0"], tmp_path / "full")
    report.approach_plot(entries, list(METHODS), tmp_path / "full")
    assert said == []
    for name in ("success.png", "phase_error.png", "approach.png"):
        empty = np.asarray(Image.open(tmp_path / "empty" / name).convert("L"), float)
        full = np.asarray(Image.open(tmp_path / "full" / name).convert("L"), float)
        assert empty.std() > 5 and full.std() > 5, name  # neither is a blank canvas
        if empty.shape == full.shape:
            assert np.abs(empty - full).mean() > 0.5, name
