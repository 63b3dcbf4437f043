"""Recovery in MuJoCo: a missed grasp is retried on the re-observed graph, or ends the
mission with its reason (the paper's executor on the same fault: test_mission_executor)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from pipeline.runtime.episode.detect import MISSED_GRASP
from pipeline.scenegraph.language.plan import MissionPlan
from pipeline.scenegraph.mission import mission_executor as X
from pipeline.scenegraph.mission.outcome import MissionResult
from pipeline.sim.faults import FAR_AWAY, removal
from tests.scenegraph.mission.support import SEED, executor


def _moving(monkeypatch, bottle: str, to, first_only: bool = True):
    """Episodes whose target is moved to ``to`` 0.3 s before the oracle's close (the first
    episode only, by default)."""
    fired = []

    class Moving(X.AsyncEpisode):
        def run(self):
            if not (first_only and fired):
                close = next(e.time for e in self.source.plan.events if e.close)
                r = self.runner
                r.clock.schedule(self.t0 + close - 0.3, removal(r.model, r.data, bottle, to, fired))
            return super().run()

    monkeypatch.setattr(X, "AsyncEpisode", Moving)
    return fired


def _recovering(world):
    return executor(world, recovery=world.runtime.config.recovery)


def test_a_nudged_target_is_found_again_and_grasped_at_the_second_try(world, monkeypatch):
    bottle = world.expected["bottle"]
    pos = np.asarray(world.layout.asset(bottle).pose.pos, float)
    fired = _moving(monkeypatch, bottle, pos + np.array([0.08, -0.1, 0.0]))
    grasp_only = MissionPlan(world.plan.steps[:2])
    res = _recovering(world).run(grasp_only, SEED, world.expected)
    assert fired, "the target was not moved"
    first, second = res.stage("local")
    assert not first.ok and first.detections[0].kind == MISSED_GRASP
    assert first.t_end < first.t_start + 12.0  # the attempt stops at the detection
    (retry,) = res.stage("retry")
    assert retry.ok and retry.details["trigger"] == MISSED_GRASP and retry.details["attempt"] == 2
    moved = [c for c in res.graph_changes if c["node"] == bottle and c["change"] == "moved"]
    assert (
        moved
        and np.linalg.norm(np.asarray(moved[0]["centre"])[:2] - (pos[:2] + np.array([0.08, -0.1])))
        < 0.04
    )
    assert second.ok and second.details["attempt"] == 2 and res.milestones == [True]
    assert res.success and res.failure is None
    back = MissionResult.from_json(json.loads(json.dumps(res.to_json())))
    assert back.records == res.records and back.graph_changes == res.graph_changes


def test_a_target_that_left_the_room_ends_the_mission_with_its_reason(world, monkeypatch):
    bottle = world.expected["bottle"]
    _moving(monkeypatch, bottle, FAR_AWAY)
    res = _recovering(world).run(MissionPlan(world.plan.steps[:2]), SEED, world.expected)
    (retry,) = res.stage("retry")
    assert not retry.ok and "not where the graph had it" in retry.reason
    assert res.terminated and "not where the graph had it" in res.terminated
    assert not res.success and res.milestones == [False] and len(res.stage("local")) == 1
    assert res.failure[0] == "local"  # the failed try is the failure, not the retry's record


def test_recovery_needs_the_failure_monitor(world):
    with pytest.raises(ValueError, match="recovery needs the failure monitor"):
        X.ExecutorSettings(recovery=world.runtime.config.recovery, detection=None)
    assert replace(world.runtime.config.recovery, max_attempts=1).max_attempts == 1
