"""Whole-body clearance: the UAM's collision spheres against the scene, with gradients.

A sphere centre is ``c = p + R(acc, psi) l(theta)``: ``p`` the base
position, ``R`` the flat attitude of :func:`pipeline.robot.flatness.flat_rotation`
(the controller's desired attitude, so the tilt of the base while it
accelerates moves the arm spheres too) and ``l(theta)`` the sphere centre
in the base frame from :mod:`pipeline.robot.kinematics`.  The penalty
prices ``margin + radius - sdf(c)`` for every sphere and obstacle, and
its gradient flows to position, acceleration, yaw and joint angles,
which :mod:`.sampling` maps to MINCO coefficients and durations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.constants import GRAVITY
from pipeline.planning.bounds import ClearanceBounds
from pipeline.planning.penalties import DEFAULT_FN, SampledPenalty, SmoothL1, check_weight
from pipeline.planning.sdf import SceneGeometry
from pipeline.robot import flatness
from pipeline.robot.kinematics import forward_kinematics, joint_columns, sphere_joints
from pipeline.robot.linalg import cross
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams


def _dot(a, b):
    return np.sum(a * b, -1, keepdims=True)


def flat_rotation_vjp(acc, yaw, grad_rot) -> tuple[np.ndarray, np.ndarray]:
    """Vector-Jacobian product of R = flat_rotation(acc, yaw): (dC/dacc (..., 3), dC/dyaw (...,)).

    ``grad_rot`` (..., 3, 3) is dC/dR.  Reverse mode through z = t/|t|,
    n = y_c x z, x = n/|n|, y = z x x (the Z-Y-X construction of flatness.py).
    """
    t = np.asarray(acc, float) + GRAVITY * flatness.E3
    s = np.linalg.norm(t, axis=-1, keepdims=True)
    z = t / s
    yaw = np.asarray(yaw, float)
    c, sn = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
    zero = np.zeros_like(c)
    x_c, y_c = np.concatenate([c, sn, zero], -1), np.concatenate([-sn, c, zero], -1)
    n = cross(y_c, z)
    nn = np.linalg.norm(n, axis=-1, keepdims=True)
    x = n / nn
    gx, gy, gz = grad_rot[..., :, 0], grad_rot[..., :, 1], grad_rot[..., :, 2]
    gx = gx + cross(gy, z)
    gz = gz + cross(x, gy)
    gn = (gx - x * _dot(x, gx)) / nn
    gz = gz + cross(gn, y_c)
    g_yaw = -_dot(x_c, cross(z, gn))[..., 0]
    return (gz - z * _dot(z, gz)) / s, g_yaw


def local_spheres(params: UAMParams, theta) -> tuple[np.ndarray, np.ndarray]:
    """Sphere centres in the base frame (..., S, 3) and their joint Jacobians (..., S, 3, 3)."""
    f = forward_kinematics(params, np.zeros(3), np.eye(3), np.asarray(theta, dtype=float))
    return f.sphere_centers, joint_columns(f, f.sphere_centers, sphere_joints(params))


def sphere_centers(params: UAMParams, pos, acc, yaw, theta) -> np.ndarray:
    """(..., S, 3) world sphere centres for flat outputs (p, acc, yaw, theta)."""
    rot = flatness.flat_rotation(acc, yaw)
    local, _ = local_spheres(params, theta)
    return np.asarray(pos, float)[..., None, :] + np.einsum("...ik,...sk->...si", rot, local)


def clearances(scene: SceneGeometry, params: UAMParams, pos, acc, yaw, theta) -> np.ndarray:
    """(..., S, n_obstacles): surface distance of every sphere to every obstacle."""
    centres = sphere_centers(params, pos, acc, yaw, theta)
    radii = np.array([sp.radius for sp in params.collision_spheres])
    return scene.signed_distance(centres) - radii[:, None]


@dataclass(frozen=True, eq=False)
class CollisionPenalty(SampledPenalty):
    """Clearance of the UAM's spheres from ``scene`` below ``clearance.margin`` is penalised.

    ``yaw`` and ``arm`` name trajectories or hold constants (a yaw angle,
    three joint angles); ``spheres`` selects a subset of
    ``params.collision_spheres`` (e.g. without the gripper while it grasps).
    """

    scene: SceneGeometry
    params: UAMParams = DEFAULT_PARAMS
    clearance: ClearanceBounds = field(default_factory=ClearanceBounds)
    base: str = "base"
    yaw: str | float = "yaw"
    arm: str | tuple[float, float, float] = "arm"
    spheres: tuple[int, ...] | None = None
    weight: float = 1.0
    fn: SmoothL1 = DEFAULT_FN

    def __post_init__(self) -> None:
        check_weight(self)
        n_s = len(self.params.collision_spheres)
        idx = tuple(range(n_s)) if self.spheres is None else tuple(int(i) for i in self.spheres)
        if not idx or any(not 0 <= i < n_s for i in idx):
            raise ValueError(f"spheres must index the {n_s} collision spheres, got {self.spheres}")
        if not isinstance(self.yaw, str) and not math.isfinite(self.yaw):
            raise ValueError(f"constant yaw must be finite, got {self.yaw}")
        if not isinstance(self.arm, str):
            th = np.asarray(self.arm, float)
            if th.shape != (3,) or not np.all(np.isfinite(th)):
                raise ValueError(f"constant arm pose must be 3 finite angles, got {self.arm}")
        radii = np.array([self.params.collision_spheres[i].radius for i in idx])
        object.__setattr__(self, "_idx", np.array(idx))
        object.__setattr__(self, "_thresh", radii[:, None] + self.clearance.margin)

    def orders(self) -> dict[str, int]:
        out = {self.base: 2}
        out.update({n: 0 for n in (self.yaw, self.arm) if isinstance(n, str)})
        return out

    def _yaw_theta(self, samples, shape):
        yaw = (
            samples[self.yaw][0][..., 0] if isinstance(self.yaw, str) else np.full(shape, self.yaw)
        )
        arm = samples[self.arm][0] if isinstance(self.arm, str) else np.asarray(self.arm, float)
        return yaw, arm

    def _centres(self, samples):
        base = samples[self.base]
        pos, acc = base[0], base[2]
        yaw, theta = self._yaw_theta(samples, pos.shape[:-1])
        rot = flatness.flat_rotation(acc, yaw)  # (N, K+1, 3, 3)
        local, jac = local_spheres(self.params, theta)
        local, jac = local[..., self._idx, :], jac[..., self._idx, :, :]
        centres = pos[..., None, :] + np.einsum("...ik,...sk->...si", rot, local)
        return acc, yaw, rot, local, jac, centres

    def violation(self, samples) -> float:
        """Required margin minus the smallest sphere clearance at the samples."""
        dist = self.scene.signed_distance(self._centres(samples)[-1])
        return float(np.max(self._thresh - dist))

    def evaluate(self, samples):
        acc, yaw, rot, local, jac, centres = self._centres(samples)
        dist, grad = self.scene.signed_distance_and_grad(centres)  # (..., S, O), (..., S, O, 3)
        f, df = self.fn(self._thresh - dist)
        g_c = -np.einsum("...so,...soi->...si", df, grad)  # dC/d centre
        g_acc, g_yaw = flat_rotation_vjp(acc, yaw, np.einsum("...si,...sk->...ik", g_c, local))
        out = {self.base: {0: g_c.sum(-2), 2: g_acc}}
        if isinstance(self.yaw, str):
            out[self.yaw] = {0: g_yaw[..., None]}
        if isinstance(self.arm, str):
            g_world = np.einsum("...si,...ik->...sk", g_c, rot)  # R^T g per sphere
            out[self.arm] = {0: np.einsum("...sk,...skj->...j", g_world, jac)}
        return np.sum(f, (-1, -2)), out
