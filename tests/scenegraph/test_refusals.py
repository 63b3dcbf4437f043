"""Instructions: a clear refusal, never a silently wrong plan.

The rule composer refuses, naming the word, what it cannot read or a plan cannot
express - unknown words (between an object and its relation too), negation,
repetition, metric coordinates, misplaced words (the resolver's side of a misspelt
landmark, colour case and an empty nested target: ``test_resolver_messages.py``).
Every instruction the project generates itself still composes, with the rules and the
fixed plans: ``test_composer.py`` has the families' phrasings on the tests' scenes,
here are the missions stage's own scenes (same-category distractors kept) with every
instruction ``mission_instruction`` draws.
"""

from __future__ import annotations

import pytest

from pipeline import constants as C
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.language.composer import (
    CompositionError,
    FixedPlanComposer,
    RuleComposer,
    ground_plan,
    recognise,
)
from pipeline.scenegraph.language.plan import ExecuteVLA, PlanError
from pipeline.scenegraph.language.resolver import Query
from pipeline.scenegraph.mission.mission_scene import mission_layout, mission_seeds, mission_truth
from pipeline.scenegraph.mission.run import PHRASINGS, mission_instruction
from pipeline.tasks.referring import NOUNS
from pipeline.tasks.skills import MISSION_SPECS


def _refused(text: str, reason: str, message: str) -> CompositionError:
    with pytest.raises(CompositionError, match=message) as info:
        recognise(text)
    assert info.value.reason == reason, str(info.value)
    return info.value


# --- 1. unknown words between an object and its relation -----------------------------


@pytest.mark.parametrize(
    "text, message",
    [
        ("put the block just left of the rect block into the storage box",
         r"does not understand 'just' \(word 4 in '\.\.\. the block just left of \.\.\.'\)"),
        ("store the block lying somewhat right of the red cup",
         "does not understand 'somewhat'"),
        ("water the plant with the bottle standing roughly next to the blue cup",
         "does not understand 'roughly'"),
        ("throw away the bottle sitting close to the shelfe",
         r"'shelfe' \(did you mean 'shelf'\?\)"),
    ],
)  # fmt: skip
def test_an_unknown_word_is_named_not_skipped(text, message):
    _refused(text, "unknown_word", message)


@pytest.mark.parametrize(
    "text, message",
    [
        ("put the block, please, left of the rect block into the storage box",
         r"the relation 'left of' does not follow the object it describes \(word 7"),
        ("next to the shelf, water the plant with the bottle",
         "the relation 'next to' does not follow the object"),
        ("store the block next to it",
         r"'next to' after 'block' is not followed by the landmark .*"
         r"\(word 6 in '\.\.\. next to it"),
        ("water the plant with the bottle right of", "the instruction ends there"),
    ],
)  # fmt: skip
def test_a_relation_must_follow_its_object_and_name_its_landmark(text, message):
    _refused(text, "unsupported", message)


def test_a_relation_said_right_after_its_object_is_kept_not_merged_into_it():
    rec = recognise("put the block left of the rect block into the storage box")
    assert rec.object.query() == Query("block", (), [("left_of", "rect_block")], "start")
    assert [m.category for m in rec.receptacles] == ["storage_box"]
    # the prepositions keep their other uses
    assert recognise("water the plant by pouring from the red bottle").object.query() == Query(
        "bottle", {"colour": "red"}
    )
    assert recognise("discard it in the bin").families == ("discard_empty_bottle",)


# --- 2. negation is refused, never inverted -------------------------------------------


@pytest.mark.parametrize(
    "text, word",
    [
        ("water the plant with the non-yellow bottle", "non-yellow"),
        ("water the plant with the bottle that is not red", "not"),
        ("discard the bottle except the red bottle", "except"),
        ("water the plant with the other bottle", "other"),
        ("don't discard the red bottle, water the plant with it", "don"),
        ("store the block without the red cup near it", "without"),
    ],
)
def test_negation_is_refused_naming_the_word(text, word):
    _refused(text, "unsupported", rf"^'{word}' is a negation or exclusion, which a scene-graph")


def test_the_negated_colour_never_becomes_the_query(missions_graph):
    graph = missions_graph("water_plant")
    with pytest.raises(CompositionError, match="'non-red' is a negation or exclusion") as info:
        RuleComposer().compose("water the plant with the non-red bottle", graph)
    assert "colour=red" not in str(info.value)


# --- 3. repetition and quantity -------------------------------------------------------


@pytest.mark.parametrize(
    "text, message",
    [
        ("water the plant twice", "'twice' asks for a repetition"),
        ("water the plant three times", "'three' is a number"),
        ("water the plant 2 times", "'2' is a number"),
        ("water the plant again", "'again' asks for a repetition"),
        ("store every block", "'every' asks for a repetition or for several objects"),
        ("throw all the bottles away", "'all' asks"),
        ("water both plants", "'both' asks"),
        ("discard the bottles", "'bottles' names several objects; a mission acts on one"),
        ("put another block into the box", "'another' asks"),
        ("water the plant, throw the bottle away, then water the plant",
         r"'water' \(word 11 .* asks again for the action of 'water' \(word 1 "),
    ],
)  # fmt: skip
def test_what_the_plan_cannot_repeat_is_refused(text, message):
    _refused(text, "unsupported", message)


def test_a_verb_that_refers_back_is_no_repetition():
    assert recognise("throw the bottle in the bin once the plant is watered").families == (
        "water_then_discard",
    )
    assert recognise("throw the red bottle into the bin after watering the plant").families == (
        "water_then_discard",
    )


# --- 4. metric coordinates: the check the policy's instruction passes -----------------


@pytest.mark.parametrize(
    "text, metric",
    [
        ("put the block 0.3 m left of the rect block into the storage box", "0.3 m"),
        ("water the plant with the bottle at (1.2, 0.4)", "(1.2, 0.4"),
        ("store the block 30cm from the box", "30cm"),
        ("fly 2 metres and water the plant", "2 metres"),
    ],
)
def test_metric_coordinates_are_refused_as_the_vla_instruction_refuses_them(text, metric):
    error = _refused(text, "unsupported", "gives metric coordinates or distances")
    assert repr(metric) in str(error)
    with pytest.raises(PlanError, match="contains metric coordinates or distances"):
        ExecuteVLA("grasp_bottle", Query("bottle"), None, text)  # the same check


def test_distances_without_digits_are_refused_too():
    _refused("put the block two metres left of the box", "unsupported", "'two' is a number")
    _refused("put the block a metre left of the box", "unsupported", "'metre' is a unit")


# --- 6. misspelt landmarks, colour case, misplaced words (the resolver's side:
# test_resolver_messages.py) ---------------------------------------------------------


def test_a_misspelt_landmark_is_named_with_a_suggestion():
    _refused(
        "discard the red bottle into the bin by the shelfe",
        "unknown_word",
        r"'shelfe' \(did you mean 'shelf'\?\)",
    )
    _refused(
        "water the plant with the bottle next to the tabel",
        "unknown_word",
        r"'tabel' \(did you mean 'table'\?\)",
    )


def test_colours_are_read_in_any_case():
    assert recognise("water the plant with the RED bottle by the Table").object.query() == (
        Query("bottle", {"colour": "red"}, [("near", "table")])
    )


@pytest.mark.parametrize(
    "text, reason, message",
    [
        ("water the plant with the bottle that is red", "unknown_word",
         "cannot place the colour 'red' .*: it must stand right before its noun"),
        ("water the plant with the bottle on the left", "unknown_word",
         r"cannot place 'left' .*read only in 'to the left of', 'on the left of', 'left of'"),
        ("water the plant with the red blue bottle", "unsupported",
         r"two colours \('blue', 'red'\) for one bottle"),
        ("water the plant at site C", "unsupported",
         r"'site c' names no site \(sites: site A, site B\)"),
        ("water the plant with the first bottle", "unsupported", "'first' is an ordinal"),
        ("water the red plant in the blue pot with the bottle", "unsupported",
         r"two different plants \(colour 'red' and 'blue'\)"),
    ],
)  # fmt: skip
def test_known_words_out_of_place_are_refused(text, reason, message):
    _refused(text, reason, message)


# --- every instruction the project generates still composes --------------------------


@pytest.fixture(scope="module")
def stage_scenes():
    """(mission, seed) -> (layout, graph): the missions stage's own scenes (distractors kept)."""
    return {
        (m, s): (layout, build_scene_graph(layout))
        for m in C.MISSIONS
        for s in mission_seeds(m, 2)
        for layout in [mission_layout(m, s)]
    }


@pytest.fixture(scope="module")
def missions_graph(stage_scenes):
    return lambda mission: next(g for (m, _), (_, g) in stage_scenes.items() if m == mission)


class _Index:
    """A generator stand-in whose draw is always ``k``: mission_instruction's k-th phrasing."""

    def __init__(self, k: int) -> None:
        self.k = k

    def integers(self, n: int) -> int:
        assert 0 <= self.k < n
        return self.k


def _drawn(layout) -> list[str]:
    """Every phrasing mission_instruction can draw on ``layout``."""
    return [mission_instruction(layout, _Index(k)) for k in range(len(PHRASINGS[layout.task]))]


@pytest.mark.parametrize("composer", [RuleComposer(), FixedPlanComposer()], ids=["rules", "fixed"])
def test_every_drawn_instruction_composes_on_the_missions_stage_scenes(stage_scenes, composer):
    for (mission, seed), (layout, graph) in stage_scenes.items():
        truth = mission_truth(layout)
        for text in _drawn(layout):
            plan = composer.compose(text, graph)
            bound = ground_plan(plan, graph)
            got = [(bound[(i, "target")], bound.get((i, "receptacle"))) for i, _ in plan.executions]
            assert got == [(t.target, t.receptacle) for t in truth], (mission, seed, text)
            target = layout.asset(layout.target_id)
            name = f"the {target.color} {NOUNS[target.category]}"
            assert plan.steps[1].instruction == f"pick up {name}", (mission, seed, text)


def test_the_missions_own_and_the_fixed_plans_instructions_still_read():
    for mission, spec in MISSION_SPECS.items():
        texts = (*spec.instructions, FixedPlanComposer().plan(mission).instruction)
        for text in texts:
            assert mission in recognise(text).families, text


def test_uam_run_missions_fixed_composer_grounds_on_the_missions_stage_scenes(stage_scenes):
    """``mission.compose(..., "fixed")``, what ``uam-run-mission --composer fixed`` calls:
    the family's fixed plan narrowed by the instruction, so it grounds among the twins."""
    from pipeline.scenegraph.mission.run import MissionScene, compose

    for (mission, seed), (layout, graph) in stage_scenes.items():
        ms = MissionScene(layout, None, graph, {})
        text = _drawn(layout)[0]
        plan = compose(ms, text, "fixed")
        bound = ground_plan(plan, graph)
        got = [bound[(i, "target")] for i, _ in plan.executions]
        assert got == [t.target for t in mission_truth(layout)], (mission, seed, text)
