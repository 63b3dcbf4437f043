"""The monolithic baseline's evaluator: milestones in order, checkpoint hashes, job keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.eval.monolithic import (
    MilestoneSequence,
    checkpoint_sha,
    milestone_sequence,
    whole_task_jobs,
)
from pipeline.scenegraph.mission.mission_scene import mission_layout


class _Flag:
    """A latched predicate that holds at the steps listed in ``at``."""

    def __init__(self, at):
        self.at = set(at)
        self.reset()

    def reset(self):
        self.success, self.success_time, self.seen = False, None, []

    def update(self, info):
        self.seen.append(info.t)
        if not self.success and info.t in self.at:
            self.success, self.success_time = True, info.t

    def reason(self):
        return "not yet"


class _Info:
    def __init__(self, t):
        self.t = t


def test_milestones_are_observed_in_order_only():
    grasp, water = _Flag(at=[3, 9]), _Flag(at=[1, 5])  # watering "holds" at 1: before the grasp
    seq = MilestoneSequence([grasp, water], ["grasp_bottle", "water_plant"])
    for t in range(8):
        seq.update(_Info(t))
    assert seq.success and seq.times == [3, 5] and seq.success_time == 5
    assert water.seen == [4, 5]  # fed only once the grasp had held
    assert "every milestone" in seq.reason()
    seq.reset()
    seq.update(_Info(0))
    assert not seq.success and seq.achieved == 0
    assert seq.reason() == "milestone 1 (grasp_bottle) not observed: not yet"
    with pytest.raises(ValueError, match="one name per predicate"):
        MilestoneSequence([grasp], [])


def test_a_mission_layout_gives_its_predicates_in_milestone_order():
    seq = milestone_sequence(mission_layout("water_then_discard", 0))
    assert seq.names == ["grasp_bottle", "water_plant", "discard_bottle"]
    assert [type(p).__name__ for p in seq.predicates] == [
        "GraspPredicate",
        "WateringPredicate",
        "DiscardPredicate",
    ]


def test_jobs_are_keyed_by_the_checkpoint_bytes(tmp_path):
    ckpt = tmp_path / "final"
    ckpt.mkdir()
    (ckpt / "model.safetensors").write_bytes(b"weights")
    entries = [{"mission": "store_rect_block", "seed": 9000, "stage": "s/9000/scene.usda"}]

    def jobs():
        return whole_task_jobs(
            entries,
            Path("m"),
            tmp_path / "eval",
            policy_dir=str(ckpt),
            runtime={},
            method="mpar",
            condition="C0",
            timeout=60.0,
        )

    first = jobs()
    assert [j.key for j in first] == ["whole_task/store_rect_block/9000"]
    assert first[0].inputs["policy_sha"] == checkpoint_sha(ckpt) and jobs()[0].hash == first[0].hash
    (ckpt / "model.safetensors").write_bytes(b"retrained")
    assert jobs()[0].hash != first[0].hash
