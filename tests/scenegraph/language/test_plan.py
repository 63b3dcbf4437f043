"""Mission plans (paper, Sec. VI-A): JSON schema, executability checks, milestones."""

from __future__ import annotations

import json

import pytest

from pipeline import constants as C
from pipeline.scenegraph.graph.model import Viewer
from pipeline.scenegraph.language.composer import fixed_plan
from pipeline.scenegraph.language.plan import (
    PLAN_SCHEMA,
    ExecuteVLA,
    MissionPlan,
    Navigate,
    PlanError,
    Recover,
    query_from_json,
)
from pipeline.scenegraph.language.resolver import Query
from pipeline.tasks.skills import MISSION_SPECS

RED = {"category": "bottle", "attributes": {"colour": "red"}, "relations": [["on", "table"]]}
POT = {"category": "plant_pot"}
BIN = {"category": "trash_bin"}


def water_then_discard() -> dict:
    """A valid plan: grasp, retreat, water, discard (nine steps)."""
    data = {
        "mission": "water_then_discard",
        "instruction": "water the plant with the red bottle, then throw it away",
        "steps": [
            {"step": "navigate", "target": RED, "purpose": "grasp_bottle"},
            {
                "step": "execute_vla",
                "skill": "grasp_bottle",
                "target": RED,
                "receptacle": None,
                "instruction": "pick up the red bottle",
            },
            {"step": "recover", "kind": "retreat", "target": RED},
            {"step": "navigate", "target": POT, "purpose": "water_plant"},
            {"step": "recover", "kind": "rehover"},
            {
                "step": "execute_vla",
                "skill": "water_plant",
                "target": RED,
                "receptacle": POT,
                "instruction": "water the plant in the flower pot with the red bottle",
            },
            {"step": "recover", "kind": "retreat"},
            {"step": "navigate", "target": BIN, "purpose": "discard_bottle"},
            {
                "step": "execute_vla",
                "skill": "discard_bottle",
                "target": RED,
                "receptacle": BIN,
                "instruction": "throw the red bottle into the trash bin",
            },
        ],
    }
    return json.loads(json.dumps(data))  # no shared sub-objects


def test_a_valid_plan_round_trips_and_claims_its_milestones():
    plan = MissionPlan.from_json(water_then_discard())
    assert [s.step for s in plan.steps] == [
        "navigate",
        "execute_vla",
        "recover",
        "navigate",
        "recover",
        "execute_vla",
        "recover",
        "navigate",
        "execute_vla",
    ]
    assert plan.steps[1].target == Query("bottle", {"colour": "red"}, [("on", "table")])
    assert plan.steps[5].site == Query("plant_pot")  # held target: go to the receptacle
    assert MissionPlan.from_json(plan.to_json()) == plan
    assert plan.milestones() == MISSION_SPECS["water_then_discard"].milestones
    spec = plan.mission_spec()
    assert spec.name == "water_then_discard" and spec.instructions == (plan.instruction,)
    assert [(i, f) for i, f, _ in plan.queries()][:3] == [
        (0, "target"),
        (1, "target"),
        (2, "target"),
    ]


@pytest.mark.parametrize("mission", C.MISSIONS)
def test_fixed_plans_load_validate_and_match_their_family(mission):
    plan = fixed_plan(mission)
    assert plan.mission == mission
    assert plan.milestones() == MISSION_SPECS[mission].milestones
    assert plan.mission_spec().name == mission
    assert MissionPlan.from_json(plan.to_json()) == plan


def test_the_schema_accepts_what_the_codec_writes():
    jsonschema = pytest.importorskip("jsonschema")
    for mission in C.MISSIONS:
        jsonschema.validate(fixed_plan(mission).to_json(), PLAN_SCHEMA)
    jsonschema.validate(MissionPlan.from_json(water_then_discard()).to_json(), PLAN_SCHEMA)


_DELETE = object()
METRIC = "never by metric coordinates"
MALFORMED = [  # (where to change, new value or _DELETE, the error expected)
    ("steps.0.target", 1.5, rf"steps\[0\]\.target \(navigate\): .*a number \(1\.5\).*{METRIC}"),
    ("steps.3.target", [1.0, 2.0, 0.5], rf"steps\[3\]\.target \(navigate\): .*list of.*{METRIC}"),
    ("steps.1.position", [0.1, 0.2], r"steps\[1\] \(execute_vla\): key 'position' gives metric"),
    ("steps.5.receptacle", {"category": "plant_pot", "pos": [1]}, r"steps\[5\].receptacle .*'pos'"),
    ("steps.1.target.attributes.colour", 0.3, rf"steps\[1\]\.target\.colour \(exec.*{METRIC}"),
    ("steps.3.target.relations", [["near", [2.0, 1.0]]], rf"target\.relations\[0\] .*{METRIC}"),
    ("steps.3.target.relations", [["near", "0.5"]], r"relation target '0\.5' is a number"),
    ("steps.1.instruction", "move 0.5 m forward", r"steps\[1\]\.instruction .*metric"),
    ("steps.1.skill", "grasp_cup", r"steps\[1\]\.skill \(execute_vla\): unknown skill 'grasp_cup'"),
    ("steps.0.purpose", "fly", r"steps\[0\]\.purpose \(navigate\): unknown skill 'fly'"),
    ("steps.5.receptacle", None, r"steps\[5\]\.receptacle .*'water_plant' needs a plant_pot"),
    ("steps.1.receptacle", POT, r"steps\[1\]\.receptacle .*'grasp_bottle' takes no receptacle"),
    ("steps.5.receptacle", BIN, r"steps\[5\]\.receptacle .*needs a plant_pot, not 'trash_bin'"),
    ("steps.1.target", {"category": "cup"}, r"steps\[1\]\.target .*acts on bottle, not 'cup'"),
    ("steps.3", _DELETE, r"steps\[4\] \(execute_vla\): .*'water_plant' is not preceded by a nav"),
    ("steps.3.target", BIN, r"steps\[5\]\.receptacle .*goes to 'trash_bin'.*needs 'plant_pot'"),
    ("steps.3.purpose", "discard_bottle", r"steps\[5\]\.skill .*navigate for 'discard_bottle'"),
    ("steps.7.purpose", "water_plant", r"steps\[8\]\.skill .*navigate for 'water_plant'"),
    ("steps.4.kind", "retreat", r"steps\[4\]\.kind \(recover\): a 'retreat' between the navigate"),
    ("steps.4.kind", "land", r"steps\[4\]\.kind \(recover\): unknown recovery kind 'land'"),
    ("steps.0.step", "fly_to", r"steps\[0\]\.step: 'step' must be one of navigate, execute_vla"),
    ("steps.0.purpose", _DELETE, r"steps\[0\] \(navigate\): missing 'purpose'"),
    ("steps.0.speed", 2, r"steps\[0\] \(navigate\): unknown key 'speed'"),
    ("steps.0.target.attributes", {"size": "big"}, r"steps\[0\]\.target .*unknown attribute 'siz"),
    ("steps.0.target.relations", [["besides", "table"]], r"unknown relation 'besides'"),
    ("steps.0.target.relations", [[True, "table"]], r"relation name True is not a string \(YAML"),
    ("steps.5.target", {"category": "bottle", "attributes": {"colour": "blue"}},
     r"steps\[5\]\.target .*'bottle\[colour=blue\]' is not the object grasped at steps\[1\]"),
    ("mission", "water_plant", r"plan steps: mission 'water_plant' runs \['grasp_bottle', 'water_"),
    ("mission", "dance", r"mission plan mission: unknown mission 'dance'"),
    ("steps", [], r"mission plan steps: must be a non-empty list"),
    ("version", 2, r"mission plan format: format/version must be"),
    ("plan", "x", r"mission plan: unknown key 'plan'"),
]  # fmt: skip


@pytest.mark.parametrize("where, value, message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_plans_name_the_step_and_field(where, value, message):
    data = water_then_discard()
    *path, last = where.split(".")
    node = data
    for key in path:
        node = node[int(key)] if isinstance(node, list) else node[key]
    key = int(last) if isinstance(node, list) else last
    if value is _DELETE:
        del node[key]
    else:
        node[key] = value
    with pytest.raises(PlanError, match=message):
        MissionPlan.from_json(data)


def test_errors_carry_the_step_and_field():
    data = water_then_discard()
    data["steps"][5]["receptacle"] = None
    with pytest.raises(PlanError) as info:
        MissionPlan.from_json(data)
    assert (info.value.step, info.value.field, info.value.kind) == (5, "receptacle", "execute_vla")
    for bad in ([], "steps", 3):
        with pytest.raises(PlanError, match="mission plan: expected a JSON object"):
            MissionPlan.from_json(bad)


def test_dataclasses_check_themselves():
    bottle = Query("bottle")
    with pytest.raises(PlanError, match=r"target: expected a graph query, got a list of numbers"):
        Navigate([1.0, 2.0, 3.0], "grasp_bottle")
    with pytest.raises(PlanError, match="not a metric Viewer"):
        Navigate(Query("bottle", frame=Viewer((1.0, 2.0, 0.0), 0.0)), "grasp_bottle")
    with pytest.raises(PlanError, match="has no steps"):
        MissionPlan(())
    grasp = ExecuteVLA("grasp_bottle", bottle, None, "pick up the bottle")
    with pytest.raises(PlanError, match=r"steps\[1\] \(navigate\): the navigate at steps\[0\]"):
        MissionPlan((Navigate(bottle, "grasp_bottle"), Navigate(bottle, "grasp_bottle"), grasp))
    with pytest.raises(
        PlanError, match=r"steps\[0\] \(navigate\): the navigate for 'grasp_bottle' has no"
    ):
        MissionPlan((Navigate(bottle, "grasp_bottle"),))
    twice = (Navigate(bottle, "grasp_bottle"), grasp, Navigate(bottle, "grasp_bottle"), grasp)
    with pytest.raises(
        PlanError, match=r"steps\[3\]\.skill \(execute_vla\): the gripper still holds"
    ):
        MissionPlan(twice)
    plan = MissionPlan((Recover("rehover"), Navigate(bottle, "grasp_bottle"), grasp))
    assert plan.milestones()[0].skill == "grasp_bottle" and plan.mission is None


def test_a_held_target_may_be_named_by_the_held_attribute_and_queries_parse():
    data = water_then_discard()
    data["steps"][5]["target"] = {"category": "bottle", "attributes": {"held": True}}
    assert MissionPlan.from_json(data).steps[5].target == Query("bottle", {"held": True})
    q = query_from_json(
        {
            "category": "bottle",
            "relations": [["left_of", {"category": "cup", "attributes": {"colour": "blue"}}]],
            "frame": "start",
        }
    )
    assert q == Query("bottle", (), [("left_of", Query("cup", {"colour": "blue"}))], "start")


def test_head_noun_milestones_need_the_graph(scenes):
    _, graph = scenes[("store_block", 3)]
    block = Query("block", {"colour": "red"})
    box = Query("storage_box")
    plan = MissionPlan(
        (
            Navigate(block, "grasp_rect_block"),
            ExecuteVLA("grasp_rect_block", block, None, "pick up the red block"),
            Navigate(box, "store_block"),
            ExecuteVLA("store_block", block, box, "put the red block into the storage box"),
        )
    )
    # grasp_rect_block only accepts rect_block; store_block accepts rect or fan blocks
    with pytest.raises(PlanError, match=r"steps\[3\]\.target: category 'block' could be"):
        plan.milestones()
    assert plan.mission_spec(graph).name == "store_rect_block"
    held = Query("rect_block", {"held": True})
    mixed = MissionPlan((Navigate(box, "store_block"), ExecuteVLA("store_block", held, box, "x")))
    with pytest.raises(PlanError, match="are no mission family's"):
        mixed.mission_spec()
