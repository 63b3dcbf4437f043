"""Versioned JSON form of a :class:`~pipeline.scenegraph.graph.model.SceneGraph`.

The runtime bundle ships scene graphs as JSON (``scene_graphs/*.json``), so
the format is plain, versioned and checked on load: ``format`` must be
``uam-scene-graph`` and ``version`` exactly
:data:`~pipeline.scenegraph.graph.model.SCHEMA_VERSION`; every missing field,
wrong type or inconsistent reference raises :class:`SceneGraphFormatError`
naming the field (``cells[3].b``, ``nodes[bottle_0].support``).  Floats are
written with Python's shortest round-trip repr, so ``from_json(to_json(g))
== g`` exactly.  ``save`` writes atomically (temporary file, then rename).
No pickle anywhere.  An updated graph (:mod:`.update`) adds ``revision`` and
``changes`` (each with its time) and ``unseen`` on the nodes it marked; a graph as
built writes none of them, so its bytes are those of the format before updates.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from pipeline.infra.atomic import write_text
from pipeline.scenegraph.graph.model import (
    FORMAT,
    SCHEMA_VERSION,
    Area,
    Box,
    Cell,
    GraphChange,
    Node,
    Portal,
    Relation,
    RelationSettings,
    SceneGraph,
    Viewer,
)


class SceneGraphFormatError(ValueError):
    """A scene graph file or mapping that does not follow the format; names the field."""


def graph_to_json(g: SceneGraph) -> dict:
    """The graph as a JSON-ready mapping (lists, numbers, strings, booleans, None)."""
    return {
        "format": FORMAT,
        "version": g.version,
        "seed": g.seed,
        "task": g.task,
        "clearance": g.clearance,
        "coverage": g.coverage,
        "bounds": {"lower": list(g.lower), "upper": list(g.upper)},
        "start": {"pos": list(g.start.pos), "yaw": g.start.yaw},
        "settings": {
            "contact_tol": g.settings.contact_tol,
            "near": g.settings.near,
            "lateral_margin": g.settings.lateral_margin,
        },
        "areas": [
            {
                "name": a.name,
                "kind": a.kind,
                "lower": list(a.lower),
                "upper": list(a.upper),
                "cells": list(a.cells),
                "nodes": list(a.nodes),
            }
            for a in g.areas
        ],
        "cells": [
            {
                "id": c.id,
                "area": c.area,
                "A": [list(r) for r in c.A],
                "b": list(c.b),
                "vertices": [list(v) for v in c.vertices],
                "centre": list(c.centre),
                "radius": c.radius,
                "volume": c.volume,
            }
            for c in g.cells
        ],
        "portals": [
            {"a": p.a, "b": p.b, "kind": p.kind, "point": list(p.point), "measure": p.measure}
            for p in g.portals
        ],
        "nodes": [_node_json(n) for n in g.nodes],
        "relations": [[r.name, r.subject, r.target] for r in g.relations],
    } | _updates_json(g)


def _updates_json(g: SceneGraph) -> dict:
    """The online updates' revision and changes; none for a graph as built (its bytes stay)."""
    if not g.revision:
        return {}
    return {"revision": g.revision, "changes": [change_json(c) for c in g.changes]}


def change_json(c: GraphChange) -> dict:
    """One online update's change as JSON (a mission record lists them too)."""
    return dataclasses.asdict(c) | {"centre": list(c.centre)}  # keys in field order


def _node_json(n: Node) -> dict:
    return {
        "id": n.id,
        "kind": n.kind,
        "category": n.category,
        "colour": n.colour,
        "area": n.area,
        "support": n.support,
        "held": n.held,
        "pose": {"pos": list(n.pos), "quat": list(n.quat)},
        "obb": {"centre": list(n.box.centre), "quat": list(n.box.quat), "half": list(n.box.half)},
        "aabb": {"lower": list(n.lower), "upper": list(n.upper)},
        "dims": dict(n.dims),
    } | ({"unseen": True} if n.unseen else {})  # written once set: a built graph keeps its bytes


class _Reader:
    """Typed access to a mapping that names the field on every failure."""

    def __init__(self, data, where: str) -> None:
        if not isinstance(data, dict):
            raise SceneGraphFormatError(f"{where}: expected an object, got {type(data).__name__}")
        self.data, self.where = data, where

    def _get(self, key: str):
        if key not in self.data:
            raise SceneGraphFormatError(f"{self.where}.{key}: missing field")
        return self.data[key]

    def _fail(self, key: str, what: str, value) -> SceneGraphFormatError:
        got = f"{type(value).__name__} {value!r}"[:80]
        return SceneGraphFormatError(f"{self.where}.{key}: expected {what}, got {got}")

    def str(self, key: str, optional: bool = False):
        v = self._get(key)
        if (v is None and optional) or isinstance(v, str):
            return v
        raise self._fail(key, "a string" + (" or null" if optional else ""), v)

    def int(self, key: str) -> int:
        v = self._get(key)
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        raise self._fail(key, "an integer", v)

    def num(self, key: str) -> float:
        v = self._get(key)
        if isinstance(v, int | float) and not isinstance(v, bool):
            return float(v)
        raise self._fail(key, "a number", v)

    def bool(self, key: str) -> bool:
        v = self._get(key)
        if isinstance(v, bool):
            return v
        raise self._fail(key, "true or false", v)

    def vec(self, key: str, n: int) -> tuple[float, ...]:
        v = self._get(key)
        if isinstance(v, list) and len(v) == n and all(_is_num(x) for x in v):
            return tuple(float(x) for x in v)
        raise self._fail(key, f"a list of {n} numbers", v)

    def nums(self, key: str) -> tuple[float, ...]:
        v = self.list(key)
        if all(_is_num(x) for x in v):
            return tuple(float(x) for x in v)
        raise self._fail(key, "a list of numbers", v)

    def vecs(self, key: str, n: int) -> tuple[tuple[float, ...], ...]:
        v = self.list(key)
        if all(isinstance(r, list) and len(r) == n and all(_is_num(x) for x in r) for r in v):
            return tuple(tuple(float(x) for x in r) for r in v)
        raise self._fail(key, f"a list of {n}-number lists", v)

    def list(self, key: str) -> list:
        v = self._get(key)
        if isinstance(v, list):
            return v
        raise self._fail(key, "a list", v)

    def obj(self, key: str) -> _Reader:
        return _Reader(self._get(key), f"{self.where}.{key}")


def _is_num(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _build(where: str, make):
    """Run a record constructor, turning its ValueError into a format error naming ``where``."""
    try:
        return make()
    except SceneGraphFormatError:
        raise
    except (ValueError, TypeError) as exc:
        raise SceneGraphFormatError(f"{where}: {exc}") from exc


def graph_from_json(data) -> SceneGraph:
    """The graph of a mapping written by :func:`graph_to_json` (checked field by field)."""
    r = _Reader(data, "scene graph")
    if r.str("format") != FORMAT:
        raise SceneGraphFormatError(
            f"scene graph.format: expected {FORMAT!r}, got {data['format']!r}"
        )
    version = r.int("version")
    if version != SCHEMA_VERSION:
        raise SceneGraphFormatError(
            f"scene graph.version: {version} is not the supported version {SCHEMA_VERSION} "
            "(rebuild the graph with this code)"
        )
    bounds, start, st = r.obj("bounds"), r.obj("start"), r.obj("settings")
    settings = _build(
        "scene graph.settings",
        lambda: RelationSettings(st.num("contact_tol"), st.num("near"), st.num("lateral_margin")),
    )
    fields = {
        "seed": r.int("seed"),
        "task": r.str("task"),
        "clearance": r.num("clearance"),
        "coverage": r.num("coverage"),
        "lower": bounds.vec("lower", 3),
        "upper": bounds.vec("upper", 3),
        "start": _build("scene graph.start", lambda: Viewer(start.vec("pos", 3), start.num("yaw"))),
        "areas": tuple(_area(_Reader(a, f"areas[{i}]")) for i, a in enumerate(r.list("areas"))),
        "cells": tuple(_cell(_Reader(c, f"cells[{i}]")) for i, c in enumerate(r.list("cells"))),
        "portals": tuple(
            _portal(_Reader(p, f"portals[{i}]")) for i, p in enumerate(r.list("portals"))
        ),
        "nodes": tuple(_node(n, i) for i, n in enumerate(r.list("nodes"))),
        "relations": tuple(_relation(e, i) for i, e in enumerate(r.list("relations"))),
        "settings": settings,
        "version": version,
    }
    if "revision" in r.data:
        fields["revision"] = r.int("revision")
        fields["changes"] = tuple(
            _change(_Reader(c, f"changes[{i}]")) for i, c in enumerate(r.list("changes"))
        )
    return _build("scene graph", lambda: SceneGraph(**fields))


def _change(r: _Reader) -> GraphChange:
    values = (r.int("revision"), r.num("t"), r.str("node"), r.str("change"), r.vec("centre", 3))
    return _build(r.where, lambda: GraphChange(*values))


def _area(r: _Reader) -> Area:
    cells, nodes = r.list("cells"), r.list("nodes")
    if not all(isinstance(c, int) and not isinstance(c, bool) for c in cells):
        raise r._fail("cells", "a list of cell ids", cells)
    if not all(isinstance(n, str) for n in nodes):
        raise r._fail("nodes", "a list of node ids", nodes)
    name, kind = r.str("name"), r.str("kind")
    lower, upper = r.vec("lower", 3), r.vec("upper", 3)
    return _build(r.where, lambda: Area(name, kind, lower, upper, tuple(cells), tuple(nodes)))


def _cell(r: _Reader) -> Cell:
    values = dict(
        id=r.int("id"),
        area=r.str("area", optional=True),
        A=r.vecs("A", 3),
        b=r.nums("b"),
        vertices=r.vecs("vertices", 3),
        centre=r.vec("centre", 3),
        radius=r.num("radius"),
        volume=r.num("volume"),
    )
    return _build(r.where, lambda: Cell(**values))


def _portal(r: _Reader) -> Portal:
    values = (r.int("a"), r.int("b"), r.str("kind"), r.vec("point", 3), r.num("measure"))
    return _build(r.where, lambda: Portal(*values))


def _node(data, i: int) -> Node:
    label = data.get("id") if isinstance(data, dict) and isinstance(data.get("id"), str) else i
    r = _Reader(data, f"nodes[{label}]")
    pose, obb, aabb = r.obj("pose"), r.obj("obb"), r.obj("aabb")
    dims = r.obj("dims")
    if not all(_is_num(v) for v in dims.data.values()):
        raise r._fail("dims", "an object of numbers", dims.data)
    box = _build(
        f"{r.where}.obb", lambda: Box(obb.vec("centre", 3), obb.vec("quat", 4), obb.vec("half", 3))
    )
    values = dict(
        id=r.str("id"),
        kind=r.str("kind"),
        category=r.str("category"),
        colour=r.str("colour"),
        area=r.str("area", optional=True),
        support=r.str("support", optional=True),
        pos=pose.vec("pos", 3),
        quat=pose.vec("quat", 4),
        box=box,
        lower=aabb.vec("lower", 3),
        upper=aabb.vec("upper", 3),
        held=r.bool("held"),
        dims=tuple(sorted((k, float(v)) for k, v in dims.data.items())),
        unseen=r.bool("unseen") if "unseen" in r.data else False,
    )
    return _build(r.where, lambda: Node(**values))


def _relation(entry, i: int) -> Relation:
    if not (isinstance(entry, list) and len(entry) == 3 and all(isinstance(x, str) for x in entry)):
        raise SceneGraphFormatError(
            f"relations[{i}]: expected [name, subject, target] strings, got {entry!r}"[:160]
        )
    return _build(f"relations[{i}]", lambda: Relation(*entry))


def save(graph: SceneGraph, path: str | os.PathLike) -> Path:
    """Write ``graph`` as indented JSON to ``path`` atomically; returns the path."""
    return write_text(path, json.dumps(graph_to_json(graph), indent=1) + "\n")


def load(path: str | os.PathLike) -> SceneGraph:
    """Read a graph written by :func:`save`; errors name the file and the field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneGraphFormatError(f"{path}: no such scene graph file") from None
    except json.JSONDecodeError as exc:
        raise SceneGraphFormatError(f"{path}: not valid JSON ({exc})") from exc
    try:
        return graph_from_json(data)
    except SceneGraphFormatError as exc:
        raise SceneGraphFormatError(f"{path}: {exc}") from exc
