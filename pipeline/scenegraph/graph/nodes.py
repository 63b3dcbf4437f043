"""Scene Graph nodes and their geometry: viewers, oriented boxes, objects and furniture.

Part of the Scene Graph model of the paper's Sec. VI-A (see
:mod:`pipeline.scenegraph.graph.model`, which re-exports these records): a
:class:`Node` is an object instance or a piece of furniture (a static prim)
with its category, colour, pose, oriented and axis-aligned bounding box,
area and support; :class:`Viewer` is the frame left/right are judged in;
:class:`RelationSettings` the thresholds of the geometric relations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.planning.sdf import quat_to_matrix

NODE_KINDS = ("object", "furniture")
GRIPPER = "gripper"  # the support of a held object

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def finite_vec(values, n: int, what: str) -> tuple[float, ...]:
    """``values`` as a tuple of ``n`` finite floats, or ValueError naming ``what``."""
    out = tuple(float(v) for v in values)
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} must be {n} finite numbers, got {values!r}")
    return out


@dataclass(frozen=True)
class RelationSettings:
    """Thresholds of the geometric relations (m); see :mod:`pipeline.scenegraph.graph.relations`."""

    contact_tol: float = 0.01  # |bottom - top| for "on", slack for "in"/"above"
    near: float = 0.5  # horizontal distance for "near"
    lateral_margin: float = 0.05  # lateral separation for "left_of"/"right_of"

    def __post_init__(self) -> None:
        for name in ("contact_tol", "near", "lateral_margin"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"RelationSettings.{name} must be a finite number >= 0")


@dataclass(frozen=True)
class Viewer:
    """A viewing frame for left/right: x forward (heading ``yaw``), y left, at ``pos``."""

    pos: Vec3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos", finite_vec(self.pos, 3, "Viewer.pos"))
        object.__setattr__(self, "yaw", finite_vec([self.yaw], 1, "Viewer.yaw")[0])

    def lateral(self, point) -> float:
        """The point's coordinate along the viewer's left (y) axis."""
        dx, dy = float(point[0]) - self.pos[0], float(point[1]) - self.pos[1]
        return -math.sin(self.yaw) * dx + math.cos(self.yaw) * dy


WORLD = Viewer()  # the world frame: looking along +x, +y is left


@dataclass(frozen=True)
class Box:
    """An oriented bounding box: centre, (w, x, y, z) orientation, half extents."""

    centre: Vec3
    quat: Quat
    half: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", finite_vec(self.centre, 3, "Box.centre"))
        object.__setattr__(self, "quat", finite_vec(self.quat, 4, "Box.quat"))
        object.__setattr__(self, "half", finite_vec(self.half, 3, "Box.half"))
        if min(self.half) <= 0:
            raise ValueError(f"Box.half must be positive, got {self.half}")
        if abs(math.sqrt(sum(q * q for q in self.quat)) - 1.0) > 1e-6:
            raise ValueError(f"Box.quat must be a unit quaternion, got {self.quat}")

    def rotation(self) -> np.ndarray:
        return quat_to_matrix(self.quat)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        half = np.abs(self.rotation()) @ np.asarray(self.half)
        c = np.asarray(self.centre)
        return c - half, c + half

    def local(self, point) -> np.ndarray:
        """A world point in the box's frame."""
        return self.rotation().T @ (np.asarray(point, float) - np.asarray(self.centre))


@dataclass(frozen=True)
class Node:
    """An object instance (``kind="object"``) or a static prim (``kind="furniture"``).

    ``support`` is the id of the node an object rests on or sits in (from the
    geometry), ``"gripper"`` when held, None for furniture or when nothing
    supports it.  ``area`` is None for prims spanning several areas (walls).
    ``unseen`` marks an object that an online update (:mod:`.update`) expected to
    see and did not.
    """

    id: str
    kind: str
    category: str  # an asset category, or a static kind (table, shelf, wall, ...)
    colour: str
    area: str | None
    support: str | None
    pos: Vec3  # the layout pose
    quat: Quat
    box: Box  # oriented bounding box
    lower: Vec3  # axis-aligned bounding box
    upper: Vec3
    held: bool = False
    dims: tuple[tuple[str, float], ...] = ()
    unseen: bool = False  # expected in view at the last observation and not seen there

    def __post_init__(self) -> None:
        if not self.id or not isinstance(self.id, str):
            raise ValueError(f"Node.id must be a non-empty string, got {self.id!r}")
        if self.kind not in NODE_KINDS:
            raise ValueError(f"node {self.id!r}: kind {self.kind!r} not in {NODE_KINDS}")
        object.__setattr__(self, "pos", finite_vec(self.pos, 3, f"node {self.id!r} pos"))
        object.__setattr__(self, "quat", finite_vec(self.quat, 4, f"node {self.id!r} quat"))
        object.__setattr__(self, "lower", finite_vec(self.lower, 3, f"node {self.id!r} lower"))
        object.__setattr__(self, "upper", finite_vec(self.upper, 3, f"node {self.id!r} upper"))
        object.__setattr__(self, "dims", tuple((str(k), float(v)) for k, v in self.dims))
        if any(lo > hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"node {self.id!r}: lower {self.lower} > upper {self.upper}")
        if self.held and self.support != GRIPPER:
            raise ValueError(f"node {self.id!r}: a held object's support must be {GRIPPER!r}")

    @property
    def centre(self) -> np.ndarray:
        return np.asarray(self.box.centre)

    @property
    def bottom(self) -> float:
        return self.lower[2]

    @property
    def top(self) -> float:
        return self.upper[2]

    def attributes(self) -> dict[str, object]:
        """What a query may match on: colour, area, held, support, kind."""
        return {
            "colour": self.colour,
            "area": self.area,
            "held": self.held,
            "support": self.support,
            "kind": self.kind,
        }

    def describe(self) -> str:
        """A short human description, e.g. ``bottle_1 (red bottle on table_a in site_a)``."""
        where = " held" if self.held else (f" on {self.support}" if self.support else "")
        area = f" in {self.area}" if self.area else ""
        return f"{self.id} ({self.colour} {self.category}{where}{area})"
