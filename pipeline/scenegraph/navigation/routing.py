"""Topology-guided transfer to a handoff through the Scene Graph's cells (paper, Sec. VI-C).

"Each candidate handoff state h in H* is mapped to its containing Polyhedron.
From the current cell, graph search jointly selects a terminal handoff state
h* and a connected Polyhedron route (P_0, ..., P_L) according to route cost
and terminal feasibility" (Algorithm 1: TopologySearch, AssembleCorridor,
ExecuteTransfer).

* :func:`route`: Dijkstra over (cell, entry point) states.  The UAM starts
  at its position (inside cells, or linked through its own approach box,
  :meth:`~.regions.CandidateSet.attach`); moving from cell a to a neighbour b
  costs the distance from the entry point into a to the portal point of (a, b)
  plus ``height_weight`` per metre climbed or descended; a candidate is
  reached from a cell it links to (:class:`~.approach.Attachment`) at the cost
  of the last legs plus ``terminal_weight`` times its terminal cost.  So the
  first candidate settled is the joint optimum of route and terminal cost.
  Cells and portals too thin for the corridor planner's ``margin`` are skipped.
* :func:`straight_route`: the -R ablation, no topology: the straight segment to
  the best handoff by terminal cost and distance, through whatever cells it
  crosses; when it leaves the free space the corridor is the whole room (an
  obstacle-blind transfer) and the obstacles it passes are listed.
* :func:`assemble_corridor`: the route's pieces (start approach box, cells,
  approach box) with a *bridge* between two boxes that only share a face or
  overlap thinly: the shared patch extended through both boxes along the
  contact axis, which lies in their union, so the corridor is still free space
  and every consecutive overlap has an inscribed radius above the margin.
* :func:`plan_transfer`: :func:`~pipeline.planning.corridor.plan_corridor_transfer`
  from the start state to the handoff hover through that corridor.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.planning.bounds import BaseBounds
from pipeline.planning.corridor import TransferResult, plan_corridor_transfer
from pipeline.planning.polytope import Polyhedron
from pipeline.planning.sdf import OrientedBox, SceneGeometry
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.navigation.approach import Attachment, box_bounds, direct_links
from pipeline.scenegraph.navigation.freespace import base_radius
from pipeline.scenegraph.navigation.regions import Candidate, CandidateSet


class RoutingError(ValueError):
    """No route: ``reason`` is ``no_candidate``, ``start_outside`` or ``unreachable``."""

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class RouteSettings:
    """Search costs and the corridor planner's inset ``margin`` (m)."""

    margin: float = 0.1  # = plan_corridor_transfer's default
    height_weight: float = 0.5  # extra cost per m climbed or descended
    terminal_weight: float = 1.0  # weight of a candidate's terminal cost
    step: float = 0.05  # m, sampling of a straight segment

    def __post_init__(self) -> None:
        for name in ("margin", "height_weight", "terminal_weight", "step"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"RouteSettings.{name} must be finite and >= 0, got {v!r}")
        if self.step <= 0:
            raise ValueError("RouteSettings.step must be positive")


@dataclass(frozen=True, eq=False)
class Route:
    """Gamma: the cells in order, the points flown through, the chosen handoff, its cost."""

    kind: str  # "topology" or "straight" (-R)
    cells: tuple[int, ...]
    points: np.ndarray  # (n, 3): start, entry / portal points, handoff
    handoff: Candidate
    cost: float  # route + weighted terminal cost
    pieces: tuple[Polyhedron, ...]  # start box?, cells, approach box? (before bridging)
    blocked: bool = False  # straight: the segment leaves the free space
    hits: tuple[str, ...] = field(default=())  # straight: obstacles within the base radius

    def __post_init__(self) -> None:
        if self.kind not in ("topology", "straight"):
            raise ValueError(f"Route.kind must be 'topology' or 'straight', got {self.kind!r}")
        pts = np.asarray(self.points, float).reshape(-1, 3)
        if len(pts) < 2 or not np.all(np.isfinite(pts)) or not self.pieces:
            raise ValueError("Route needs >= 2 finite points and at least one piece")
        object.__setattr__(self, "points", pts)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.points, axis=0), axis=1).sum())


def _cost(a, b, s: RouteSettings) -> float:
    d = np.asarray(b, float) - np.asarray(a, float)
    return float(np.linalg.norm(d) + s.height_weight * abs(d[2]))


# --- junctions between pieces ----------------------------------------------------------------


def junction(a: Polyhedron, b: Polyhedron, margin: float) -> tuple[Polyhedron, ...] | None:
    """What joins ``a`` to ``b`` in a corridor: () when their overlap's inscribed radius
    exceeds ``margin``, (bridge,) for boxes in face contact or thin overlap, else None."""
    ba, bb = box_bounds(a), box_bounds(b)
    if ba is None or bb is None:
        try:
            return () if a.intersect(b).chebyshev_radius > margin else None
        except ValueError:
            return None
    lo, hi = np.maximum(ba[0], bb[0]), np.minimum(ba[1], bb[1])
    ext = hi - lo
    if np.all(ext > 0) and 0.5 * ext.min() > margin:
        return ()
    best, best_r = None, margin
    for k in np.argsort(ext):
        other = np.delete(ext, k)
        if ext[k] < -1e-9 or np.any(other <= 0):
            continue
        r = 0.5 * min(other.min(), ba[1][k] - ba[0][k], bb[1][k] - bb[0][k])
        if r > best_r:
            blo, bhi = lo.copy(), hi.copy()
            blo[k], bhi[k] = min(ba[0][k], bb[0][k]), max(ba[1][k], bb[1][k])
            best, best_r = Polyhedron.box(blo, bhi, f"bridge {a.name} / {b.name}"), r
    return None if best is None else (best,)


def assemble_corridor(route: Route, margin: float = 0.1) -> list[Polyhedron]:
    """The polyhedra for the corridor planner: the route's pieces, bridged where needed.

    Raises :class:`RoutingError` when two consecutive pieces cannot be joined
    with an overlap deeper than ``margin``.
    """
    out = [route.pieces[0]]
    for k, (a, b) in enumerate(itertools.pairwise(route.pieces)):
        j = junction(a, b, margin)
        if j is None:
            raise RoutingError(
                f"corridor pieces {k} ({a.name}) and {k + 1} ({b.name}) do not overlap by more "
                f"than the margin {margin} m",
                "unreachable",
            )
        out += [*j, b]
    return out


# --- the search ------------------------------------------------------------------------------


def _start(graph: SceneGraph, start) -> Attachment:
    if isinstance(start, Attachment):
        att = start
    else:
        p = np.asarray(getattr(start, "pos", start), float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError("route: start must be a position, a RestPose or an Attachment")
        att = Attachment(p, None, direct_links(graph, p), True)
    if not att.links:
        raise RoutingError(
            f"the start {np.round(att.pos, 3).tolist()} lies in no free-space cell and has no "
            "approach box (attach it with CandidateSet.attach)",
            "start_outside",
        )
    return att


def _candidates(candidates) -> list[Candidate]:
    cands = list(candidates.candidates if isinstance(candidates, CandidateSet) else candidates)
    if not cands:
        raise RoutingError("no candidate handoff: the interaction region is empty", "no_candidate")
    usable = [c for c in cands if c.attachment is not None and c.attachment.links]
    if not usable:
        raise RoutingError(
            f"none of the {len(cands)} candidate handoffs joins the cell graph", "no_candidate"
        )
    return usable


def _usable_links(att: Attachment, margin: float):
    """(cell, entry point, via the box) of the links the corridor planner can use."""
    return [(c, q, via) for c, q, r, via in att.links if not via or r > margin]


def route(graph: SceneGraph, start, candidates, settings: RouteSettings | None = None) -> Route:
    """Gamma and h*: the cheapest route from ``start`` to any candidate (module doc).

    ``start`` is a position, a RestPose or an :class:`~.approach.Attachment`;
    ``candidates`` a :class:`~.regions.CandidateSet` or a list of candidates.
    """
    s = settings or RouteSettings()
    cands, st = _candidates(candidates), _start(graph, start)
    ok_cell = [c.radius > s.margin for c in graph.cells]
    joins = {}
    for p in graph.portals:
        if ok_cell[p.a] and ok_cell[p.b]:
            j = junction(graph.cells[p.a].polyhedron, graph.cells[p.b].polyhedron, s.margin)
            if j is not None:
                joins[(p.a, p.b)] = joins[(p.b, p.a)] = np.asarray(p.point)
    ends: dict[int, list] = {}
    for k, c in enumerate(cands):
        for cell, q, via in _usable_links(c.attachment, s.margin):
            if ok_cell[cell]:
                ends.setdefault(cell, []).append((k, q, via))
    heap, tie = [], itertools.count()
    where: dict = {}  # state -> (point, predecessor)
    for cell, q, via in _usable_links(st, s.margin):
        if ok_cell[cell]:
            tag = "start/box" if via else "start"  # str: a portal state's tag is a cell id
            heapq.heappush(heap, (_cost(st.pos, q, s), next(tie), (cell, tag), q, None))
    for k, c in enumerate(cands):  # the start already inside a candidate's approach box
        box = c.attachment.box
        if box is not None and bool(box.contains(st.pos)) and st.box is None:
            h = _cost(st.pos, c.pos, s) + s.terminal_weight * c.cost
            heapq.heappush(heap, (h, next(tie), ("end", k, True), c.pos, None))
    done = set()
    while heap:
        cost, _, key, point, pred = heapq.heappop(heap)
        if key in done:
            continue
        done.add(key)
        where[key] = (point, pred)
        if key[0] == "end":
            return _build(graph, st, cands[key[1]], key, where, s)
        cell = key[0]
        for k, q, via in ends.get(cell, ()):
            c = cands[k]
            h = cost + _cost(point, q, s) + _cost(q, c.pos, s) + s.terminal_weight * c.cost
            heapq.heappush(heap, (h, next(tie), ("end", k, via), q, key))
        for nb in graph.neighbours(cell):
            if (cell, nb) in joins and (nb, cell) not in done:
                pt = joins[(cell, nb)]
                heapq.heappush(heap, (cost + _cost(point, pt, s), next(tie), (nb, cell), pt, key))
    starts = sorted({c for c, *_ in _usable_links(st, s.margin)})
    goals = sorted(ends)
    raise RoutingError(
        f"no candidate handoff is reachable: the start links to cells {starts}, the "
        f"{len(cands)} candidates to cells {goals}, and no usable portal path joins them "
        f"(cells and junctions must be wider than the margin {s.margin} m)",
        "unreachable",
    )


def _build(graph, st: Attachment, cand: Candidate, key, where, s: RouteSettings) -> Route:
    """The route of the settled end state ``key``.  States are (cell, entered from cell),
    (cell, "start" | "start/box") and ("end", candidate, via its approach box).

    Zero-cost re-entries (a -> b -> a through one portal point) are cut out:
    the points kept around the loop lie in the repeated (convex) cell.
    """
    chain = []
    while key is not None:
        chain.append(key)
        key = where[key][1]
    chain.reverse()
    k = 0
    while k < len(chain):
        later = [j for j in range(len(chain) - 1, k, -1) if chain[j][0] == chain[k][0]]
        if chain[k][0] != "end" and later:
            chain = chain[: k + 1] + chain[later[0] + 1 :]
        k += 1
    cells = tuple(k[0] for k in chain if k[0] != "end")
    first, last = chain[0], chain[-1]
    pieces = [st.box] if first[0] != "end" and first[1] == "start/box" else []
    pieces += [graph.cells[c].polyhedron for c in cells]
    if last[2]:
        pieces.append(cand.attachment.box)
    pts = [st.pos] + [where[k][0] for k in chain] + [cand.pos]
    pts = [p for i, p in enumerate(pts) if i == 0 or np.linalg.norm(p - pts[i - 1]) > 1e-9]
    cost = sum(_cost(a, b, s) for a, b in itertools.pairwise(pts)) + s.terminal_weight * cand.cost
    return Route("topology", cells, np.array(pts), cand, float(cost), tuple(pieces))


# --- the -R ablation: straight to the target -----------------------------------------------


def obstacle_scene(graph: SceneGraph) -> SceneGeometry:
    """Every furniture node and resting object of the graph as an oriented box."""
    nodes = [n for n in graph.nodes if not n.held]
    return SceneGeometry(
        [OrientedBox.from_pose(n.box.centre, n.box.quat, n.box.half, n.id) for n in nodes]
    )


def segment_hits(graph: SceneGraph, a, b, radius: float, step: float = 0.05) -> tuple[str, ...]:
    """Obstacles the straight segment a -> b passes within ``radius`` of, in order."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, math.ceil(np.linalg.norm(b - a) / step) + 1)
    d = obstacle_scene(graph).signed_distance(np.linspace(a, b, n))  # (n, O)
    names, hit = obstacle_scene(graph).names, d < radius
    order = np.argsort(
        [np.flatnonzero(hit[:, o])[0] if hit[:, o].any() else n for o in range(len(names))],
        kind="stable",
    )
    return tuple(names[o] for o in order if hit[:, o].any())


def straight_route(
    graph: SceneGraph,
    start,
    candidates,
    settings: RouteSettings | None = None,
    params: UAMParams = DEFAULT_PARAMS,
) -> Route:
    """The -R ablation: straight to the handoff of least distance + terminal cost.

    The corridor is the sequence of pieces (start box, cells, approach box)
    the sampled segment passes through; if some sample lies in none of them
    the route is ``blocked`` and its single piece is the room (eroded by the
    base radius): a transfer that ignores the obstacles, ``hits`` listing those
    the segment passes within the base radius of.
    """
    s = settings or RouteSettings()
    cands, st = _candidates(candidates), _start(graph, start)
    cand = min(cands, key=lambda c: _cost(st.pos, c.pos, s) + s.terminal_weight * c.cost)
    pieces = [st.box] if st.box is not None else []
    ids = [-1] if st.box is not None else []
    pieces += [c.polyhedron for c in graph.cells if c.radius > s.margin]
    ids += [c.id for c in graph.cells if c.radius > s.margin]
    if cand.attachment.box is not None:
        pieces.append(cand.attachment.box)
        ids.append(-2)
    n = max(2, math.ceil(np.linalg.norm(cand.pos - st.pos) / s.step) + 1)
    samples = np.linspace(st.pos, cand.pos, n)
    inside = np.array([p.contains(samples) for p in pieces]).reshape(len(pieces), n)
    seq, k, blocked = [], 0, False
    while k < n:
        runs = [_run(inside[j], k) for j in range(len(pieces))]
        j = int(np.argmax(runs))
        if runs[j] == 0:
            blocked = True
            break
        seq.append(j)
        k += runs[j]
    chain = [pieces[j] for j in seq]
    blocked |= any(junction(a, b, s.margin) is None for a, b in itertools.pairwise(chain))
    r = base_radius(params)
    hits = segment_hits(graph, st.pos, cand.pos, r, s.step)
    cost = _cost(st.pos, cand.pos, s) + s.terminal_weight * cand.cost
    if blocked:
        room = Polyhedron.box(np.array(graph.lower) + r, np.array(graph.upper) - r, "room")
        return Route("straight", (), np.array([st.pos, cand.pos]), cand, cost, (room,), True, hits)
    cells = tuple(ids[j] for j in seq if ids[j] >= 0)
    return Route(
        "straight",
        cells,
        np.array([st.pos, cand.pos]),
        cand,
        cost,
        tuple(pieces[j] for j in seq),
        False,
        hits,
    )


def _run(inside: np.ndarray, k: int) -> int:
    """How many consecutive samples from ``k`` on are inside."""
    out = np.flatnonzero(~inside[k:])
    return int(out[0]) if out.size else int(inside.size - k)


# --- the transfer ----------------------------------------------------------------------------


def plan_transfer(
    graph: SceneGraph, start_state, route: Route, bounds: BaseBounds, **options
) -> TransferResult:
    """Fly from ``start_state`` ((s, 3): p, v, a, ...) to the route's handoff hover.

    ``options`` go to :func:`~pipeline.planning.corridor.plan_corridor_transfer`
    (``margin`` also sets the bridging).  Raises ValueError when the start
    state is not at the route's start or the route names cells the graph
    lacks; check ``.ok`` of the result.
    """
    head = np.asarray(start_state, float)
    if head.ndim != 2 or head.shape[1] != 3:
        raise ValueError(f"plan_transfer: start_state must be (s, 3), got {head.shape}")
    if np.linalg.norm(head[0] - route.points[0]) > 1e-6:
        raise ValueError(
            f"plan_transfer: the start state {np.round(head[0], 3).tolist()} is not the route's "
            f"start {np.round(route.points[0], 3).tolist()}"
        )
    if any(not 0 <= c < len(graph.cells) for c in route.cells):
        raise ValueError(f"plan_transfer: route cells {route.cells} are not all in the graph")
    polys = assemble_corridor(route, options.get("margin", 0.1))
    end = route.handoff.state(head.shape[0])
    return plan_corridor_transfer(head, end, polys, bounds, s=head.shape[0], **options)
