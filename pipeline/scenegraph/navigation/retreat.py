"""Where a retreat flies: its rest poses and the free point it ends at (the executor's Recover).

Pure geometry on the Scene Graph's free-space cells; the mission executor flies the legs.
"""

from __future__ import annotations

import numpy as np

from pipeline.planning.ik import RestPose
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.navigation.approach import cell_boxes


def recover_legs(here: RestPose, goal: RestPose, inside=None) -> list[RestPose]:
    """The rest poses a recovery flies through: straight up to the goal's height first
    when below it (arm and yaw as they are), the goal, then ``inside`` (a free point)."""
    legs = [goal]
    if here.pos[2] < goal.pos[2] - 1e-3:
        up = np.array([here.pos[0], here.pos[1], goal.pos[2]])
        legs.insert(0, RestPose(up, here.yaw, here.theta))
    if inside is not None and np.linalg.norm(np.asarray(inside) - goal.pos) > 1e-6:
        legs.append(RestPose(np.asarray(inside, float), goal.yaw, goal.theta))
    return legs


def free_point(graph: SceneGraph, pos, inset: float, reach: float) -> np.ndarray | None:
    """The nearest point at least ``inset`` inside a free-space box cell, if within ``reach``."""
    _, lo, hi = cell_boxes(graph)
    lo, hi = lo + inset, hi - inset
    ok = np.all(hi > lo, axis=1)
    if not ok.any():
        return None
    p = np.asarray(pos, float)
    near = np.clip(p, lo[ok], hi[ok])
    d = np.linalg.norm(near - p, axis=1)
    k = int(np.argmin(d))
    return near[k] if d[k] <= reach else None
