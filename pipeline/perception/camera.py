"""The pinhole camera of MuJoCo's renderer: intrinsics, a camera's world pose, back-projection.

Numpy only (the model and data are read, never imported).  MuJoCo's conventions:

* ``fovy`` is the *vertical* field of view; pixels are square, so
  ``fx = fy = (height / 2) / tan(fovy / 2)``, and the principal point is the image centre
  ``(width / 2, height / 2)``;
* a camera looks along ``-z`` of its frame, ``+x`` to the right of the image and ``+y``
  up; ``data.cam_xmat`` holds that frame's axes as columns (after ``mj_camlight``);
* the depth image of ``mujoco.Renderer`` with depth rendering on is the metric distance
  along the camera's ``-z`` axis (the linearised z-buffer), not along each pixel's ray;
* row 0 of an image is its top (the renderer flips OpenGL's bottom-up rows) and a
  pixel's centre is at ``(column + 0.5, row + 0.5)``.

A pixel ``(u, v)`` with depth ``d`` is the camera-frame point
``d * ((u + 0.5 - cx) / fx, -(v + 0.5 - cy) / fy, -1)``; :func:`project` is the inverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PERSPECTIVE = 0  # mujoco.mjtProjection.mjPROJ_PERSPECTIVE (this module does not import MuJoCo)


@dataclass(frozen=True)
class Intrinsics:
    """A MuJoCo perspective camera rendered at ``width x height`` pixels."""

    width: int
    height: int
    fovy_deg: float = 45.0  # MuJoCo's default camera

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"Intrinsics: size must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.fovy_deg < 180.0:
            raise ValueError(f"Intrinsics: fovy_deg must be in (0, 180), got {self.fovy_deg}")

    @property
    def fy(self) -> float:
        """Focal length in pixels (vertical; fx is the same)."""
        return 0.5 * self.height / math.tan(math.radians(self.fovy_deg) / 2.0)

    @property
    def fx(self) -> float:
        return self.fy

    @property
    def cx(self) -> float:
        return 0.5 * self.width

    @property
    def cy(self) -> float:
        return 0.5 * self.height


def _camera_id(model, name: str) -> int:
    try:
        return int(model.camera(name).id)
    except KeyError:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"camera {name!r} not in model (cameras: {names})") from None


def intrinsics_of(model, name: str, width: int, height: int) -> Intrinsics:
    """The :class:`Intrinsics` of model camera ``name`` rendered at ``width x height``."""
    cam = _camera_id(model, name)
    if int(model.cam_projection[cam]) != PERSPECTIVE:
        raise ValueError(f"camera {name!r} is orthographic; only perspective cameras are modelled")
    if np.any(model.cam_sensorsize[cam] > 0):
        raise ValueError(
            f"camera {name!r} is set by sensor size and focal length; only fovy is modelled"
        )
    return Intrinsics(int(width), int(height), float(model.cam_fovy[cam]))


def camera_pose(model, data, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), rotation (3, 3)) of camera ``name`` in the world, from ``data``.

    The columns of the rotation are the camera's x (right), y (up) and z (backward) axes.
    MuJoCo places cameras in ``mj_camlight``, after ``mj_kinematics`` (both run in
    ``mj_forward``): ``mj_kinematics`` alone leaves ``data.cam_xpos`` stale.
    """
    cam = _camera_id(model, name)
    return data.cam_xpos[cam].copy(), data.cam_xmat[cam].reshape(3, 3).copy()


def _check_pose(pos, R) -> tuple[np.ndarray, np.ndarray]:
    pos, R = np.asarray(pos, dtype=float), np.asarray(R, dtype=float)
    if pos.shape != (3,) or R.shape != (3, 3):
        raise ValueError(f"camera pose must be pos (3,) and R (3, 3), got {pos.shape}, {R.shape}")
    return pos, R


def backproject(depth, mask, intr: Intrinsics, pos, R) -> np.ndarray:
    """World points (N, 3) of the ``mask``ed pixels of a depth image (H, W), row-major order.

    ``depth`` is metric depth along the camera's -z axis (every masked pixel must have a
    finite positive one: leave pixels without depth out of the mask); ``pos`` and ``R``
    are the camera's world pose (:func:`camera_pose`).
    """
    depth, mask = np.asarray(depth), np.asarray(mask)
    want = (intr.height, intr.width)
    if depth.shape != want or mask.shape != want:
        raise ValueError(
            f"backproject: depth image shape {depth.shape} and mask shape {mask.shape} "
            f"must both be the intrinsics' (height, width) {want}"
        )
    if mask.dtype != bool:
        raise ValueError(f"backproject: mask must be bool, got {mask.dtype}")
    pos, R = _check_pose(pos, R)
    v, u = np.nonzero(mask)
    d = depth[v, u].astype(float)
    bad = int(np.count_nonzero(~(d > 0) | ~np.isfinite(d)))
    if bad:
        raise ValueError(f"backproject: {bad} masked pixels have no finite positive depth")
    local = np.stack(
        [d * (u + 0.5 - intr.cx) / intr.fx, -d * (v + 0.5 - intr.cy) / intr.fy, -d], axis=1
    )
    return pos + local @ R.T


def project(points, intr: Intrinsics, pos, R) -> tuple[np.ndarray, np.ndarray]:
    """(pixel coordinates (N, 2) as (column, row), depth (N,)) of world points (N, 3).

    The inverse of :func:`backproject`: the pixel ``(u, v)`` holds the point whose
    coordinates are in ``[u, u + 1) x [v, v + 1)``; a point behind the camera has
    depth <= 0 (its pixel coordinates are then meaningless).
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"project: points must have shape (N, 3), got {p.shape}")
    pos, R = _check_pose(pos, R)
    local = (p - pos) @ R
    d = -local[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.cx + intr.fx * local[:, 0] / d
        v = intr.cy - intr.fy * local[:, 1] / d
    return np.stack([u, v], axis=1), d
