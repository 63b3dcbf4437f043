"""A mission run drawn over its Scene Graph: top (x-y) and side (x-z) views.

:func:`plot_mission` takes the scene graph a mission ran in and the mission's
result (:meth:`pipeline.scenegraph.mission.outcome.MissionResult.to_json`) and draws

* the room bounds, the furniture and walls (grey, their oriented boxes
  projected) and the objects (markers in their colour, labelled by id);
* the free-space cells (translucent xy hulls of their vertices, numbered),
  the cells of each route highlighted in the route's colour;
* each Navigate's route: its points as a dashed polyline (a topology route)
  or a dotted one with crosses (a straight -R route; "blocked" when it leaves
  the free space), the feasible handoff region's candidates as small dots and
  the chosen handoff as a star;
* the executed base path coloured by time (with a colour bar), its start and
  end marked;

and, in the side view, the path, route points, handoffs and the furniture's
boxes in x-z.  The title names the mission, seed, ablation ("full" for none),
the outcome and, for a failure, its stage and shortened reason.  The image is
written atomically (:func:`pipeline.infra.atomic.write_with`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from pipeline.infra.atomic import write_with
from pipeline.scenegraph.graph.model import Node, SceneGraph

__all__ = ["REQUIRED", "plot_mission"]

REQUIRED = ("path", "routes")  # the result keys the plot cannot do without
_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
_PATH_CMAP = "viridis"
_ROUTE_COLOURS = ("C3", "C1", "C4", "C6", "C5", "C9", "C2", "C8")
_STRAIGHT_COLOUR = "C3"


def _short(text, n: int = 70) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 1] + "…"


def _hull(points: np.ndarray) -> np.ndarray | None:
    """The 2-D convex hull's vertices in order, None when the points are degenerate."""
    pts = np.unique(np.round(np.asarray(points, float), 9), axis=0)
    if len(pts) < 3:
        return None
    try:
        return pts[ConvexHull(pts).vertices]
    except QhullError:  # collinear: no area to draw
        return None


def _box_corners(node: Node) -> np.ndarray:
    """The 8 corners of the node's oriented box, (8, 3)."""
    box = node.box
    return np.asarray(box.centre) + (_SIGNS * np.asarray(box.half)) @ box.rotation().T


def _points(value, what: str) -> np.ndarray:
    pts = np.asarray(value if value is not None else [], float)
    if pts.size == 0:
        return np.zeros((0, 3))
    if pts.ndim == 1 and pts.shape[0] == 3:
        pts = pts[None]
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise ValueError(f"{what} must be finite [x, y, z] points, got shape {pts.shape}")
    return pts


def _check(graph: SceneGraph, result) -> tuple[dict, np.ndarray, np.ndarray, list[dict]]:
    """The result as a dict, its path (t, pos) and its routes, checked."""
    if hasattr(result, "to_json") and not isinstance(result, Mapping):
        result = result.to_json()
    if not isinstance(result, Mapping):
        raise ValueError(f"result must be a mission result dict, got {type(result).__name__}")
    for key in REQUIRED:
        if key not in result or result[key] is None:
            raise ValueError(f"mission result has no {key!r} (keys: {sorted(result)})")
    path = result["path"]
    if not isinstance(path, Mapping) or "t" not in path or "pos" not in path:
        raise ValueError("mission result 'path' must be a dict with 't' and 'pos'")
    t = np.asarray(path["t"], float).reshape(-1)
    pos = _points(path["pos"], "path 'pos'")
    if len(t) != len(pos):
        raise ValueError(f"path has {len(t)} times but {len(pos)} positions")
    routes = result["routes"]
    if not isinstance(routes, Sequence) or isinstance(routes, str):
        raise ValueError("mission result 'routes' must be a list of route dicts")
    n = len(graph.cells)
    for i, r in enumerate(routes):
        if not isinstance(r, Mapping):
            raise ValueError(f"route {i} must be a dict, got {type(r).__name__}")
        bad = [
            c for c in r.get("cells", ()) if not (isinstance(c, int | np.integer) and 0 <= c < n)
        ]
        if bad:
            raise ValueError(
                f"route {i} (step {r.get('step')}): cells {bad} not in the graph "
                f"({n} cells): was it planned in another scene?"
            )
    return dict(result), t, pos, list(routes)


def _title(result: Mapping) -> str:
    mission, seed = result.get("mission") or "mission", result.get("seed")
    head = f"{mission}, seed {seed}, {result.get('ablation') or 'full'}: "
    if result.get("success"):
        head += "SUCCESS"
    else:
        failure = result.get("failure")
        if failure:
            stage, reason = [*failure, ""][:2]
            head += f"FAILED at {stage}: {_short(reason, 60)}"
        else:
            head += "FAILED"
    ms = result.get("milestones")
    if ms is not None:
        want = result.get("expected_milestones") or len(ms)
        head += f"  (milestones {sum(bool(m) for m in ms)}/{want})"
    text = result.get("instruction")
    return f"{head}\n\u201c{_short(text, 90)}\u201d" if text else head


def _route_style(i: int, r: Mapping) -> tuple[str, str, str]:
    """(colour, line style, label) of route ``i``."""
    straight = r.get("kind") == "straight"
    colour = _STRAIGHT_COLOUR if straight else _ROUTE_COLOURS[i % len(_ROUTE_COLOURS)]
    label = f"step {r.get('step', i)} {r.get('purpose') or 'route'}: {r.get('kind', '?')}"
    if r.get("blocked"):
        label += " (BLOCKED)"
    return colour, (":" if straight else "--"), label


def _draw_top(ax, graph: SceneGraph, routes, pos, t, norm) -> object:
    from matplotlib import colors as mcolors  # lazy: matplotlib, only on this path
    from matplotlib.patches import Polygon, Rectangle  # lazy: matplotlib, only on this path

    lo, hi = np.asarray(graph.lower), np.asarray(graph.upper)
    ax.add_patch(Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ls=":", ec="0.5", lw=0.8))
    # free-space cells, then the routes' cells over them
    hulls = {c.id: _hull(np.asarray(c.vertices)[:, :2]) for c in graph.cells}
    for c in graph.cells:
        if hulls[c.id] is None:
            continue
        ax.add_patch(
            Polygon(
                hulls[c.id], closed=True, fc="tab:blue", ec="tab:blue", alpha=0.06, lw=0.6, zorder=1
            )
        )
        ax.text(
            c.centre[0],
            c.centre[1],
            str(c.id),
            fontsize=6,
            color="tab:blue",
            alpha=0.7,
            ha="center",
            va="center",
            zorder=2,
        )
    for i, r in enumerate(routes):
        colour, _, _ = _route_style(i, r)
        for cid in r.get("cells", ()):
            if hulls[cid] is not None:
                ax.add_patch(
                    Polygon(
                        hulls[cid], closed=True, fc=colour, ec=colour, alpha=0.13, lw=1.2, zorder=2
                    )
                )
    # furniture and walls
    for n in graph.furniture:
        if n.category == "floor":
            continue
        foot = _hull(_box_corners(n)[:, :2])
        if foot is None:
            continue
        wall = n.category == "wall"
        ax.add_patch(
            Polygon(foot, closed=True, fc="0.45" if wall else "0.75", ec="0.3", lw=0.5, zorder=3)
        )
        if not wall:
            ax.text(
                n.box.centre[0],
                n.box.centre[1],
                n.id,
                fontsize=6,
                color="0.25",
                ha="center",
                va="center",
                style="italic",
                zorder=4,
            )
    # objects
    for n in graph.objects:
        colour = n.colour if mcolors.is_color_like(n.colour) else "C1"
        ax.scatter(
            n.pos[0],
            n.pos[1],
            s=36,
            c=[colour],
            edgecolors="k",
            linewidths=0.6,
            marker="o",
            zorder=6,
        )
        ax.annotate(
            n.id, n.pos[:2], xytext=(4, 4), textcoords="offset points", fontsize=7, zorder=7
        )
    # routes: region, polyline, handoff
    for i, r in enumerate(routes):
        _draw_route(ax, i, r, 1, labelled=True)
    # the executed path
    mappable = _draw_path(ax, pos[:, :2], t, norm)
    _frame(ax, lo, hi, 1, "top view (x-y)")
    return mappable


def _draw_route(ax, i: int, r: Mapping, dim_y: int, *, labelled: bool) -> None:
    """Route ``i``'s candidate region, polyline and handoff poses, x against dimension
    ``dim_y``; the polyline named in the legend where ``labelled``."""
    colour, ls, label = _route_style(i, r)
    region = _points(r.get("region"), f"route {i} 'region'")
    if len(region):
        ax.scatter(region[:, 0], region[:, dim_y], s=5, c=colour, alpha=0.5, lw=0, zorder=5)
    pts = _points(r.get("points"), f"route {i} 'points'")
    if len(pts):
        marker = "x" if r.get("kind") == "straight" else "."
        ax.plot(
            pts[:, 0],
            pts[:, dim_y],
            ls=ls,
            marker=marker,
            ms=5,
            color=colour,
            lw=1.6,
            label=label if labelled else None,
            zorder=8,
        )
    hand = _points(r.get("handoff"), f"route {i} 'handoff'")
    if len(hand):
        ax.scatter(
            hand[:, 0],
            hand[:, dim_y],
            s=160,
            marker="*",
            c=colour,
            edgecolors="k",
            linewidths=0.7,
            zorder=10,
            label=f"handoff pose (route {i})",
        )


def _frame(ax, lo, hi, dim_y: int, title: str) -> None:
    """Limits (x against dimension ``dim_y`` of the bounds), equal aspect, labels, title."""
    ax.set_xlim(lo[0] - 0.1, hi[0] + 0.1)
    ax.set_ylim(lo[dim_y] - 0.1, hi[dim_y] + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel(f"{'xyz'[dim_y]} [m]")
    ax.set_title(title, fontsize=9)


def _draw_path(ax, xy: np.ndarray, t: np.ndarray, norm):
    """The path coloured by time, its start (circle) and end (square); the mappable."""
    from matplotlib.collections import LineCollection  # lazy: matplotlib, only on this path

    if len(xy) == 0:
        return None
    mappable = None
    if len(xy) >= 2:
        segs = np.stack([xy[:-1], xy[1:]], axis=1)
        lc = LineCollection(segs, cmap=_PATH_CMAP, norm=norm, linewidths=2.2, zorder=9)
        lc.set_array(0.5 * (t[:-1] + t[1:]))
        ax.add_collection(lc)
        mappable = lc
    ax.plot(*xy[0], "o", ms=8, mfc="white", mec="k", mew=1.2, zorder=11, label="start")
    ax.plot(*xy[-1], "s", ms=7, mfc="k", mec="k", zorder=11, label="end")
    return mappable


def _draw_side(ax, graph: SceneGraph, routes, pos, t, norm) -> None:
    from matplotlib import colors as mcolors  # lazy: matplotlib, only on this path
    from matplotlib.patches import Polygon  # lazy: matplotlib, only on this path

    lo, hi = np.asarray(graph.lower), np.asarray(graph.upper)
    ax.axhline(lo[2], color="0.3", lw=1.0)
    ax.axhline(hi[2], color="0.5", lw=0.8, ls=":")
    span_x = hi[0] - lo[0]
    for n in graph.furniture:
        if n.category == "floor":
            continue
        corners = _box_corners(n)
        width = np.ptp(corners[:, 0])
        wall = n.category == "wall"
        if wall and width > 0.5 * span_x:  # runs along x: it would hide the whole view
            continue
        side = _hull(corners[:, [0, 2]])
        if side is not None:
            ax.add_patch(
                Polygon(
                    side,
                    closed=True,
                    fc="0.45" if wall else "0.75",
                    ec="0.3",
                    lw=0.5,
                    alpha=0.35 if wall else 0.9,
                    zorder=3,
                )
            )
    for n in graph.objects:
        colour = n.colour if mcolors.is_color_like(n.colour) else "C1"
        ax.scatter(n.pos[0], n.pos[2], s=28, c=[colour], edgecolors="k", linewidths=0.6, zorder=6)
    for i, r in enumerate(routes):
        _draw_route(ax, i, r, 2, labelled=False)
    _draw_path(ax, pos[:, [0, 2]], t, norm)
    _frame(ax, lo, hi, 2, "side view (x-z)")


def plot_mission(graph: SceneGraph, result, path: str | os.PathLike, *, dpi: int = 100) -> Path:
    """Draw ``result`` (a MissionResult's ``to_json()`` dict) over ``graph`` to ``path``.

    The image format follows the suffix (PNG when there is none; a suffix
    matplotlib cannot write raises ValueError).  Raises ValueError for a result
    without ``path`` or ``routes`` (naming the key), a malformed path or route,
    or route cells that are not in ``graph``.  Returns ``path``.
    """
    result, t, pos, routes = _check(graph, result)
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"

    import matplotlib  # lazy: matplotlib, only on this path

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib, only on this path
    from matplotlib.colors import Normalize  # lazy: matplotlib, only on this path

    lo, hi = np.asarray(graph.lower), np.asarray(graph.upper)
    dy, dz = hi[1] - lo[1] + 0.2, hi[2] - lo[2] + 0.2
    fig, (top, side) = plt.subplots(
        2,
        1,
        figsize=(9, 1.6 + 7.4 * (dy + dz) / (hi[0] - lo[0])),
        height_ratios=(dy, dz),
        layout="constrained",
    )
    try:
        if fmt not in fig.canvas.get_supported_filetypes():
            raise ValueError(f"{path}: unknown image format {fmt!r}")
        t_hi = float(t.max()) if len(t) else 1.0
        t_lo = float(t.min()) if len(t) else 0.0
        norm = Normalize(t_lo, t_hi if t_hi > t_lo else t_lo + 1.0)
        mappable = _draw_top(top, graph, routes, pos, t, norm)
        _draw_side(side, graph, routes, pos, t, norm)
        if mappable is not None:
            fig.colorbar(mappable, ax=[top, side], label="t [s]", shrink=0.8, pad=0.01)
        handles, labels = top.get_legend_handles_labels()
        if handles:
            top.legend(handles, labels, loc="upper left", fontsize=7, framealpha=0.85)
        fig.suptitle(_title(result), fontsize=10)
        return write_with(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))
    finally:
        plt.close(fig)
