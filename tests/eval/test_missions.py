"""Mission trials with the oracle: shards, paired variants, Tables I and IV, crashes, reuse."""

from __future__ import annotations

import json

import pytest

from pipeline.config import load_config
from pipeline.eval import mission_tables as T
from pipeline.eval import missions as M
from pipeline.eval.evaluate import run_evaluation
from pipeline.eval.mission_report import (
    cross_site_markdown,
    detection_markdown,
    recovery_markdown,
)
from pipeline.infra.executor import SerialExecutor
from pipeline.scenegraph.mission.mission_set import build_mission_set
from tests.eval.eval_support import ORACLE_SMOKE

OVERRIDES = [
    *ORACLE_SMOKE,
    "eval.timeout=20",
    "eval.missions.ablation_per_family=1",
    "mission.seeds_per_family=1",
]


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    base = tmp_path_factory.mktemp("mission_eval")
    cfg = load_config(OVERRIDES)
    missions = base / "missions"
    build_mission_set(cfg.mission, missions)
    root, report = base / "eval", base / "report"
    metrics, path = _evaluate(cfg, root, report, missions)
    return cfg, base, root, report, metrics, path


def _evaluate(cfg, root, report, missions):
    """The evaluation without a bundle: the oracle's trials, the config's runtime."""
    return run_evaluation(
        cfg.eval,
        SerialExecutor(),
        root=root,
        report_dir=report,
        runtime=cfg.runtime,
        preset=cfg.preset,
        missions=missions,
    )


def test_the_full_system_and_the_ablation_run_paired_on_the_scene(evaluated):
    _, _, root, _, metrics, _ = evaluated
    index = json.loads((root / "index.json").read_text())["trials"]
    missions = [e for e in index if e["key"].startswith("missions/")]
    assert [e["variant"] for e in missions] == ["full", "-R"]
    assert len({e["seed"] for e in missions}) == 1
    full = [e for e in missions if e["variant"] == "full"]
    assert all(e["success"] for e in full), [e["failure"] for e in full]  # oracle skills
    straight = next(e for e in missions if e["variant"] == "-R")
    assert not straight["success"] and straight["nav_collision"]
    assert metrics["n_missions"] == 2 and metrics["mission_success_full"] == 1.0
    assert metrics["mission_nav_collision_R"] == 1.0 and metrics["mission_transfer_full"] == 1.0
    record = json.loads((root / straight["key"] / M.MISSION_FILE).read_text())
    assert record["routes"][-1]["kind"] == "straight" and record["variant"] == "-R"
    tries = full[0]["local_tries"]  # the oracle's skills, watched by the failure monitor
    assert tries and all(t["ok"] and t["first"] is None and t["attempt"] == 1 for t in tries)
    assert metrics["detection_false_alarm"] == 0.0


def test_the_report_lays_out_tables_one_and_four(evaluated):
    *_, report, _, path = evaluated
    text = path.read_text()
    assert "## Cross-site missions (Table I)" in text
    assert "## Scene-graph ablation (Table IV)" in text
    assert "## Onboard failure detection (beyond the paper)" in text
    assert "| Water plant | not run | 1/1 | 0/10, 5/10 |" in text
    assert "| Transfer | 1/2 | 2/2 | N/A, 27/34, 35/35, 34/35 |" in text  # -R, Full
    assert "| Nav. collision | 1/1 | 0/1 |" in text
    assert (report / "mission_stages.png").is_file()
    assert (report / "mission_water_plant.png").is_file()
    assert "Rollout video: [mission_water_plant.mp4]" in text
    assert (report / "mission_water_plant.mp4").stat().st_size > 10_000


def test_a_second_run_reuses_every_shard(evaluated):
    cfg, base, root, _, _, _ = evaluated
    metrics, _ = _evaluate(cfg, root, base / "report2", base / "missions")
    assert metrics["n_built"] == 0 and metrics["n_cached"] == 1 + 2


def test_tables_count_stages_per_entry_and_crashes_are_failures():
    entries = [
        {
            "mission": "water_plant",
            "seed": 1,
            "variant": "full",
            "success": True,
            "interface_success": True,
            "nav_collision": False,
            "failure": None,
            "counts": {"grounding": [2, 2], "transfer": [2, 2], "handoff": [2, 2], "local": [2, 2]},
        },
        {
            "mission": "water_plant",
            "seed": 1,
            "variant": "-G",
            "success": False,
            "interface_success": False,
            "nav_collision": False,
            "failure": ["grounding", "bottle: resolved bottle_1; the mission means bottle_0"],
            "counts": {"grounding": [1, 2], "transfer": [0, 0]},
        },
        {
            "mission": "water_plant",
            "seed": 2,
            "variant": "full",
            "success": False,
            "interface_success": False,
            "nav_collision": False,
            "failure": ["crash", "boom"],
            "counts": {},
        },
    ]
    t4 = T.ablation_table(entries, ["water_plant"], ["full", "-G"])
    assert t4["full"]["interface"] == (1, 1) and t4["-G"]["interface"] == (0, 1)
    assert t4["full"]["grounding"] == (2, 2) and t4["-G"]["grounding"] == (1, 2)  # seed 1 only
    assert t4["-G"]["transfer"] == (0, 0) and t4["-G"]["mission"] == (0, 1)
    t1 = T.cross_site_table(entries, ["water_plant"])
    assert (t1["overall"]["ours"].successes, t1["overall"]["ours"].trials) == (1, 2)
    assert T.mission_failures(entries) == {
        "-G": {"grounding: wrong_instance": 1},
        "full": {"crash: crash": 1},
    }
    job = M.ShardJob(
        "r",
        "missions/water_plant/3/full",
        "h",
        {"mission": "water_plant", "seed": 3, "variant": "full", "source": "oracle"},
        M.run_mission_trial,
    )
    crashed = M.crashed_mission(job, "timed out after 600 s")
    assert crashed["failure"] == ["crash", "timed out after 600 s"] and not crashed["success"]
    with pytest.raises(ValueError, match="needs the runtime bundle"):
        M.mission_jobs(
            [],
            ".",
            ".",
            load_config(["preset=smoke"]).eval.missions,
            runtime={},
            bundle=None,
            bundle_sha=None,
        )


def test_interface_success_is_the_interface_stages_and_navigation_only():
    from pipeline.eval.mission_tables import interface_ok

    local_crash = {
        "counts": {"grounding": [3, 3], "transfer": [1, 1], "handoff": [1, 1], "local": [0, 1]},
        "nav_collision": False,
    }
    assert interface_ok(local_crash)  # the skill collided, the interface did its part
    assert not interface_ok({**local_crash, "nav_collision": True})
    assert not interface_ok({"counts": {"grounding": [2, 3]}, "nav_collision": False})
    assert not interface_ok({"counts": {}, "nav_collision": False})  # nothing grounded


def _jobs(cfg, *scenes):
    """The mission jobs of ``cfg`` on the (family, seed) ``scenes`` of a missions index."""
    entries = [
        {"mission": m, "seed": s, "stage": f"{m}/{s}/scene.usda", "graph": "g.json", "expected": {}}
        for m, s in scenes
    ]
    return M.mission_jobs(entries, ".", ".", cfg, runtime={}, bundle=None, bundle_sha=None)


def test_every_scene_runs_the_full_system_and_the_first_ones_the_ablations():
    cfg = load_config(OVERRIDES).eval.missions
    jobs = _jobs(cfg, ("water_plant", 1), ("water_plant", 2), ("store_fan_block", 1))
    assert [j.key for j in jobs] == [
        "missions/water_plant/1/full",
        "missions/water_plant/1/-R",
        "missions/water_plant/2/full",
        "missions/store_fan_block/1/full",
    ]
    assert [j.inputs["video"] for j in jobs] == [True, False, False, True]  # one per family


def test_the_recovery_variant_runs_on_every_scene_beside_the_full_system():
    cfg = load_config([*OVERRIDES, "eval.missions.variants=[full,-R,full+recovery]"]).eval.missions
    jobs = _jobs(cfg, ("water_plant", 1), ("store_fan_block", 1))
    assert [j.key for j in jobs] == [
        "missions/water_plant/1/full",
        "missions/water_plant/1/-R",
        "missions/water_plant/1/full+recovery",
        "missions/store_fan_block/1/full",
        "missions/store_fan_block/1/full+recovery",
    ]
    assert [j.inputs["video"] for j in jobs] == [True, False, False, True, False]


def _entry(seed, variant, success, retries=(), local=1):
    return {
        "mission": "water_plant",
        "seed": seed,
        "variant": variant,
        "success": success,
        "counts": {"local": [int(success), local]},
        "retries": list(retries),
    }


def test_the_recovery_table_counts_retries_triggers_and_second_tries():
    retried = {"trigger": "missed_grasp", "ok": True, "reason": "after missed_grasp", "then": True}
    refused = {"trigger": "local_timeout", "ok": False, "reason": "no route", "then": None}
    entries = [
        _entry(1, "full", False),
        _entry(2, "full", True),
        _entry(3, "full", False),  # no recovery trial on this scene: not paired
        _entry(1, T.RECOVERY, True, [retried], local=2),
        _entry(2, T.RECOVERY, True),
        _entry(2, "-R", False),
    ]
    t = T.recovery_table(entries)
    assert (t["success"].successes, t["success"].trials) == (2, 2)
    assert (t["full"].successes, t["full"].trials) == (1, 2)  # the same two scenes
    assert t["missions_retrying"] == (1, 2) and t["retries"] == 1 and t["attempts"] == (1.0, 1.5)
    assert t["triggers"] == {"missed_grasp": 1} and t["second_try"] == (1, 1)
    t = T.recovery_table([*entries, _entry(4, T.RECOVERY, False, [refused])])
    assert t["not_retried"] == {"no route": 1} and t["second_try"] == (1, 1)
    lines = "\n".join(recovery_markdown(t))
    assert "Full + recovery" in lines and "missed_grasp 1" in lines and "| 1/1 |" in lines
    cross = T.cross_site_table(entries, ["water_plant"])
    assert cross["overall"]["recovery"].successes == 2
    assert "Ours + recovery" in "\n".join(cross_site_markdown(cross))
    assert "Ours + recovery" not in "\n".join(
        cross_site_markdown(T.cross_site_table(entries[:3], ["water_plant"]))
    )


def test_the_detection_table_sets_each_tries_first_detection_against_its_verdict():
    det = [{"kind": "local_timeout", "t": 9.0}, {"kind": "missed_grasp", "t": 4.0}]
    record = {
        "records": [
            {"stage": "transfer", "step": 0, "ok": True, "details": {}, "detections": []},
            {"stage": "local", "step": 1, "ok": False, "details": {}, "detections": det},
            {"stage": "local", "step": 1, "ok": True, "details": {"attempt": 2}},
        ]
    }
    tries = M.local_tries(record)
    assert tries == [
        {"step": 1, "attempt": 1, "ok": False, "first": "missed_grasp"},  # the earliest
        {"step": 1, "attempt": 2, "ok": True, "first": None},
    ]
    silent = {"step": 3, "attempt": 1, "ok": False, "first": None}  # a failure undetected
    table = T.detection_table([{"local_tries": tries}, {"local_tries": [silent]}, {}])
    assert table["missed_grasp"] == {"success": 0, "failure": 1}
    assert table["none"] == {"success": 1, "failure": 1}
    assert sum(sum(row.values()) for row in table.values()) == 3
    assert T.detection_rates(table) == {"detection_recall": 0.5, "detection_false_alarm": 0.0}
    assert T.detection_rates(T.detection_table([])) == {
        "detection_recall": None,
        "detection_false_alarm": None,
    }
    lines = detection_markdown(table)
    assert "| missed_grasp | 0 | 1 | 1 |" in lines and "| none | 1 | 1 | 2 |" in lines
