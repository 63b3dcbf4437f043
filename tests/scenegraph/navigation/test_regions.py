"""Interaction regions: non-empty H*, every candidate reachable and clear, the -H nominal."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.expert.obstacles import asset_scene, planning_params, static_scene
from pipeline.expert.wholebody import PlanOptions, _context
from pipeline.planning.collision import clearances
from pipeline.planning.ik import LIMIT_MARGIN
from pipeline.planning.sdf import SceneGeometry
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scenegraph.graph.builder import build_scene_graph
from pipeline.scenegraph.navigation.regions import (
    TEMPLATES,
    RegionSettings,
    RegionTemplate,
    graph_layout,
    interaction_candidates,
    slacks,
)
from pipeline.tasks.goals import POUR_THETA3, interaction_goal
from pipeline.tasks.skills import skill_spec
from tests.scenegraph.conftest import SCENES

EXTRA_SEEDS = (11, 23)  # two more scenes per skill for the non-emptiness check


def candidates_of(layout, graph):
    return interaction_candidates(
        graph, layout.task, layout.target_id, layout.receptacle_id, uam=layout.uam
    )


@pytest.fixture(scope="module")
def sets(scenes):
    """(task, seed) -> (layout, graph, CandidateSet) for the shared scenes."""
    return {k: (lay, g, candidates_of(lay, g)) for k, (lay, g) in scenes.items()}


@pytest.fixture(params=SCENES, ids=[f"{t}-{s}" for t, s in SCENES])
def one(request, sets):
    return sets[request.param]


@pytest.mark.parametrize("task", C.SKILLS)
def test_regions_are_non_empty_for_the_task_target(task):
    for seed in EXTRA_SEEDS:
        layout = layout_for_seed(task, seed)
        cs = candidates_of(layout, build_scene_graph(layout))
        assert cs.candidates, f"{task} seed {seed}: empty H*, rejected {cs.rejected}"
        assert cs.nominal is not None and cs.target == layout.target_id


def test_counts_add_up_and_candidates_are_sorted(one):
    layout, _, cs = one
    assert cs.candidates, cs.rejected
    assert len(cs.candidates) + sum(n for _, n in cs.rejected) == cs.template.size
    assert 0 < cs.fraction_feasible <= 1
    costs = [c.cost for c in cs.candidates]
    assert costs == sorted(costs) and min(costs) >= 0
    kinds = {"grasp": ("side_grasp", "top_grasp"), "water": ("pour",)}
    assert cs.template.kind in kinds.get(skill_spec(layout.task).predicate, ("release",))
    assert {r for r, _ in cs.rejected} <= {
        "joint_limits",
        "collision_handoff",
        "collision_interaction",
        "no_free_space",
    }


def _obstacles(layout, yaw):
    """Every static prim and every resting asset (round ones facing ``yaw``)."""
    resting = [a.instance_id for a in layout.assets if a.instance_id != layout.held_id]
    st, assets = static_scene(layout), asset_scene(layout, resting, yaw)
    return SceneGeometry([*st.boxes, *assets.boxes])


def test_accepted_candidates_are_reachable_and_collision_free(one):
    layout, graph, cs = one
    held = layout.held_id is not None
    params = planning_params(DEFAULT_PARAMS, layout.asset(layout.target_id) if held else None)[0]
    jl = DEFAULT_PARAMS.joint_limits
    lo = np.array(graph.lower) + 0.3
    hi = np.array(graph.upper) - 0.3
    for c in cs.candidates:
        for pose, tcp in ((c.pose, c.handoff_tcp), (c.interaction, c.interaction_tcp)):
            np.testing.assert_allclose(pose.tcp(DEFAULT_PARAMS), tcp, atol=1e-9)  # IK reaches
            assert np.all(pose.theta >= np.array(jl.lower) + LIMIT_MARGIN - 1e-12)
            assert np.all(pose.theta <= np.array(jl.upper) - LIMIT_MARGIN + 1e-12)
        assert np.all((c.pos >= lo) & (c.pos <= hi))
        # independent whole-body check of the handoff: every sphere against every obstacle
        scene = _obstacles(layout, c.pose.yaw)
        d = clearances(scene, params, c.pos, np.zeros(3), c.pose.yaw, c.pose.theta)
        assert d.min() >= 0.0, f"{scene.names[np.unravel_index(d.argmin(), d.shape)[1]]}"
        assert c.slack >= 0.0 and c.feasible
        att = c.attachment
        assert att.links and set(att.cells) <= set(range(len(graph.cells)))
        if att.box is not None:
            assert att.certified and att.box.contains(c.pos)


def test_approach_boxes_keep_the_whole_body_margins(one):
    """Base positions sampled in an approach box keep every group margin (exact SDF)."""
    _, _, cs = one
    rng = np.random.default_rng(0)
    boxed = [c for c in cs.candidates if c.attachment.box is not None][:6]
    if not boxed:
        pytest.skip("no candidate of this scene needs an approach box")
    for c in boxed:
        box = c.attachment.box
        lo, hi = -box.b[3:], box.b[:3]
        pts = rng.uniform(lo, hi, (150, 3))
        poses = [replace(c.pose, pos=p) for p in pts]
        assert slacks(cs.scene.groups, cs.scene.params, poses).min() >= -1e-9
        # the links are real overlaps deeper than the corridor margin
        for cell, centre, r, via in c.attachment.links:
            if via:
                assert r > RegionSettings().attach_radius
                assert box.contains(centre) and cs.scene is not None
                assert cell in c.attachment.cells


def test_slacks_agree_with_the_expert_rest_check(sets):
    from pipeline.expert.obstacles import rest_slack

    _, _, cs = sets[("grasp_bottle", 1)]
    for c in cs.candidates[:5]:
        ref = rest_slack(cs.scene.groups, cs.scene.params, c.pos, c.pose.yaw, c.pose.theta)[0]
        assert slacks(cs.scene.groups, cs.scene.params, [c.pose])[0] == pytest.approx(ref)


def test_nominal_is_the_expert_rest_pose(sets):
    """The nominal point of -H is exactly the expert's approach end (the pour's wrist level)."""
    from pipeline.expert.skillphases import grasp_poses, release_poses

    for task in ("grasp_bottle", "grasp_rect_block", "store_block", "discard_bottle"):
        layout, _, cs = next(v for k, v in sets.items() if k[0] == task)
        ctx = _context(layout, interaction_goal(layout), DEFAULT_PARAMS, PlanOptions())[0]
        expert = grasp_poses(ctx)["pre"] if task.startswith("grasp") else release_poses(ctx)["pre"]
        np.testing.assert_allclose(cs.nominal.pos, expert.pos, atol=1e-12)
        np.testing.assert_allclose(cs.nominal.pose.theta, expert.theta, atol=1e-12)
        assert cs.nominal.pose.yaw == pytest.approx(expert.yaw)
    _, _, water = sets[("water_plant", 0)]
    assert water.nominal.pose.theta[2] == 0.0 and water.nominal.interaction.theta[
        2
    ] == pytest.approx(POUR_THETA3)


def test_nominal_only_is_the_minus_h_ablation(sets):
    _, _, cs = sets[("grasp_rect_block", 2)]
    h = cs.nominal_only()
    assert h.ablation == "-H" and h.candidates == (cs.nominal,)
    assert h.nominal.attachment is not None and h.nominal.attachment.links
    assert len(cs.candidates) > 1  # the full region offers more than the nominal point
    spread = np.ptp(np.array([c.pos for c in cs.candidates]), axis=0)
    assert np.max(spread) > 0.1
    with pytest.raises(ValueError, match="no nominal handoff"):
        replace(cs, nominal=None).nominal_only()


def test_template_and_setting_checks():
    assert {k: t.size for k, t in TEMPLATES.items()} == {
        "side_grasp": 60,
        "top_grasp": 42,
        "pour": 30,
        "release": 60,
    }
    with pytest.raises(ValueError, match="headings must be finite"):
        RegionTemplate("pour", (), (0.0,))
    with pytest.raises(ValueError, match="lifts must be >= 0"):
        RegionTemplate("pour", (0.0,), (0.0,), lifts=(-0.1,))
    with pytest.raises(ValueError, match="attach_radius must be positive"):
        RegionSettings(attach_radius=0.0)


def test_bad_nodes_and_templates_are_clear_errors(sets):
    layout, graph, _ = sets[("water_plant", 0)]
    with pytest.raises(ValueError, match="needs a 'pour' template, not 'release'"):
        interaction_candidates(
            graph,
            "water_plant",
            layout.target_id,
            layout.receptacle_id,
            template=TEMPLATES["release"],
        )
    with pytest.raises(ValueError, match="is held, a grasp needs it resting"):
        graph_layout(graph, "grasp_bottle", layout.target_id)
    with pytest.raises(ValueError, match="does not fit the skill"):
        graph_layout(graph, "water_plant", layout.target_id)
    with pytest.raises(ValueError, match="must be object nodes"):
        graph_layout(graph, "water_plant", layout.target_id, "floor")
    with pytest.raises(KeyError, match="no node 'nothing'"):
        graph_layout(graph, "water_plant", "nothing", layout.receptacle_id)
