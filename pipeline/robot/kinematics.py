"""MuJoCo-free forward kinematics, Jacobians and composite CoM of the UAM arm.

Everything is computed from :class:`~pipeline.robot.params.UAMParams`, with the
frame conventions documented there (joints 1 and 2 about -y, joint 3 about the
link axis z).  Inputs may be batched: ``base_pos`` (..., 3), ``base_rot``
(..., 3, 3) and ``theta`` (..., 3) broadcast against each other, so a planner
can evaluate a whole sampled trajectory in one call.

Jacobians are with respect to the generalized velocity
``[v_world (3), omega_body (3), theta_dot (3)]``, the column order of MuJoCo's
free joint followed by the arm hinges; the *flat* variants are with respect to
the planner's flat outputs ``(p, yaw, theta)`` (paper, eq. for z(t) in
section V-C) for a base rotation ``R = Rz(yaw) R_tilt`` with ``R_tilt`` held.
``tests/robot/test_kinematics.py`` checks all of it against MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.robot.linalg import cross, rot_y_neg, rot_z
from pipeline.robot.params import UAMParams

# Inertial layout that model.py writes (and test_kinematics verifies):
WRIST_COM_DEPTH = 0.03  # wrist CoM below joint 3, along wrist -z
FINGER_COM_DEPTH = 0.07  # mean CoM of the two fingers below joint 3 (mount + inertial)
BODIES = ("base", "link1", "link2", "wrist")  # frame order of ArmFrames.stack
_JOINTS_MOVING = {"base": 0, "link1": 1, "link2": 2, "wrist": 3}  # joints upstream
_EY, _EZ = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])


def _check(x, tail: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[a.ndim - len(tail) :] != tail:
        want = ", ".join(map(str, tail))
        raise ValueError(f"{name} must have shape (..., {want}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _mv(R: np.ndarray, v) -> np.ndarray:
    return np.einsum("...ij,...j->...i", R, v)


@dataclass(frozen=True)
class ArmFrames:
    """World frames of the robot's bodies; arrays carry the batch shape first.

    ``pos[b]`` / ``rot[b]`` are the origins and orientations of the bodies in
    :data:`BODIES` order, stacked on axis -2 / -3; ``axes`` and ``anchors`` are
    the world axes and anchor points of the three arm joints.
    """

    pos: np.ndarray  # (..., 4, 3)
    rot: np.ndarray  # (..., 4, 3, 3)
    axes: np.ndarray  # (..., 3, 3) joint j axis in row j
    tcp: np.ndarray  # (..., 3)
    sphere_centers: np.ndarray  # (..., n, 3)
    sphere_radii: np.ndarray  # (n,)

    def body(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation) of ``name`` in {base, link1, link2, wrist}."""
        i = BODIES.index(name)
        return self.pos[..., i, :], self.rot[..., i, :, :]

    @property
    def anchors(self) -> np.ndarray:
        """(..., 3, 3): world anchor of joint j (= origin of its child body)."""
        return self.pos[..., 1:, :]


def _local_chain(params: UAMParams, theta: np.ndarray):
    """Body origins/rotations in the base frame: ((..., 4, 3), (..., 4, 3, 3))."""
    r1 = rot_y_neg(theta[..., 0])
    r2 = r1 @ rot_y_neg(theta[..., 1])
    r3 = r2 @ rot_z(theta[..., 2])
    p1 = np.broadcast_to(np.asarray(params.shoulder_pos, float), r1.shape[:-1])
    p2 = p1 + r1[..., :, 2] * -params.l1
    p3 = p2 + r2[..., :, 2] * -params.l2
    eye = np.broadcast_to(np.eye(3), r1.shape)
    return np.stack([np.zeros_like(p1), p1, p2, p3], -2), np.stack([eye, r1, r2, r3], -3)


def forward_kinematics(params: UAMParams, base_pos, base_rot, theta) -> ArmFrames:
    """World frames of base, link1, link2, wrist, the TCP and the collision spheres."""
    p = _check(base_pos, (3,), "base_pos")
    R = _check(base_rot, (3, 3), "base_rot")
    th = _check(theta, (3,), "theta")
    batch = np.broadcast_shapes(p.shape[:-1], R.shape[:-2], th.shape[:-1])
    p = np.broadcast_to(p, (*batch, 3))
    R = np.broadcast_to(R, (*batch, 3, 3))
    lpos, lrot = _local_chain(params, np.broadcast_to(th, (*batch, 3)))
    pos = p[..., None, :] + np.einsum("...ij,...bj->...bi", R, lpos)
    rot = R[..., None, :, :] @ lrot
    axes = np.stack([_mv(R, _EY), _mv(R, _EY), rot[..., 3, :, 2]], -2)
    tcp = pos[..., 3, :] - rot[..., 3, :, 2] * params.tcp_offset
    idx = np.array([BODIES.index(s.body) for s in params.collision_spheres], dtype=int)
    offs = np.array([s.offset for s in params.collision_spheres], dtype=float).reshape(-1, 3)
    centers = pos[..., idx, :] + np.einsum("...sij,sj->...si", rot[..., idx, :, :], offs)
    radii = np.array([s.radius for s in params.collision_spheres], dtype=float)
    return ArmFrames(pos, rot, axes, tcp, centers, radii)


def _point_jacobian(frames: ArmFrames, points: np.ndarray, n_joints: np.ndarray) -> np.ndarray:
    """(..., m, 3, 9) Jacobians of world points; joint j moves point i iff j < n_joints[i]."""
    base_pos, base_rot = frames.body("base")
    rel = points - base_pos[..., None, :]  # (..., m, 3)
    jac = np.zeros((*points.shape[:-1], 3, 9))
    jac[..., :, 0:3] = np.eye(3)
    # omega_body column i moves a point by (R e_i) x (x - p)
    for i in range(3):
        jac[..., :, 3 + i] = cross(base_rot[..., None, :, i], rel)
    jac[..., :, 6:9] = joint_columns(frames, points, n_joints)
    return jac


def joint_columns(frames: ArmFrames, points: np.ndarray, n_joints) -> np.ndarray:
    """(..., m, 3, 3) the theta_dot columns of the point Jacobians of :func:`_point_jacobian`."""
    m = points.shape[-2]
    cols = []
    for j in range(3):
        col = cross(frames.axes[..., None, j, :], points - frames.anchors[..., None, j, :])
        cols.append(col * (np.asarray(n_joints) > j).reshape(m, 1))
    return np.stack(cols, -1)


def sphere_joints(params: UAMParams) -> np.ndarray:
    """Per collision sphere, the number of arm joints upstream of its body."""
    return np.array([_JOINTS_MOVING[s.body] for s in params.collision_spheres], dtype=int)


def tcp_jacobian(params: UAMParams, base_pos, base_rot, theta) -> np.ndarray:
    """(..., 3, 9) Jacobian of the TCP position wrt [v_world, omega_body, theta_dot]."""
    f = forward_kinematics(params, base_pos, base_rot, theta)
    return _point_jacobian(f, f.tcp[..., None, :], np.array([3]))[..., 0, :, :]


def sphere_jacobians(params: UAMParams, base_pos, base_rot, theta) -> np.ndarray:
    """(..., n, 3, 9) Jacobians of the collision-sphere centres (same columns as TCP)."""
    f = forward_kinematics(params, base_pos, base_rot, theta)
    return _point_jacobian(f, f.sphere_centers, sphere_joints(params))


def to_flat_jacobian(jac: np.ndarray, points, base_pos) -> np.ndarray:
    """Convert (..., 3, 9) point Jacobians into (..., 3, 7) ones wrt (p, yaw, theta).

    For ``R = Rz(yaw) R_tilt`` with fixed tilt, d(point)/d(yaw) = e_z x (x - p);
    position and joint columns are unchanged.
    """
    jac = np.asarray(jac, dtype=float)
    rel = np.asarray(points, float) - np.asarray(base_pos, float)
    yaw_col = cross(np.array([0.0, 0.0, 1.0]), rel)
    return np.concatenate([jac[..., 0:3], yaw_col[..., :, None], jac[..., 6:9]], axis=-1)


def tcp_jacobian_flat(params: UAMParams, base_pos, base_rot, theta) -> np.ndarray:
    """(..., 3, 7) Jacobian of the TCP wrt the flat outputs (p, yaw, theta)."""
    f = forward_kinematics(params, base_pos, base_rot, theta)
    jac = _point_jacobian(f, f.tcp[..., None, :], np.array([3]))[..., 0, :, :]
    return to_flat_jacobian(jac, f.tcp, f.pos[..., 0, :])


def sphere_jacobians_flat(params: UAMParams, base_pos, base_rot, theta) -> np.ndarray:
    """(..., n, 3, 7) Jacobians of the sphere centres wrt (p, yaw, theta)."""
    f = forward_kinematics(params, base_pos, base_rot, theta)
    jac = _point_jacobian(f, f.sphere_centers, sphere_joints(params))
    return to_flat_jacobian(jac, f.sphere_centers, f.pos[..., None, 0, :])


def body_masses_coms(params: UAMParams, theta) -> tuple[np.ndarray, np.ndarray]:
    """Masses (5,) and base-frame CoMs (..., 5, 3) of base, link1, link2, wrist, fingers.

    The two fingers are lumped at their mean CoM, which does not depend on
    the (equal) finger opening because they slide symmetrically along +-y.
    """
    th = _check(theta, (3,), "theta")
    lpos, lrot = _local_chain(params, th)
    depth = np.array([0.0, params.l1 / 2, params.l2 / 2, WRIST_COM_DEPTH])
    coms = lpos - lrot[..., :, 2] * depth[:, None]
    fingers = lpos[..., 3, :] - lrot[..., 3, :, 2] * FINGER_COM_DEPTH
    coms = np.concatenate([coms, fingers[..., None, :]], axis=-2)
    coms[..., 0, :] = np.asarray(params.base_com, float)
    p = params
    masses = np.array([p.base_mass, p.link1_mass, p.link2_mass, p.wrist_mass, 2 * p.finger_mass])
    return masses, coms


def _with_payload(params: UAMParams, theta, payload_mass: float):
    if not (np.isfinite(payload_mass) and payload_mass >= 0):
        raise ValueError(f"payload_mass must be finite and >= 0, got {payload_mass}")
    masses, coms = body_masses_coms(params, theta)
    if payload_mass > 0:
        tcp = forward_kinematics(params, np.zeros(3), np.eye(3), theta).tcp
        masses = np.append(masses, payload_mass)
        coms = np.concatenate([coms, tcp[..., None, :]], axis=-2)
    return masses, coms


def composite_com(params: UAMParams, theta, payload_mass: float = 0.0) -> np.ndarray:
    """(..., 3) centre of mass of the whole UAM in the base frame (MuJoCo's subtree_com).

    ``payload_mass`` (kg) adds a point mass at the TCP (a grasped object).
    The controller uses this offset for its CoM feed-forward moment.
    """
    masses, coms = _with_payload(params, theta, payload_mass)
    return np.einsum("b,...bi->...i", masses, coms) / masses.sum()


def mass_properties(params: UAMParams, theta, payload_mass: float = 0.0):
    """(total mass, composite CoM (..., 3), inertia about it (..., 3, 3)), base frame.

    The inertia is the base's own plus the arm bodies (and payload) as point
    masses; the links' own inertias are about 1 % of the total, which is
    plenty for the controller's gain scaling (checked against MuJoCo in tests).
    """
    masses, coms = _with_payload(params, theta, payload_mass)
    com = np.einsum("b,...bi->...i", masses, coms) / masses.sum()
    r = coms - com[..., None, :]
    r2 = np.einsum("...bk,...bk,b->...", r, r, masses)
    inertia = np.diag(np.asarray(params.base_inertia, float)) + r2[..., None, None] * np.eye(3)
    inertia = inertia - np.einsum("b,...bi,...bj->...ij", masses, r, r)
    return float(masses.sum()), com, inertia


def composite_com_jacobian(params: UAMParams, theta) -> np.ndarray:
    """(..., 3, 3) derivative of :func:`composite_com` (no payload) wrt theta."""
    masses, coms = body_masses_coms(params, theta)
    f = forward_kinematics(params, np.zeros(3), np.eye(3), theta)
    n_joints = np.array([0, 1, 2, 3, 3])
    jac = _point_jacobian(f, coms, n_joints)[..., 6:9]  # (..., 5, 3, 3)
    return np.einsum("b,...bij->...ij", masses, jac) / masses.sum()
