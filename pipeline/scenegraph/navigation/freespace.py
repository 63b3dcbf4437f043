"""Convex decomposition of a layout's flyable volume into overlapping boxes (paper, Sec. VI).

The Scene Graph's Area-Polyhedron hierarchy (Sec. VI-A, after USS-Nav) needs
the free space as convex cells with known connectivity, eroded by the UAM's
clearance so that *any* point of a cell is a collision-free position of the
base centre (Sec. VI-B: "clearance-eroded reachable Polyhedra").

Method: seeded inflation of axis-aligned boxes in configuration space.

1. Obstacles are the static prims (walls, partition, pillar, tables, shelves,
   floor) and the resting assets (their upright prism boxes,
   :func:`pipeline.expert.obstacles.asset_box`); held assets move with the
   robot and are not obstacles.  Each oriented box is inflated by the
   clearance radius ``r`` and replaced by its axis-aligned bounding box.  The
   AABB of an oriented box grown by ``r`` contains its Minkowski sum with the
   ball of radius ``r``, so a base centre outside every inflated AABB keeps
   at least ``r`` from every obstacle (conservative for yawed prims only).
2. The bounds are the floor's footprint from the floor top to the highest
   wall top (the ceiling), shrunk by ``r``.
3. Seeds are the points of a regular grid; the next seed is the uncovered
   free grid point farthest from obstacles and from the accepted boxes.  A
   box grows from its seed one face at a time (round robin, ``grow_step``
   per face per round, each face stopping exactly at an obstacle face or the
   bound) until no face can move.  Boxes with a side below ``min_side`` are
   rejected (their grid points are not tried again); boxes inside another
   box are dropped.  It stops at ``coverage`` of the free grid points.
4. Coverage does not imply connectivity: a doorway is a few per cent of the
   volume.  So while two components of the box graph touch the same
   connected region of free grid points (6-neighbour), a breadth-first
   search on the grid finds the shortest free path between them and a box
   is grown from the point on it farthest from obstacles (``max_bridges``
   times at most).  Passages narrower than ``grid_step`` may be missed.
5. Two boxes are adjacent when they overlap with positive volume or share a
   face patch of at least ``min_contact_area``; the portal point is the
   centre of the overlap (its Chebyshev centre) or of the shared patch.

Everything is deterministic: no randomness, ties broken by grid order.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from pipeline.expert.obstacles import asset_box
from pipeline.planning.sdf import OrientedBox
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scene.layout import SceneLayout

HELD = "gripper"  # support of an asset held at the start: not an obstacle


@dataclass(frozen=True)
class FreeSpaceSettings:
    """Parameters of :func:`decompose` (SI units)."""

    clearance: float | None = None  # m; None: base bounding radius + clearance_margin
    clearance_margin: float = 0.05  # m, added to the base's bounding radius
    grid_step: float = 0.2  # m, spacing of seed and coverage points
    grow_step: float = 0.1  # m, growth of one face per round
    min_side: float = 0.1  # m, every side of an accepted box
    coverage: float = 0.98  # stop when this fraction of free grid points is covered
    max_cells: int = 96
    max_tries: int = 400  # grown boxes in all, accepted or not
    max_bridges: int = 16  # boxes grown to connect components of the box graph
    min_contact_area: float = 1e-3  # m^2, a shared face patch that counts as adjacency

    def __post_init__(self) -> None:
        for name in ("clearance_margin", "grid_step", "grow_step", "min_side", "min_contact_area"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"FreeSpaceSettings.{name} must be finite and >= 0, got {value}")
        for name in ("grid_step", "grow_step"):
            if getattr(self, name) <= 0:
                raise ValueError(f"FreeSpaceSettings.{name} must be positive")
        if self.clearance is not None and not (
            math.isfinite(self.clearance) and self.clearance >= 0
        ):
            raise ValueError(f"FreeSpaceSettings.clearance must be >= 0, got {self.clearance}")
        if not 0.0 < self.coverage <= 1.0:
            raise ValueError(f"FreeSpaceSettings.coverage must be in (0, 1], got {self.coverage}")
        if self.max_cells < 1 or self.max_tries < 1:
            raise ValueError("FreeSpaceSettings.max_cells and max_tries must be >= 1")
        if self.max_bridges < 0:
            raise ValueError("FreeSpaceSettings.max_bridges must be >= 0")


def base_radius(params: UAMParams = DEFAULT_PARAMS) -> float:
    """Bounding radius (m) of the base's collision spheres about the base centre."""
    spheres = [s for s in params.collision_spheres if s.body == "base"]
    if not spheres:
        raise ValueError("UAMParams.collision_spheres has no sphere on the base")
    return max(math.hypot(*s.offset) + s.radius for s in spheres)


def clearance_radius(params: UAMParams, settings: FreeSpaceSettings) -> float:
    """The erosion radius: ``settings.clearance`` or the base radius plus the margin."""
    if settings.clearance is not None:
        return float(settings.clearance)
    return base_radius(params) + settings.clearance_margin


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """The decomposition: inflated obstacles, eroded bounds, boxes and their contacts."""

    clearance: float
    lower: np.ndarray  # (3,) eroded bounds of the base centre
    upper: np.ndarray
    obstacle_names: tuple[str, ...]
    obstacle_lo: np.ndarray  # (n, 3) inflated AABBs
    obstacle_hi: np.ndarray
    boxes: tuple[tuple[np.ndarray, np.ndarray], ...]  # (lo, hi) per cell
    contacts: tuple[tuple[int, int, str, np.ndarray, float], ...]  # (i, j, kind, point, measure)
    coverage: float  # fraction of free grid points inside some box
    n_tried: int  # boxes grown, accepted or rejected


def obstacle_boxes(layout: SceneLayout) -> list[OrientedBox]:
    """Every static prim and resting asset as an oriented box (held assets left out)."""
    boxes = [prim_box(s) for s in layout.static]
    boxes += [asset_box(a) for a in layout.assets if a.support != HELD]
    return boxes


def flight_bounds(layout: SceneLayout) -> tuple[np.ndarray, np.ndarray]:
    """Floor footprint from the floor top up to the highest wall top (before erosion)."""
    floors = [s for s in layout.static if s.kind == "floor"]
    walls = [s for s in layout.static if s.kind == "wall"]
    if not floors or not walls:
        raise ValueError("flight_bounds: the layout needs a floor and walls to bound the room")
    lo = np.min([aabb_of(prim_box(s))[0] for s in floors], axis=0)
    hi = np.max([aabb_of(prim_box(s))[1] for s in floors], axis=0)
    lo[2] = hi[2]  # the floor's top
    hi[2] = max(aabb_of(prim_box(w))[1][2] for w in walls)
    return lo, hi


def prim_box(s) -> OrientedBox:
    """A static prim as an oriented box."""
    return OrientedBox.from_pose(s.pose.pos, s.pose.quat, s.half_size, s.name)


def aabb_of(box: OrientedBox) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the axis-aligned bounding box of an oriented box."""
    half = np.abs(box.rotation) @ box.half_extents
    return box.center - half, box.center + half


def decompose(
    layout: SceneLayout,
    params: UAMParams = DEFAULT_PARAMS,
    settings: FreeSpaceSettings = FreeSpaceSettings(),
) -> FreeSpace:
    """Decompose the clearance-eroded flyable volume of ``layout`` into boxes (module doc)."""
    r = clearance_radius(params, settings)
    lo_b, hi_b = flight_bounds(layout)
    lower, upper = lo_b + r, hi_b - r
    if np.any(upper - lower < settings.min_side):
        raise ValueError(f"decompose: the room is too small for clearance {r:.3f} m")
    obs = obstacle_boxes(layout)
    o_lo = np.array([aabb_of(b)[0] - r for b in obs]).reshape(-1, 3)
    o_hi = np.array([aabb_of(b)[1] + r for b in obs]).reshape(-1, 3)
    grid, shape = _grid(lower, upper, settings.grid_step)
    inside = np.zeros(len(grid), bool)
    for lo, hi in zip(o_lo, o_hi, strict=True):
        inside |= np.all((grid > lo) & (grid < hi), axis=1)
    free = ~inside
    if not free.any():
        raise ValueError("decompose: no free grid point (clearance too large?)")
    d_obs = np.minimum(_box_distance(grid, o_lo, o_hi), _bound_distance(grid, lower, upper))
    boxes, tried, n_tried = _cover(grid, free, d_obs, lower, upper, o_lo, o_hi, settings)
    for _ in range(settings.max_bridges):
        seed = _bridge_seed(grid, shape, free & ~tried, d_obs, boxes, settings.min_contact_area)
        if seed is None:
            break
        lo, hi = grow_box(grid[seed], lower, upper, o_lo, o_hi, settings.grow_step)
        n_tried += 1
        if np.min(hi - lo) < settings.min_side:
            tried[seed] = True
        else:
            boxes.append((lo, hi))
    boxes = _drop_contained(boxes)
    covered = np.zeros(len(grid), bool)
    for lo, hi in boxes:
        covered |= _inside(grid, lo, hi)
    coverage = float(covered[free].mean())
    return FreeSpace(
        clearance=r,
        lower=lower,
        upper=upper,
        obstacle_names=tuple(b.name for b in obs),
        obstacle_lo=o_lo,
        obstacle_hi=o_hi,
        boxes=tuple(boxes),
        contacts=tuple(box_contacts(boxes, settings.min_contact_area)),
        coverage=coverage,
        n_tried=n_tried,
    )


def _grid(lower, upper, step) -> tuple[np.ndarray, tuple[int, int, int]]:
    """(P, 3) cell-centred grid points in C order, and the grid's shape."""
    axes = []
    for lo, hi in zip(lower, upper, strict=True):
        a = np.arange(lo + step / 2, hi, step)
        axes.append(a if a.size else np.array([(lo + hi) / 2]))
    shape = tuple(a.size for a in axes)
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3), shape


def _inside(points, lo, hi) -> np.ndarray:
    return np.all((points >= lo) & (points <= hi), axis=1)


def _box_distance(points, lo, hi) -> np.ndarray:
    """(P,) distance from each point to the nearest of the boxes (0 inside one)."""
    if len(lo) == 0:
        return np.full(len(points), np.inf)
    gap = np.maximum(np.maximum(lo[None] - points[:, None], points[:, None] - hi[None]), 0.0)
    return np.sqrt((gap * gap).sum(-1)).min(axis=1)


def _bound_distance(points, lower, upper) -> np.ndarray:
    return np.minimum(points - lower, upper - points).min(axis=1)


def _cover(grid, free, d_obs, lower, upper, o_lo, o_hi, s: FreeSpaceSettings):
    boxes: list[tuple[np.ndarray, np.ndarray]] = []
    covered = np.zeros(len(grid), bool)
    tried = np.zeros(len(grid), bool)
    d_cov = np.full(len(grid), np.inf)
    n_tried = 0
    while len(boxes) < s.max_cells and n_tried < s.max_tries:
        if covered[free].mean() >= s.coverage:
            break
        cand = free & ~covered & ~tried
        if not cand.any():
            break
        seed = int(np.argmax(np.where(cand, np.minimum(d_obs, d_cov), -np.inf)))
        lo, hi = grow_box(grid[seed], lower, upper, o_lo, o_hi, s.grow_step)
        n_tried += 1
        inside = _inside(grid, lo, hi)
        if np.min(hi - lo) < s.min_side:
            tried |= inside
            tried[seed] = True
            continue
        boxes.append((lo, hi))
        covered |= inside
        d_cov = np.minimum(d_cov, _box_distance(grid, lo[None], hi[None]))
    return boxes, tried, n_tried


def _components(n: int, contacts) -> np.ndarray:
    """(n,) component label of each box in the graph of ``contacts`` (union-find)."""
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j, *_ in contacts:
        parent[root(i)] = root(j)
    return np.array([root(i) for i in range(n)], dtype=int)


def _bridge_seed(grid, shape, passable, d_obs, boxes, min_area) -> int | None:
    """A grid point between two box-graph components in one free region, or None.

    Multi-source BFS over ``passable`` grid points from the points covered by
    one component until a point covered by another is reached; the seed is
    the uncovered point of that path with the largest obstacle distance.
    """
    labels = _components(len(boxes), box_contacts(boxes, min_area))
    if len(set(labels.tolist())) < 2:
        return None
    owner = np.full(len(grid), -1)
    for b in reversed(range(len(boxes))):  # the lowest box index wins
        owner[_inside(grid, *boxes[b])] = labels[b]
    for comp in sorted(set(labels.tolist())):
        path = _grid_path(shape, passable | (owner >= 0), owner, comp)
        if path is not None:
            gaps = [p for p in path if owner[p] < 0]
            if gaps:
                return max(gaps, key=lambda p: (d_obs[p], -p))
    return None


def _grid_path(shape, passable, owner, comp: int) -> list[int] | None:
    """Shortest 6-neighbour path from ``comp``'s points to another component's, or None."""
    strides = (shape[1] * shape[2], shape[2], 1)
    sources = np.flatnonzero(owner == comp)
    parent = dict.fromkeys(sources.tolist(), -1)
    queue = deque(sources.tolist())
    while queue:
        p = queue.popleft()
        ijk = (p // strides[0], (p // strides[1]) % shape[1], p % shape[2])
        for axis in range(3):
            for step in (-1, 1):
                if not 0 <= ijk[axis] + step < shape[axis]:
                    continue
                q = p + step * strides[axis]
                if q in parent or not passable[q]:
                    continue
                parent[q] = p
                if owner[q] >= 0 and owner[q] != comp:
                    path = [q]
                    while parent[path[-1]] != -1:
                        path.append(parent[path[-1]])
                    return path
                queue.append(q)
    return None


def grow_box(seed, lower, upper, o_lo, o_hi, step: float) -> tuple[np.ndarray, np.ndarray]:
    """The box grown from ``seed`` face by face until every face touches an obstacle or bound.

    Each round moves every face by at most ``step``; a face's limit is the
    nearest obstacle face ahead among the obstacles overlapping the box's
    cross-section (strictly: touching obstacles do not block), so the box
    never enters an obstacle and ends with its faces exactly on them.
    """
    lo, hi = np.array(seed, float), np.array(seed, float)
    moving = True
    while moving:
        moving = False
        for k in range(3):
            j = [a for a in range(3) if a != k]
            cross = np.all((o_lo[:, j] < hi[j]) & (o_hi[:, j] > lo[j]), axis=1)
            ahead = cross & (o_lo[:, k] >= hi[k])
            behind = cross & (o_hi[:, k] <= lo[k])
            lim_hi = min(upper[k], o_lo[ahead, k].min(initial=np.inf))
            lim_lo = max(lower[k], o_hi[behind, k].max(initial=-np.inf))
            new_hi, new_lo = min(hi[k] + step, lim_hi), max(lo[k] - step, lim_lo)
            moving |= new_hi > hi[k] or new_lo < lo[k]
            hi[k], lo[k] = max(hi[k], new_hi), min(lo[k], new_lo)
    return lo, hi


def _drop_contained(boxes):
    """Boxes not inside another (of two equal boxes the first is kept)."""

    def within(i: int, j: int) -> bool:
        (lo, hi), (lo2, hi2) = boxes[i], boxes[j]
        if not (np.all(lo >= lo2) and np.all(hi <= hi2)):
            return False
        return j < i or np.any(lo != lo2) or np.any(hi != hi2)

    n = len(boxes)
    return [boxes[i] for i in range(n) if not any(j != i and within(i, j) for j in range(n))]


def box_contacts(boxes, min_area: float, tol: float = 1e-9):
    """(i, j, kind, point, measure) for i < j: ``overlap`` (volume) or ``face`` (patch area)."""
    out = []
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            lo = np.maximum(boxes[i][0], boxes[j][0])
            hi = np.minimum(boxes[i][1], boxes[j][1])
            ext = hi - lo
            if np.all(ext > tol):
                out.append((i, j, "overlap", 0.5 * (lo + hi), float(np.prod(ext))))
                continue
            thin = np.abs(ext) <= tol
            if thin.sum() == 1 and np.all(ext[~thin] > tol):
                area = float(np.prod(ext[~thin]))
                if area >= min_area:
                    out.append((i, j, "face", 0.5 * (lo + hi), area))
    return out
