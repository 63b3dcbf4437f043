"""Mission composers (paper, Sec. VI-A): rules, fixed YAML plans, an LLM behind a fake server.

No generated layout holds every object of a cross-site mission: a local-skill
layout has one site's objects (a grasp layout: target plus distractors on
one table; a held-object layout: the receptacle plus distractors, the target
in the gripper).  The environment is drawn first from the seed, so layouts
of one seed share their static prims: :func:`mission_layout` joins the
grasp layout at site A with the receptacles of the same seed's held-object
layouts pinned to site B (``SceneRequest.site``) - the cross-site scene of
Sec. VII-A.  ``unique=True`` drops the same-category distractors, so that the
missions' own phrasings ("water the plant") name one bottle.
"""

from __future__ import annotations

import json
import socket
import threading
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from pipeline import constants as C
from pipeline.scene.layout import SceneLayout
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.requests import SKILL_REQUESTS
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.language.composer import (
    ComposerUnavailable,
    CompositionError,
    FixedPlanComposer,
    RuleComposer,
    composer_from_config,
    fixed_plan,
    ground_plan,
    load_plan,
    recognise,
)
from pipeline.scenegraph.language.llm import LlmComposer, LlmError, LlmReplyError, graph_context
from pipeline.scenegraph.language.plan import ExecuteVLA, MissionPlan, Navigate
from pipeline.scenegraph.language.resolver import Query, resolve
from pipeline.tasks.referring import NOUNS
from pipeline.tasks.skills import MISSION_SPECS

GRASP = {"bottle": "grasp_bottle", "rect_block": "grasp_rect_block", "fan_block": "grasp_fan_block"}
HELD = {"plant_pot": "water_plant", "trash_bin": "discard_bottle", "storage_box": "store_block"}
SEEDS = (0, 1)


def mission_layout(mission: str, seed: int, unique: bool = False) -> SceneLayout:
    """The grasp layout at site A plus the mission's receptacles at site B (module docstring)."""
    spec = MISSION_SPECS[mission]
    task = GRASP[spec.milestones[0].target]
    pick = layout_for_seed(task, seed, request=replace(SKILL_REQUESTS[task], site="site_a"))
    target = pick.asset(pick.target_id)
    assets = [a for a in pick.assets if not unique or a is target or a.category != target.category]
    for cat in dict.fromkeys(m.receptacle for m in spec.milestones if m.receptacle):
        req = replace(SKILL_REQUESTS[HELD[cat]], site="site_b")
        held = layout_for_seed(HELD[cat], seed, request=req)
        assert held.static == pick.static  # one seed, one environment
        assets.append(held.asset(held.receptacle_id))
    rec = next(a.instance_id for a in assets if a.category in HELD)
    return SceneLayout(seed, mission, pick.static, tuple(assets), pick.uam, pick.target_id, rec)


@pytest.fixture(scope="module")
def missions():
    """(mission, seed, unique) -> (layout, graph), for every family."""
    out = {}
    for mission in C.MISSIONS:
        for seed, unique in [*((s, False) for s in SEEDS), (0, True)]:
            layout = mission_layout(mission, seed, unique)
            out[(mission, seed, unique)] = (layout, build_scene_graph(layout))
    return out


def _name(layout: SceneLayout, category: str) -> str:
    """``the <colour> <noun>`` of the layout's one ``category`` asset (target or receptacle)."""
    iid = layout.target_id if category in GRASP else None
    asset = layout.asset(iid) if iid else next(a for a in layout.assets if a.category == category)
    return f"the {asset.color} {NOUNS[category]}"


PHRASINGS = {
    "water_plant": [
        "water the plant with {obj}", "grab {obj} and water {pot}",
        "pour water from {obj} into {pot}", "{pot} needs watering: fetch {obj}",
        "take {obj} from the table at site A and water the flowers at site B",
        "use {obj} to water the plant",
    ],
    "water_then_discard": [
        "water {pot} with {obj}, then throw it away",
        "throw {obj} into {bin} after watering the plant",
        "use {obj} to water the plant and discard it in {bin} afterwards",
        "pick up {obj}, water {pot} and toss the bottle in the trash",
    ],
    "discard_empty_bottle": [
        "throw {obj} into {bin}", "discard {obj}", "get rid of {obj}",
        "put {obj} in the garbage can", "dispose of {obj} in {bin} by the table",
    ],
    "store_rect_block": [
        "put {obj} into {box}", "store {obj}", "stow {obj} in the crate",
        "place {obj} in {box} at site B", "{obj} goes into {box}: store it",
    ],
    "store_fan_block": [
        "put {obj} into {box}", "store {obj}", "pack {obj} into the box",
        "place {obj} in {box} at site B",
    ],
}  # fmt: skip


def _expected(mission: str, layout: SceneLayout) -> list[tuple]:
    """(step, skill or kind, target id, receptacle id) of the mission on ``layout``."""
    ids = {a.category: a.instance_id for a in layout.assets if a.category in HELD}
    obj = layout.target_id
    out = []
    for m in MISSION_SPECS[mission].milestones:
        site = ids[m.receptacle] if m.receptacle else obj
        rec = ids[m.receptacle] if m.receptacle else None
        out += [
            ("navigate", m.skill, site, None),
            ("execute_vla", m.skill, obj, rec),
            ("recover", "retreat", site, None),
        ]
    return out


def _steps(plan: MissionPlan, graph) -> list[tuple]:
    bound = ground_plan(plan, graph)
    name = {"navigate": "purpose", "execute_vla": "skill", "recover": "kind"}
    return [
        (s.step, getattr(s, name[s.step]), bound.get((i, "target")), bound.get((i, "receptacle")))
        for i, s in enumerate(plan.steps)
    ]


@pytest.mark.parametrize("mission", C.MISSIONS)
@pytest.mark.parametrize("seed", SEEDS)
def test_every_family_and_phrasing_composes_its_plan(missions, mission, seed):
    layout, graph = missions[(mission, seed, False)]
    names = {
        k: _name(layout, c)
        for k, c in (("pot", "plant_pot"), ("bin", "trash_bin"), ("box", "storage_box"))
        if any(a.category == c for a in layout.assets)
    }
    names["obj"] = _name(layout, layout.asset(layout.target_id).category)
    for text in PHRASINGS[mission]:
        plan = RuleComposer().compose(text.format(**names), graph)
        assert plan.mission == mission, text
        assert _steps(plan, graph) == _expected(mission, layout), text
        assert plan.mission_spec().milestones == MISSION_SPECS[mission].milestones
    assert plan.steps[1].instruction == f"pick up {names['obj']}"


@pytest.mark.parametrize("mission", C.MISSIONS)
def test_the_missions_own_phrasings_ground_when_unique_and_are_rejected_when_not(missions, mission):
    layout, graph = missions[(mission, 0, True)]
    _, crowded = missions[(mission, 0, False)]
    for text in MISSION_SPECS[mission].instructions:
        plan = RuleComposer().compose(text, graph)
        assert _steps(plan, graph) == _expected(mission, layout)
        assert plan == RuleComposer().compose(text, graph)  # deterministic
        with pytest.raises(CompositionError, match="is ambiguous: 2 candidates") as info:
            RuleComposer().compose(text, crowded)
        assert info.value.reason == "ambiguous" and len(info.value.candidates) == 2
        assert all(c in str(info.value) for c in info.value.candidates)
    short = RuleComposer(retreat=False).compose(MISSION_SPECS[mission].instructions[0], graph)
    assert [s.step for s in short.steps] == ["navigate", "execute_vla"] * len(short.executions)


def test_the_vla_instructions_follow_the_skill_templates(missions):
    layout, graph = missions[("water_then_discard", 0, False)]
    plan = RuleComposer().compose("water the plant with the red bottle, then bin it", graph)
    texts = [s.instruction for _, s in plan.executions]
    pot, bin_ = _name(layout, "plant_pot"), _name(layout, "trash_bin")
    assert texts == [
        "pick up the red bottle",
        f"water the plant in {pot} with the red bottle",
        f"throw the red bottle into {bin_}",
    ]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(
    "words, relation",
    [("left of", "left_of"), ("to the right of", "right_of"), ("next to", "near")],
)
def test_relational_references_become_queries_and_ground_or_name_candidates(
    missions, seed, words, relation
):
    layout, graph = missions[("water_plant", seed, False)]
    resolved = rejected = 0
    for anchor in layout.assets:
        if anchor.area != "site_a" or anchor.instance_id == layout.target_id:
            continue
        text = (
            f"water the plant with the bottle {words} the {anchor.color} {NOUNS[anchor.category]}"
        )
        want = Query(
            "bottle",
            (),
            [(relation, Query(anchor.category, {"colour": anchor.color}))],
            "start" if relation != "near" else "world",
        )
        assert recognise(text).object.query() == want
        matches = [n.id for n in resolve(graph, want)]
        if len(matches) == 1:
            assert (
                ground_plan(RuleComposer().compose(text, graph), graph)[(1, "target")] == matches[0]
            )
            resolved += 1
            continue
        with pytest.raises(CompositionError) as info:
            RuleComposer().compose(text, graph)
        assert info.value.reason == ("ambiguous" if matches else "none")
        assert info.value.candidates == tuple(matches)
        rejected += 1
    assert resolved + rejected >= 2


def test_the_bin_by_the_table_grounds_and_the_bin_by_the_shelf_does_not(missions):
    layout, graph = missions[("water_then_discard", 0, False)]
    bin_id = next(a.instance_id for a in layout.assets if a.category == "trash_bin")
    plan = RuleComposer().compose(
        "water the plant with the red bottle, then drop it into the bin by the table", graph
    )
    assert plan.steps[-3].target == Query("trash_bin", (), [("near", "table")])
    assert ground_plan(plan, graph)[(len(plan.steps) - 3, "target")] == bin_id
    with pytest.raises(
        CompositionError,
        match=r"the receptacle 'the trash bin near the shelf'.*"
        r"\('near', 'shelf'\) eliminated them",
    ) as info:
        RuleComposer().compose("discard the red bottle into the bin by the shelf", graph)
    assert info.value.reason == "none"


@pytest.mark.parametrize(
    "text, families, obj",
    [
        ("water the plant with the gray bottle on the shelf", ("water_plant",),
         Query("bottle", {"colour": "grey"}, [("on", "shelf")])),
        ("grab the red bottle from the table at site A and water the flowers at site B",
         ("water_plant",), Query("bottle", {"colour": "red", "area": "site_a"}, [("on", "table")])),
        ("throw the bottle in the bin once the plant is watered", ("water_then_discard",),
         Query("bottle")),
        ("toss the purple water bottle in the garbage can", ("discard_empty_bottle",),
         Query("bottle", {"colour": "purple"})),
        ("stow the rectangular brick in the crate", ("store_rect_block",), Query("rect_block")),
        ("put the red block in the box", ("store_rect_block", "store_fan_block"),
         Query("block", {"colour": "red"})),
        ("water the plant with the pink bottle", ("water_plant",),
         Query("bottle", {"colour": "pink"})),
    ],
)  # fmt: skip
def test_recognition_of_variants(text, families, obj):
    rec = recognise(text)
    assert rec.families == families
    assert rec.object.query() == obj


@pytest.mark.parametrize(
    "text, reason, message",
    [
        ("pick up the red bottle", "no_family", "matches no mission family"),
        ("dance", "no_family", "matches no mission family"),
        ("", "no_family", "empty"),
        ("put the ball in the box", "unsupported", "no mission acts on a ball"),
        ("water the plant with the red block", "unsupported", "no mission waters the plant"),
        ("put the bottle into the storage box", "unsupported", "no mission puts a bottle"),
        ("throw the bottle away, then water the plant", "unsupported", "before watering"),
        ("water the plant with the leftmost bottle", "unsupported", "'leftmost' is a superlative"),
        ("water the plant with the bottle you are holding", "unsupported", "already held"),
        ("water the plant with the red bottle and the blue bottle", "unsupported", "two different"),
        ("lift the red block", "no_family", "a block can only be stored"),
    ],
)
def test_instructions_outside_the_families_are_rejected(text, reason, message):
    with pytest.raises(CompositionError, match=message) as info:
        recognise(text)
    assert info.value.reason == reason


def test_grounding_decides_the_block_family_and_rejects_absent_categories(missions):
    _, rect = missions[("store_rect_block", 0, False)]
    _, fan = missions[("store_fan_block", 0, False)]
    assert RuleComposer().compose("store the red block", rect).mission == "store_rect_block"
    assert RuleComposer().compose("store the red block", fan).mission == "store_fan_block"
    _, both = missions[("store_rect_block", 1, False)]  # a red rect block and a red fan block
    with pytest.raises(CompositionError, match="ambiguous") as info:
        RuleComposer().compose("store the red block", both)
    assert set(info.value.candidates) == {"rect_block_0", "fan_block_0"}
    _, water = missions[("water_plant", 0, False)]
    with pytest.raises(CompositionError, match=r"no 'trash_bin' in this scene graph") as info:
        RuleComposer().compose("throw the red bottle into the trash bin", water)
    assert info.value.reason == "none"
    with pytest.raises(CompositionError, match=r"none has colour='pink' \(they have colour"):
        RuleComposer().compose("water the plant with the pink bottle", water)


def test_the_audit_checks_what_a_head_noun_grounds_to(missions):
    _, fan = missions[("store_fan_block", 0, False)]
    block, box = Query("block", {"colour": "red"}), Query("storage_box")
    plan = MissionPlan(
        (
            Navigate(block, "grasp_rect_block"),
            ExecuteVLA("grasp_rect_block", block, None, "pick up the red block"),
            Navigate(box, "store_block"),
            ExecuteVLA("store_block", block, box, "put the red block into the storage box"),
        )
    )
    message = r"steps\[0\]\.target \(navigate\): .* grounds to fan_block_0 .*needs a rect_block"
    with pytest.raises(CompositionError, match=message) as info:
        ground_plan(plan, fan)
    assert info.value.reason == "category" and info.value.candidates == ("fan_block_0",)


@pytest.mark.parametrize("mission", C.MISSIONS)
def test_fixed_plans_compose_and_audit(missions, mission):
    layout, graph = missions[(mission, 0, True)]
    composer = FixedPlanComposer()
    plan = composer.compose(MISSION_SPECS[mission].instructions[-1], graph)
    assert plan == fixed_plan(mission) == composer.plan(mission)
    assert _steps(plan, graph) == _expected(mission, layout)
    _, crowded = missions[(mission, 0, False)]
    with pytest.raises(CompositionError, match=r"steps\[0\]\.target \(navigate\): cannot ground"):
        composer.compose(MISSION_SPECS[mission].instructions[0], crowded)


def test_the_fixed_composer_narrows_its_plan_by_the_instructions_references(missions):
    layout, graph = missions[("water_plant", 0, True)]  # one bottle
    colour = layout.asset(layout.target_id).color
    other = next(c for c in C.COLORS if c != colour)
    with pytest.raises(
        CompositionError,
        match=rf"steps\[0\]\.target \(navigate\): cannot ground 'bottle\[colour={other}\] on "
        rf"table'.*none has colour='{other}'",
    ) as info:
        FixedPlanComposer().compose(f"water the plant with the {other} bottle", graph)
    assert info.value.reason == "none"
    layout, crowded = missions[("water_then_discard", 0, False)]  # two bottles
    text = f"water the plant with {_name(layout, 'bottle')}, then throw it away"
    plan = FixedPlanComposer().compose(text, crowded)
    assert _steps(plan, crowded) == _expected("water_then_discard", layout)
    assert plan.instruction == text
    assert plan.steps[0].target == Query("bottle", {"colour": colour}, [("on", "table")])
    rules = RuleComposer().compose(text, crowded)
    assert [s.instruction for _, s in plan.executions] == [
        s.instruction for _, s in rules.executions
    ]


def test_the_fixed_composer_refuses_references_its_plan_contradicts_or_lacks(tmp_path, missions):
    from pipeline.scenegraph.language.composer import narrow_plan

    data = fixed_plan("water_plant").to_json()
    for step in data["steps"]:
        for key in ("target", "receptacle"):
            if (step.get(key) or {}).get("category") == "bottle":
                step[key]["attributes"] = {"colour": "yellow"}
    (tmp_path / "water_plant.yaml").write_text(json.dumps(data))
    _, graph = missions[("water_plant", 0, True)]
    with pytest.raises(
        CompositionError,
        match=r"fixed plan water_plant steps\[0\]\.target \(navigate\): the instruction asks "
        r"for colour 'white', but the fixed plan's 'bottle\[colour=yellow\] on table' has colour "
        r"'yellow'",
    ) as info:
        FixedPlanComposer(tmp_path).compose("water the plant with the white bottle", graph)
    assert info.value.reason == "fixed_plan"
    rec = recognise("water the plant with the red bottle, then throw it into the trash bin")
    with pytest.raises(
        CompositionError,
        match="names 'the trash bin', but the fixed plan of water_plant has no step on a trash_bin",
    ):
        narrow_plan(fixed_plan("water_plant"), rec, "")
    text = "water the plant with the bottle left of the orange cup"
    narrowed = narrow_plan(fixed_plan("water_plant"), recognise(text), text)
    lateral = ("left_of", Query("cup", {"colour": "orange"}))
    assert narrowed.steps[0].target == Query("bottle", (), [("on", "table"), lateral], "start")


def test_plan_files_report_the_file_step_and_field(tmp_path):
    data = fixed_plan("water_plant").to_json()
    data["steps"][4]["receptacle"] = None
    bad = tmp_path / "water_plant.yaml"
    bad.write_text(json.dumps(data))
    where = r"water_plant\.yaml: mission plan steps\[4\]\.receptacle \(execute_vla\): "
    with pytest.raises(CompositionError, match=where + "skill 'water_plant' needs a plant_pot"):
        load_plan(bad)
    bad.write_text("steps: [unclosed")
    with pytest.raises(CompositionError, match="cannot read the mission plan"):
        FixedPlanComposer(tmp_path).plan("water_plant")
    with pytest.raises(CompositionError, match="cannot read"):
        fixed_plan("store_fan_block", tmp_path)
    with pytest.raises(CompositionError, match="unknown mission 'dance'"):
        fixed_plan("dance")


def test_composer_config():
    assert isinstance(composer_from_config(None), RuleComposer)
    assert isinstance(composer_from_config({"kind": "fixed"}), FixedPlanComposer)
    llm = composer_from_config({"kind": "llm"})
    assert isinstance(llm, LlmComposer) and not llm.available
    with pytest.raises(CompositionError, match="unknown composer kind"):
        composer_from_config({"kind": "oracle"})


# --- the LLM composer against a fake OpenAI-compatible server on 127.0.0.1 ----------------


class _Handler(BaseHTTPRequestHandler):
    def do_POST(self):
        body = self.rfile.read(int(self.headers["Content-Length"]))
        self.server.requests.append((self.path, dict(self.headers), json.loads(body)))
        status, payload = self.server.replies.pop(0)
        data = payload.encode() if isinstance(payload, str) else json.dumps(payload).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass


@pytest.fixture
def llm_server():
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    server.replies, server.requests = [], []
    thread = threading.Thread(target=server.serve_forever, args=(0.05,), daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()
    thread.join()


def _chat(content: str) -> dict:
    return {"choices": [{"index": 0, "message": {"role": "assistant", "content": content}}]}


def _llm(server, **extra) -> LlmComposer:
    host, port = server.server_address
    config = {"base_url": f"http://{host}:{port}/v1", "model": "fake-llm", "timeout_s": 5.0}
    return LlmComposer(config | extra)


def test_the_llm_composer_sends_the_graph_and_accepts_plain_or_fenced_plans(
    llm_server, missions, monkeypatch
):
    _, graph = missions[("water_plant", 0, False)]
    text = "water the plant with the red bottle"
    want = RuleComposer().compose(text, graph)
    reply = json.dumps(want.to_json())
    llm_server.replies = [(200, _chat(reply)), (200, _chat(f"Plan:\n```json\n{reply}\n```\nok"))]
    monkeypatch.setenv("FAKE_LLM_KEY", "sekrit")
    composer = _llm(llm_server, api_key_env="FAKE_LLM_KEY")
    assert composer.available
    assert composer.compose(text, graph) == want
    assert composer.compose(text, graph) == want
    path, headers, body = llm_server.requests[0]
    assert path == "/v1/chat/completions" and headers["Authorization"] == "Bearer sekrit"
    assert body["model"] == "fake-llm" and body["temperature"] == 0.0
    system, user = body["messages"]
    assert "water_plant: acts on bottle, into a plant_pot" in system["content"]
    assert '"execute_vla"' in system["content"]  # the schema
    assert graph_context(graph) in user["content"] and user["content"].endswith(text)
    assert "- bottle_0: red bottle, area site_a, on table_a" in user["content"]


def _near_shelve(plan: dict) -> None:
    """Every plant-pot query gains a relation to an unknown category."""
    for step in plan["steps"]:
        for key in ("target", "receptacle"):
            if (step.get(key) or {}).get("category") == "plant_pot":
                step[key]["relations"] = [["near", {"category": "shelve"}]]


def _bad_reply(graph, change):
    plan = RuleComposer().compose("water the plant with the red bottle", graph).to_json()
    change(plan)
    return json.dumps(plan)


@pytest.mark.parametrize(
    "reply, error, message",
    [
        (lambda g: '{"steps": [{"step": "navigate",', LlmReplyError, "not valid JSON"),
        (lambda g: "I cannot help with that.", LlmReplyError, "not valid JSON"),
        (lambda g: _bad_reply(g, lambda p: p["steps"][0].update(target=[1.2, 0.4, 1.0])),
         LlmReplyError, r"steps\[0\]\.target \(navigate\): .*never by metric coordinates"),
        (lambda g: _bad_reply(g, lambda p: p["steps"][3].update(pos=[1.2, 0.4, 1.0])),
         LlmReplyError, r"steps\[3\] \(navigate\): key 'pos' gives metric coordinates"),
        (lambda g: _bad_reply(g, lambda p: p["steps"][1].update(skill="fly_to_plant")),
         LlmReplyError, r"steps\[1\]\.skill \(execute_vla\): unknown skill 'fly_to_plant'"),
        (lambda g: _bad_reply(g, _near_shelve), LlmReplyError,
         r"does not ground.*steps\[3\]\.target.*unknown category 'shelve' \(did you mean 'shelf"),
        (lambda g: _bad_reply(g, lambda p: p["steps"][0]["target"].pop("attributes")),
         LlmReplyError, r"is not an executable mission plan: .*steps\[1\]"),
    ],
)  # fmt: skip
def test_malformed_llm_replies_are_rejected(llm_server, missions, reply, error, message):
    _, graph = missions[("water_plant", 0, False)]
    llm_server.replies = [(200, _chat(reply(graph)))]
    composer = _llm(llm_server)
    with pytest.raises(error, match=message) as info:
        composer.compose("water the plant with the red bottle", graph)
    assert info.value.reply == composer.last_reply


def test_the_llm_endpoint_failures(llm_server, missions):
    _, graph = missions[("water_plant", 0, False)]
    llm_server.replies = [(500, {"error": "overloaded"}), (500, {"error": "overloaded"})]
    with pytest.raises(LlmError, match=r"failed 2 times; last: HTTP 500.*overloaded"):
        _llm(llm_server).compose("water the plant", graph)
    assert len(llm_server.requests) == 2  # one retry, no more
    plan = RuleComposer().compose("water the plant with the red bottle", graph)
    llm_server.replies = [(503, "busy"), (200, _chat(json.dumps(plan.to_json())))]
    assert _llm(llm_server).compose("water the plant with the red bottle", graph) == plan
    llm_server.replies = [(401, {"error": "bad key"})]
    n = len(llm_server.requests)
    with pytest.raises(LlmError, match="answered HTTP 401"):
        _llm(llm_server).compose("water the plant", graph)
    assert len(llm_server.requests) == n + 1  # a client error is not retried
    llm_server.replies = [(200, {"error": {"message": "no such model"}})]
    with pytest.raises(LlmReplyError, match="not a chat completion"):
        _llm(llm_server).compose("water the plant", graph)
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    closed = LlmComposer({"base_url": f"http://127.0.0.1:{port}", "model": "m", "timeout_s": 2})
    with pytest.raises(LlmError, match="failed 2 times"):
        closed.compose("water the plant", graph)


def test_the_llm_composer_without_an_endpoint(missions, monkeypatch):
    _, graph = missions[("water_plant", 0, False)]
    for config in (None, {}, {"model": "m"}):
        composer = LlmComposer(config)
        assert not composer.available
        with pytest.raises(ComposerUnavailable, match="no LLM endpoint configured"):
            composer.compose("water the plant", graph)
    monkeypatch.delenv("NO_SUCH_KEY_VAR", raising=False)
    keyless = LlmComposer(
        {"base_url": "http://127.0.0.1:9", "model": "m", "api_key_env": "NO_SUCH_KEY_VAR"}
    )
    assert not keyless.available and "NO_SUCH_KEY_VAR" in keyless.unavailable_reason
    with pytest.raises(CompositionError, match="unknown keys"):
        LlmComposer({"url": "http://x"})
    with pytest.raises(CompositionError, match="must be http"):
        LlmComposer({"base_url": "ftp://x", "model": "m"})
