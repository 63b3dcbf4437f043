"""The mission executor in MuJoCo with the oracle skill source: stages, ablations, bad input."""

from __future__ import annotations

import itertools
import json
from dataclasses import replace

import numpy as np
import pytest

from pipeline.runtime.episode.detect import LOCAL_TIMEOUT, MISSED_GRASP
from pipeline.scenegraph.language.composer import plan_for
from pipeline.scenegraph.language.plan import MissionPlan
from pipeline.scenegraph.language.resolver import Query
from pipeline.scenegraph.mission import mission_executor as X
from pipeline.scenegraph.mission.oracle_skills import OracleSkills, SkillUnavailable
from pipeline.scenegraph.mission.outcome import MissionResult
from pipeline.sim.faults import removal
from tests.scenegraph.mission.support import MISSION, SEED, executor


def test_the_full_system_reaches_every_stage_and_the_mission_succeeds(world):
    layout, plan, expected = world.layout, world.plan, world.expected
    res = executor(world).run(plan, SEED, expected)
    stages = [(r.stage, r.step) for r in res.records]
    assert stages == [
        ("grounding", -1),
        ("grounding", -1),
        ("transfer", 0),
        ("handoff", 0),
        ("local", 1),
        ("recover", 2),
        ("transfer", 3),
        ("handoff", 3),
        ("local", 4),
        ("recover", 5),
    ]
    assert res.success and res.interface_success and res.milestones == [True, True]
    assert res.failure is None and not (res.collision or res.nav_collision or res.payload_loss)
    assert res.detections() == []  # the onboard monitor raises nothing on a clean mission
    assert res.counts() == {
        s: (n, n)
        for s, n in [
            ("grounding", 2),
            ("transfer", 2),
            ("handoff", 2),
            ("local", 2),
            ("recover", 2),
        ]
    } | {"retry": (0, 0)}  # the paper's executor does not retry
    cross = res.routes[1]
    assert cross["kind"] == "topology" and not cross["blocked"] and len(cross["cells"]) >= 3
    assert len(cross["region"]) > 1  # a region of handoffs, not one point
    pot = layout.asset(expected["plant_pot"]).pose.pos
    end = np.asarray(res.path["pos"][-1])
    assert np.linalg.norm(end[:2] - np.asarray(pot[:2])) < 1.5  # the UAM ends at site B
    times = res.path["t"]
    assert all(b >= a for a, b in itertools.pairwise(times)) and times[-1] == res.duration
    back = json.loads(json.dumps(res.to_json()))
    assert back["success"] and back["counts"]["local"] == [2, 2] and back["failure"] is None


def test_a_grasp_closing_where_its_target_was_is_recorded_as_a_missed_grasp(world, monkeypatch):
    """The bottle is taken away 0.3 s before the oracle's close: the local record has the
    monitor's missed grasp (and the timeout), and the predicate's verdict is unchanged."""
    bottle = world.expected["bottle"]

    class Removing(X.AsyncEpisode):
        def run(self):
            close = next(e.time for e in self.source.plan.events if e.close)
            r = self.runner
            r.clock.schedule(self.t0 + close - 0.3, removal(r.model, r.data, bottle))
            return super().run()

    monkeypatch.setattr(X, "AsyncEpisode", Removing)
    grasp_only = MissionPlan(world.plan.steps[:2])  # Navigate, ExecuteVLA(grasp_bottle)
    res = executor(world).run(grasp_only, SEED, world.expected)
    (local,) = res.stage("local")
    assert not local.ok and "pad normal forces" in local.reason and res.milestones == [False]
    assert [d.kind for d in local.detections] == [MISSED_GRASP, LOCAL_TIMEOUT]
    missed = local.detections[0]
    assert local.t_start + 0.5 < missed.t < local.t_end and missed.signal["opening"] < 0.01
    assert local.detections[1].t == pytest.approx(local.t_end)  # it ran to its timeout
    assert not res.stage("retry") and res.graph_changes == []  # without recovery: no retry
    back = MissionResult.from_json(json.loads(json.dumps(res.to_json())))
    assert back.stage("local")[0].detections == local.detections


def test_without_routing_the_straight_transfer_hits_the_partition(world):
    plan, expected = world.plan, world.expected
    res = executor(world, ablation="-R").run(plan, SEED, expected)
    assert [r["kind"] for r in res.routes] == ["straight", "straight"]
    assert res.routes[1]["blocked"]  # the straight segment leaves the free space
    stage, reason = res.failure
    assert stage == "transfer" and "collision" in reason and "partition" in reason
    assert res.nav_collision and res.collision and not res.success
    assert res.milestones == [True]  # site A's grasp still worked


def test_without_relational_grounding_a_wrong_choice_stops_before_motion(world):
    plan, expected = world.plan, world.expected
    ex = executor(world, ablation="-G")
    outcomes = {}
    for seed in range(8):  # the seeded category-only choice: both outcomes occur
        rng = np.random.default_rng([seed, X._G_STREAM])
        outcomes[seed] = ex._ground(plan.steps[1].target, rng).id == expected["bottle"]
    assert set(outcomes.values()) == {True, False}
    wrong = next(s for s, ok in outcomes.items() if not ok)
    res = ex.run(plan, wrong, expected)
    assert res.duration == 0.0 and res.stage("transfer") == [] and not res.success
    bad = [r for r in res.records if not r.ok]
    assert len(bad) == 1 and "the mission means " + expected["bottle"] in bad[0].reason
    assert res.terminated == "grounding rejected before motion"
    full = executor(world)._ground(plan.steps[1].target, np.random.default_rng(0))
    assert full.id == expected["bottle"]


def test_without_the_region_the_handoff_set_is_the_nominal_point(world, monkeypatch):
    plan, expected = world.plan, world.expected
    seen = []
    real = X.interaction_candidates

    def spy(*args, **kwargs):
        cs = real(*args, **kwargs)
        seen.append(cs)
        return cs

    monkeypatch.setattr(X, "interaction_candidates", spy)
    ex = executor(world, ablation="-H", continue_after_failure=False)
    res = ex.run(MissionPlan(plan.steps[:2]), SEED, expected)  # site A's transfer and grasp
    assert len(seen[0].candidates) > 1 and len(res.routes[0]["region"]) == 1
    assert res.routes[0]["handoff"] == np.round(seen[0].nominal.pos, 4).tolist()


def test_bad_references_and_empty_regions_are_rejected_with_the_reason(world, monkeypatch):
    plan, expected = world.plan, world.expected
    ghost = plan_for(
        MISSION, Query("bottle", {"colour": "purple"}), {"plant_pot": Query("plant_pot")}
    )
    res = executor(world).run(ghost, SEED, expected)
    assert res.duration == 0.0 and not res.success
    assert res.failure[0] == "grounding" and "none has colour='purple'" in res.failure[1]

    def empty(*args, **kwargs):
        return replace(real(*args, **kwargs), candidates=())

    real = X.interaction_candidates
    monkeypatch.setattr(X, "interaction_candidates", empty)
    res = executor(world).run(plan, SEED, expected)
    stage, reason = res.failure
    assert stage == "transfer" and "no candidate handoff" in reason and res.duration == 0.0
    assert res.terminated.startswith("step 0 (grasp_bottle)")
    with pytest.raises(ValueError, match="unknown ablation '-X'"):
        X.ExecutorSettings(ablation="-X")


def test_a_skill_the_source_cannot_run_is_a_local_failure(world, monkeypatch):
    plan, expected = world.plan, world.expected

    def refuse(self, layout, instruction, t0, rng):
        raise SkillUnavailable(f"cannot run {layout.task}")

    monkeypatch.setattr(OracleSkills, "__call__", refuse)
    res = executor(world, continue_after_failure=False).run(plan, SEED, expected)
    assert [(r.stage, r.ok) for r in res.records][-1] == ("local", False)
    assert res.failure == ("local", "cannot run grasp_bottle") and res.milestones == [False]


def test_a_retreat_ends_inside_a_free_space_cell(world):
    graph = world.graph
    cell = graph.cells[0]
    inside = X.free_point(graph, cell.centre, 0.15, 1.0)
    assert np.allclose(inside, cell.centre)  # already well inside: stays
    outside = np.asarray(world.layout.asset(world.layout.target_id).pose.pos)  # on the table
    p = X.free_point(graph, outside, 0.15, 5.0)
    assert p is not None and graph.cells_containing(p) and np.linalg.norm(p - outside) > 0.1
    assert X.free_point(graph, outside, 0.15, 1e-3) is None  # out of reach


def test_a_recovery_from_below_the_handoff_climbs_straight_up_first():
    from pipeline.planning.ik import RestPose

    goal = RestPose(np.array([1.0, 0.0, 1.2]), 0.3, np.array([0.2, 0.1, 0.0]))
    low = RestPose(np.array([1.3, 0.2, 0.9]), 0.5, np.array([0.9, 0.8, 0.4]))
    legs = X.recover_legs(low, goal, inside=np.array([0.5, 0.0, 1.2]))
    assert len(legs) == 3 and legs[1] is goal
    np.testing.assert_allclose(legs[0].pos, [1.3, 0.2, 1.2])  # up over where it is
    assert legs[0].yaw == 0.5 and np.array_equal(legs[0].theta, low.theta)  # arm kept
    np.testing.assert_allclose(legs[2].pos, [0.5, 0.0, 1.2])
    assert legs[2].yaw == goal.yaw and np.array_equal(legs[2].theta, goal.theta)
    high = RestPose(np.array([1.3, 0.2, 1.5]), 0.5, low.theta)
    assert X.recover_legs(high, goal) == [goal]  # level or above: straight back
