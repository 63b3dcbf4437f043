"""Signed distance to the static scene: oriented boxes and planes, with gradients.

The static environment of :mod:`pipeline.scene` is made of boxes (a pose
and half extents per prim), so the planner represents the scene the same
way, plus optional planes (``n . x >= offset`` is free space).  Distances
are positive outside, negative inside; gradients are unit vectors
(the outward normal of the nearest feature), exact wherever the distance
is differentiable (everywhere except the medial surfaces of boxes).  With the kernels
on (:mod:`.jitswitch`) the distances come from :mod:`._sdf_jit`, the numpy code here
being their reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.planning import jitswitch


def _vec3(v, what: str) -> np.ndarray:
    a = np.array(v, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be 3 finite numbers, got {v!r}")
    return a


def quat_to_matrix(quat_wxyz) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    q = np.array(quat_wxyz, dtype=float).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-12:
        raise ValueError(f"quaternion must be 4 finite numbers, not all zero, got {quat_wxyz!r}")
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True, eq=False)
class OrientedBox:
    """A box with world ``center``, ``rotation`` (box axes as columns), ``half_extents``."""

    center: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray
    name: str = "box"

    def __post_init__(self) -> None:
        c = _vec3(self.center, f"box {self.name!r} center")
        h = _vec3(self.half_extents, f"box {self.name!r} half_extents")
        r = np.array(self.rotation, dtype=float)
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise ValueError(f"box {self.name!r} rotation must be a finite 3x3 matrix")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ValueError(f"box {self.name!r} rotation is not a proper rotation matrix")
        if np.any(h <= 0):
            raise ValueError(f"box {self.name!r} half_extents must be positive, got {h}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "half_extents", h)

    @classmethod
    def from_pose(cls, center, quat_wxyz, half_extents, name: str = "box") -> OrientedBox:
        """From a position and (w, x, y, z) quaternion, as the scene's prims store them."""
        return cls(center, quat_to_matrix(quat_wxyz), half_extents, name)


@dataclass(frozen=True, eq=False)
class Plane:
    """The halfspace n . x >= offset is free; distance n . x - offset (unit n)."""

    normal: np.ndarray
    offset: float
    name: str = "plane"

    def __post_init__(self) -> None:
        n = _vec3(self.normal, f"plane {self.name!r} normal")
        norm = np.linalg.norm(n)
        if norm < 1e-12 or not np.isfinite(self.offset):
            raise ValueError(f"plane {self.name!r} needs a nonzero normal and a finite offset")
        object.__setattr__(self, "normal", n / norm)
        object.__setattr__(self, "offset", float(self.offset) / norm)


def _box_sdf(x: np.ndarray, centers, rots, halves):
    """(..., B) distances and (..., B, 3) gradients to B boxes."""
    q = np.einsum("bji,...bj->...bi", rots, x[..., None, :] - centers)  # local coordinates
    sgn = np.where(q >= 0.0, 1.0, -1.0)
    d = np.abs(q) - halves
    dp = np.maximum(d, 0.0)
    outside = np.sqrt(np.sum(dp * dp, -1))
    inside = np.minimum(np.max(d, -1), 0.0)
    k = np.argmax(d, -1)
    g_in = np.zeros_like(q)
    np.put_along_axis(g_in, k[..., None], 1.0, -1)
    g_out = dp / np.maximum(outside, 1e-300)[..., None]
    g_local = np.where((outside > 0.0)[..., None], g_out, g_in) * sgn
    return outside + inside, np.einsum("bij,...bj->...bi", rots, g_local)


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """The obstacles a plan must clear: oriented boxes, then planes (that order of columns)."""

    boxes: Sequence[OrientedBox] = ()
    planes: Sequence[Plane] = ()

    def __post_init__(self) -> None:
        boxes, planes = tuple(self.boxes), tuple(self.planes)
        for o in (*boxes, *planes):
            if not isinstance(o, OrientedBox | Plane):
                raise ValueError(
                    f"scene obstacles must be OrientedBox or Plane, got {type(o).__name__}"
                )
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "planes", planes)
        stack = lambda f, shape: np.array([f(b) for b in boxes]).reshape(shape)  # noqa: E731
        object.__setattr__(self, "_c", stack(lambda b: b.center, (-1, 3)))
        object.__setattr__(self, "_r", stack(lambda b: b.rotation, (-1, 3, 3)))
        object.__setattr__(self, "_h", stack(lambda b: b.half_extents, (-1, 3)))
        object.__setattr__(self, "_n", np.array([p.normal for p in planes]).reshape(-1, 3))
        object.__setattr__(self, "_o", np.array([p.offset for p in planes]).reshape(-1))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in (*self.boxes, *self.planes))

    @property
    def n_obstacles(self) -> int:
        return len(self.boxes) + len(self.planes)

    def _points(self, points) -> np.ndarray:
        x = np.asarray(points, dtype=float)
        if x.shape[-1:] != (3,) or not np.all(np.isfinite(x)):
            raise ValueError(f"points must be finite with shape (..., 3), got {x.shape}")
        return x

    def signed_distance_and_grad(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Distances (..., n_obstacles) of ``points`` (..., 3), gradients (..., n_obstacles, 3)."""
        x = self._points(points)
        k = jitswitch.sdf()
        if k is not None:
            flat = np.ascontiguousarray(x.reshape(-1, 3))
            d = np.empty((flat.shape[0], self.n_obstacles))
            g = np.empty((*d.shape, 3))
            k.signed_distance(flat, self._c, self._r, self._h, self._n, self._o, d, g)
            return d.reshape(*x.shape[:-1], -1), g.reshape(*x.shape[:-1], -1, 3)
        d_box, g_box = _box_sdf(x, self._c, self._r, self._h)
        d_pl = x @ self._n.T - self._o
        g_pl = np.broadcast_to(self._n, (*x.shape[:-1], *self._n.shape))
        return np.concatenate([d_box, d_pl], -1), np.concatenate([g_box, g_pl], -2)

    def signed_distance(self, points) -> np.ndarray:
        """(..., n_obstacles) signed distances."""
        k = jitswitch.sdf()
        if k is None:
            return self.signed_distance_and_grad(points)[0]
        x = self._points(points)
        flat = np.ascontiguousarray(x.reshape(-1, 3))
        d = np.empty((flat.shape[0], self.n_obstacles))
        k.distances(flat, self._c, self._r, self._h, self._n, self._o, d)
        return d.reshape(*x.shape[:-1], -1)

    def kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """(box centres, rotations, half extents, plane normals, offsets) for :mod:`._sdf_jit`."""
        return self._c, self._r, self._h, self._n, self._o
