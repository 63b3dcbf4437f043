"""The mission record as JSON: detections in the local records, read back, old records too."""

from __future__ import annotations

import json

import pytest

from pipeline.runtime.episode.detect import DROPPED_PAYLOAD, LOCAL_TIMEOUT, Detection
from pipeline.scenegraph.mission.outcome import MissionResult, StageRecord

RECORD_KEYS = ["stage", "step", "ok", "reason", "t_start", "t_end", "details"]
RESULT_KEYS = [
    "mission", "seed", "ablation", "instruction", "plan", "records", "milestones",
    "expected_milestones", "collision", "nav_collision", "payload_loss", "warning",
    "terminated", "duration", "path", "routes", "wall_s", "success", "interface_success",
    "counts", "failure", "graph_changes", "retries",
]  # fmt: skip


def mission() -> MissionResult:
    drop = Detection(DROPPED_PAYLOAD, 9.5, {"pad_left": 0.0, "pad_right": 0.01}, "dropped")
    late = Detection(LOCAL_TIMEOUT, 20.0, {"elapsed": 12.0, "budget": 12.0}, "timeout")
    res = MissionResult("water_plant", 3, None, "water the plant", None, expected_milestones=2)
    res.records += [
        StageRecord("grounding", -1, True, "the one right instance", details={"node": "b"}),
        StageRecord("transfer", 0, True, "flown", 0.0, 2.5, {"route": "topology"}),
        StageRecord("local", 1, True, "success", 2.5, 8.0, {"skill": "grasp_bottle"}),
        StageRecord("local", 4, False, "bottle not grasped", 8.0, 20.0, {}, [drop, late]),
    ]
    res.milestones += [True, False]
    res.duration, res.path = 20.0, {"t": [0.0, 20.0], "pos": [[0, 0, 1], [1, 2, 1]]}
    return res


def test_detections_are_each_records_last_key_and_the_old_keys_keep_their_order():
    d = json.loads(json.dumps(mission().to_json()))
    assert list(d) == RESULT_KEYS
    assert all(list(r) == [*RECORD_KEYS, "detections"] for r in d["records"])
    assert [x["kind"] for x in d["records"][3]["detections"]] == [DROPPED_PAYLOAD, LOCAL_TIMEOUT]
    assert d["records"][3]["detections"][0]["signal"] == {"pad_left": 0.0, "pad_right": 0.01}
    assert d["records"][2]["detections"] == [] and d["failure"] == ["local", "bottle not grasped"]


def test_a_mission_record_round_trips_through_json():
    res = mission()
    back = MissionResult.from_json(json.loads(json.dumps(res.to_json())))
    assert back.records == res.records and back.to_json() == res.to_json()
    assert [(s, d.kind) for s, d in back.detections()] == [(4, DROPPED_PAYLOAD), (4, LOCAL_TIMEOUT)]
    assert back.trace == {} and not back.success


def test_a_record_written_before_detections_existed_still_loads():
    old = json.loads(json.dumps(mission().to_json()))
    for r in old["records"]:
        del r["detections"]
    old["variant"] = "full"  # a key the evaluation adds: not the result's, left out
    back = MissionResult.from_json(old)
    assert [r.detections for r in back.records] == [[], [], [], []]
    assert [r.reason for r in back.records] == [r.reason for r in mission().records]
    assert back.milestones == [True, False] and back.path == old["path"]


def test_a_malformed_record_is_refused_with_where_it_is():
    bad = json.loads(json.dumps(mission().to_json()))
    bad["records"][3]["detections"][1] = {"kind": LOCAL_TIMEOUT, "t": 1.0}
    with pytest.raises(ValueError, match=r"records\[3\]\.detections\[1\]: a detection needs"):
        MissionResult.from_json(bad)
    bad["records"][3] = {"stage": "local", "step": 4}
    with pytest.raises(ValueError, match=r"records\[3\]: missing keys \['ok', 'reason'\]"):
        MissionResult.from_json(bad)
    with pytest.raises(ValueError, match=r"mission result has no \['seed', 'ablation'"):
        MissionResult.from_json({"mission": None})
