"""Cross-site mission scenes: one room holding every object a mission family touches.

The scene randomiser samples a *local-skill* layout (one target, one
receptacle, the UAM near them).  A mission (paper, Sec. VII-A) needs the
object to acquire at site A and its receptacles at site B, in one room.  One
seed fixes one environment (the randomiser draws the room first), so the
mission layout of ``(mission, seed)`` joins:

* the grasp layout of the mission's first milestone with ``site="site_a"``:
  the target, its distractors (a same-category one of another colour, so a
  category-only choice is ambiguous) and the UAM's start near them;
* per receptacle category, the receptacle of that held-object skill's layout
  with ``site="site_b"`` (the pot and box on table B, the bin beside it).

``unique=True`` drops the target's same-category distractors (the missions'
own colour-less phrasings then ground).  A join whose receptacles overlap
each other or the site-A objects raises :class:`~pipeline.scene.errors.SceneError`;
:func:`mission_seeds` walks seeds and keeps the ones that join.

:func:`mission_truth` names the instance each milestone must act on (what an
audit of the grounding compares against) and :func:`step_layout` is the
layout view a milestone's success predicate and the runtime's limits are
built on (same prims and assets, that milestone's target, receptacle, held
object and UAM state).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pipeline import constants as C
from pipeline.scene.errors import SceneError
from pipeline.scene.layout import AssetPlacement, SceneLayout, UAMInitialState
from pipeline.scene.randomiser import layout_for_seed
from pipeline.scene.requests import SKILL_REQUESTS
from pipeline.scene.validate import GRIPPER
from pipeline.tasks import geometry as G
from pipeline.tasks.skills import MISSION_SPECS, mission_spec, skill_spec

# the held-object skill whose layout places each receptacle category
RECEPTACLE_SKILL = {
    "plant_pot": "water_plant",
    "trash_bin": "discard_bottle",
    "storage_box": "store_block",
}
OVERLAP_MARGIN = 0.03  # m between two assets' boxes


@dataclass(frozen=True)
class MilestoneTruth:
    """The instances milestone ``index`` (``skill``) must act on in a mission layout."""

    index: int
    skill: str
    target: str
    receptacle: str | None


def _boxes_overlap(a: AssetPlacement, b: AssetPlacement, margin: float) -> bool:
    ca, cb = G.centre(a), G.centre(b)
    ha, hb = G.half_extents(a), G.half_extents(b)
    return bool(np.all(np.abs(ca - cb) < ha + hb + margin))


def mission_layout(mission: str, seed: int, *, unique: bool = False) -> SceneLayout:
    """The layout of ``mission`` for ``seed`` (module doc); SceneError when it cannot join."""
    spec = mission_spec(mission)
    first = spec.milestones[0]
    if skill_spec(first.skill).target_held:
        raise SceneError(f"mission {mission}: its first milestone {first.skill} is not a grasp")
    pick = layout_for_seed(
        first.skill, seed, request=replace(SKILL_REQUESTS[first.skill], site="site_a")
    )
    target = pick.asset(pick.target_id)
    assets = [a for a in pick.assets if not unique or a is target or a.category != target.category]
    receptacles = []
    for cat in dict.fromkeys(m.receptacle for m in spec.milestones if m.receptacle):
        skill = RECEPTACLE_SKILL[cat]
        req = replace(SKILL_REQUESTS[skill], site="site_b")
        held = layout_for_seed(skill, seed, request=req)
        if held.static != pick.static:  # pragma: no cover - the randomiser draws the room first
            raise SceneError(f"mission {mission} seed {seed}: {skill}'s room differs")
        rec = held.asset(held.receptacle_id)
        for other in assets:
            if _boxes_overlap(rec, other, OVERLAP_MARGIN):
                raise SceneError(
                    f"mission {mission} seed {seed}: the {cat} {rec.instance_id} of {skill}'s "
                    f"layout overlaps {other.instance_id} at {other.area}"
                )
        if any(a.instance_id == rec.instance_id for a in assets):
            raise SceneError(f"mission {mission} seed {seed}: two assets named {rec.instance_id}")
        assets.append(rec)
        receptacles.append(rec.instance_id)
    return SceneLayout(
        seed, mission, pick.static, tuple(assets), pick.uam, pick.target_id, receptacles[0]
    )


def mission_seeds(
    mission: str, n: int, start: int = 0, *, limit: int = C.MISSION_SEED_WINDOW
) -> tuple[int, ...]:
    """The first ``n`` seeds from ``start`` whose mission layout joins (module doc)."""
    if n < 0:
        raise ValueError(f"mission_seeds: n must be >= 0, got {n}")
    out = []
    for seed in range(start, start + limit):
        if len(out) == n:
            break
        try:
            mission_layout(mission, seed)
        except SceneError:
            continue
        out.append(seed)
    if len(out) < n:
        raise SceneError(f"mission {mission}: only {len(out)} of {limit} seeds from {start} join")
    return tuple(out)


def receptacle_ids(layout: SceneLayout) -> dict[str, str]:
    """Receptacle category -> instance id (one per category in a mission layout)."""
    out: dict[str, str] = {}
    for a in layout.assets:
        if a.category in RECEPTACLE_SKILL:
            if a.category in out:
                twice = f"{out[a.category]}, {a.instance_id}"
                raise SceneError(f"layout has two {a.category}s: {twice}")
            out[a.category] = a.instance_id
    return out


def mission_truth(layout: SceneLayout) -> tuple[MilestoneTruth, ...]:
    """Per milestone of the layout's mission, the instances it must act on."""
    if layout.task not in C.MISSIONS:
        raise ValueError(f"mission_truth: {layout.task!r} is not a mission layout")
    recs = receptacle_ids(layout)
    return tuple(
        MilestoneTruth(k, m.skill, layout.target_id, recs[m.receptacle] if m.receptacle else None)
        for k, m in enumerate(MISSION_SPECS[layout.task].milestones)
    )


def step_layout(
    layout: SceneLayout,
    skill: str,
    target: str,
    receptacle: str | None,
    uam: UAMInitialState | None = None,
) -> SceneLayout:
    """The layout view milestone ``skill`` on ``target`` (into ``receptacle``) is judged on.

    A held skill's target is marked as held (support ``gripper``), as the
    predicates and the runtime's obstacle sets expect.
    """
    spec = skill_spec(skill)
    layout.asset(target)
    if receptacle is not None:
        layout.asset(receptacle)
    held = target if spec.target_held else None
    assets = tuple(
        replace(a, support=GRIPPER) if a.instance_id == held else a for a in layout.assets
    )
    return replace(
        layout,
        task=skill,
        assets=assets,
        uam=uam or layout.uam,
        target_id=target,
        receptacle_id=receptacle,
        held_id=held,
    )
