"""Mission scenes: every family joins, the truth per milestone and the step layouts."""

from __future__ import annotations

import pytest

from pipeline import constants as C
from pipeline.scene.errors import SceneError
from pipeline.scene.validate import GRIPPER
from pipeline.scenegraph.mission import mission_scene as M
from pipeline.tasks.skills import MISSION_SPECS


@pytest.mark.parametrize("mission", C.MISSIONS)
def test_every_family_joins_its_object_at_site_a_and_its_receptacles_at_site_b(mission):
    layout = M.mission_layout(mission, 0)
    spec = MISSION_SPECS[mission]
    target = layout.asset(layout.target_id)
    assert layout.task == mission and target.category == spec.milestones[0].target
    assert target.area == "site_a" and target.support != GRIPPER and layout.held_id is None
    recs = M.receptacle_ids(layout)
    assert set(recs) == {m.receptacle for m in spec.milestones if m.receptacle}
    assert all(layout.asset(i).area == "site_b" for i in recs.values())
    assert layout.receptacle_id == recs[spec.milestones[1].receptacle]
    twins = [a for a in layout.assets if a.category == target.category]
    assert len(twins) == 2  # the same-category distractor: a category alone is ambiguous
    unique = M.mission_layout(mission, 0, unique=True)
    assert [a for a in unique.assets if a.category == target.category] == [target]
    assert M.mission_layout(mission, 0) == layout  # one seed, one scene


def test_the_truth_names_each_milestones_instances_and_step_layouts_mark_the_held_object():
    layout = M.mission_layout("water_then_discard", 1)
    truth = M.mission_truth(layout)
    recs = M.receptacle_ids(layout)
    assert [(t.skill, t.target, t.receptacle) for t in truth] == [
        ("grasp_bottle", layout.target_id, None),
        ("water_plant", layout.target_id, recs["plant_pot"]),
        ("discard_bottle", layout.target_id, recs["trash_bin"]),
    ]
    grasp = M.step_layout(layout, "grasp_bottle", layout.target_id, None)
    assert grasp.task == "grasp_bottle" and grasp.held_id is None and grasp.assets == layout.assets
    water = M.step_layout(layout, "water_plant", layout.target_id, recs["plant_pot"])
    assert water.held_id == layout.target_id and water.receptacle_id == recs["plant_pot"]
    assert water.asset(layout.target_id).support == GRIPPER
    with pytest.raises(KeyError, match="no asset 'mug_9'"):
        M.step_layout(layout, "grasp_bottle", "mug_9", None)
    with pytest.raises(ValueError, match="not a mission layout"):
        M.mission_truth(grasp)


def test_overlapping_receptacles_are_refused_and_seeds_skip_them(monkeypatch):
    with pytest.raises(ValueError, match="unknown mission 'fly_away'"):
        M.mission_layout("fly_away", 0)
    assert M.mission_seeds("store_rect_block", 3) == (0, 1, 2)
    monkeypatch.setattr(M, "OVERLAP_MARGIN", 50.0)  # every pair of boxes now "overlaps"
    with pytest.raises(SceneError, match="storage_box_0 of store_block's layout overlaps"):
        M.mission_layout("store_rect_block", 0)
    with pytest.raises(SceneError, match="only 0 of 5 seeds from 0 join"):
        M.mission_seeds("store_rect_block", 1, limit=5)
    with pytest.raises(ValueError, match="n must be >= 0"):
        M.mission_seeds("store_rect_block", -1)
