"""Semantic areas of a room: the regions its partition walls separate (paper, Sec. VI-A).

The Scene Graph groups free-space Polyhedra and object instances into Areas
(USS-Nav's semantic regions).  Here they are computed from the geometry of
the static prims, never copied from labels: an *interior wall* is a prim of
kind ``wall`` whose footprint lies strictly inside the room (the outer walls
touch the floor's edge).  The interior walls of one partition share a thin
axis; the room is cut there into

* a ``corridor`` band around the partition plane (half width: the wall's
  half thickness + the clearance + ``corridor_margin``), which holds the
  doorway, and
* one region on each side, named after the furniture standing there (a side
  with a ``table`` or ``shelf`` whose prims carry a site label takes that
  label, e.g. ``site_a``; otherwise ``<axis>_neg`` / ``<axis>_pos``).

A room without interior walls is one area, ``room``.  A point belongs to the
region containing it (regions tile the bounds; the corridor wins on its
boundary).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from pipeline.scene.layout import SceneLayout, StaticPrim
from pipeline.scenegraph.graph.model import AREA_KINDS
from pipeline.scenegraph.navigation.freespace import aabb_of, prim_box

SITE_KINDS = ("table", "shelf")
AXES = "xyz"


@dataclass(frozen=True)
class AreaRegion:
    """An axis-aligned region of the room that forms one semantic area."""

    name: str
    kind: str  # one of AREA_KINDS
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def __post_init__(self) -> None:
        if self.kind not in AREA_KINDS:
            raise ValueError(f"AreaRegion {self.name!r}: kind {self.kind!r} not in {AREA_KINDS}")
        if any(lo > hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"AreaRegion {self.name!r}: lower {self.lower} > upper {self.upper}")

    def contains(self, point) -> bool:
        p = np.asarray(point, float)
        return bool(np.all(p >= np.asarray(self.lower)) and np.all(p <= np.asarray(self.upper)))


def _footprint(s: StaticPrim) -> tuple[np.ndarray, np.ndarray]:
    """The AABB (lo, hi) of a yaw-rotated prim."""
    return aabb_of(prim_box(s))


def interior_walls(layout: SceneLayout, lower, upper, tol: float = 1e-6) -> list[StaticPrim]:
    """Walls whose footprint lies strictly inside the room bounds (the partitions)."""
    out = []
    for s in layout.static:
        if s.kind != "wall":
            continue
        lo, hi = _footprint(s)
        if np.all(lo[:2] > lower[:2] + tol) and np.all(hi[:2] < upper[:2] - tol):
            out.append(s)
    return out


def area_regions(
    layout: SceneLayout, lower, upper, clearance: float, corridor_margin: float = 0.25
) -> tuple[AreaRegion, ...]:
    """The regions that tile the box ``lower``..``upper`` (see the module docstring).

    ``lower``/``upper`` are the room's bounds inside its outer walls (before
    erosion).  Only the first partition axis is used: the scenes here have one
    partition; a second one would need a recursive split.
    """
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    walls = interior_walls(layout, lower, upper)
    if not walls:
        return (AreaRegion("room", "room", tuple(lower), tuple(upper)),)
    boxes = [_footprint(w) for w in walls]
    halves = [(hi - lo)[:2] / 2 for lo, hi in boxes]
    axis = int(Counter(int(np.argmin(h)) for h in halves).most_common(1)[0][0])
    on_axis = [b for b, h in zip(boxes, halves, strict=True) if int(np.argmin(h)) == axis]
    plane = float(np.mean([(lo[axis] + hi[axis]) / 2 for lo, hi in on_axis]))
    band = max((hi[axis] - lo[axis]) / 2 for lo, hi in on_axis) + clearance + corridor_margin
    cuts = (max(lower[axis], plane - band), min(upper[axis], plane + band))
    sides = _side_names(layout, axis, plane)
    out = []
    for name, kind, a, b in (
        (sides[0], "site", lower[axis], cuts[0]),
        ("corridor", "corridor", cuts[0], cuts[1]),
        (sides[1], "site", cuts[1], upper[axis]),
    ):
        if b > a:
            lo, hi = lower.copy(), upper.copy()
            lo[axis], hi[axis] = a, b
            out.append(AreaRegion(name, kind, tuple(map(float, lo)), tuple(map(float, hi))))
    return tuple(out)


def _side_names(layout: SceneLayout, axis: int, plane: float) -> tuple[str, str]:
    """The site label of the furniture on each side of the plane, or ``<axis>_neg/pos``."""
    votes: tuple[Counter[str], Counter[str]] = (Counter(), Counter())
    for s in layout.static:
        if s.kind in SITE_KINDS and s.area.startswith("site"):
            votes[int(s.pose.pos[axis] > plane)][s.area] += 1
    names = []
    for side, suffix in ((0, "neg"), (1, "pos")):
        best = votes[side].most_common(1)
        names.append(best[0][0] if best else f"{AXES[axis]}_{suffix}")
    if names[0] == names[1]:
        names = [f"{AXES[axis]}_neg", f"{AXES[axis]}_pos"]
    return names[0], names[1]


def area_of(regions: tuple[AreaRegion, ...], point) -> str | None:
    """The name of the region containing ``point`` (corridor first), or None outside all."""
    ordered = sorted(regions, key=lambda r: r.kind != "corridor")
    for region in ordered:
        if region.contains(point):
            return region.name
    return None


def area_of_box(regions: tuple[AreaRegion, ...], lo, hi) -> str | None:
    """The region of a box (e.g. a prim's AABB) when the box lies in one, else None."""
    name = area_of(regions, 0.5 * (np.asarray(lo, float) + np.asarray(hi, float)))
    if name is None:
        return None
    region = next(r for r in regions if r.name == name)
    tol = 1e-6
    inside = np.all(np.asarray(lo) >= np.asarray(region.lower) - tol) and np.all(
        np.asarray(hi) <= np.asarray(region.upper) + tol
    )
    return name if inside else None
