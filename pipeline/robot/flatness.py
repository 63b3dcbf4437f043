"""Differential flatness of the quadrotor base (Mellinger & Kumar, ICRA 2011).

The base's flat outputs are position p and yaw psi.  From the acceleration
``acc`` the mass-normalised thrust vector is ``t = acc + g e_z``; the body z
axis is ``t / |t|`` and the collective thrust is ``m |t|``.  Yaw fixes the rest
of the rotation.  We use the Z-Y-X construction (``x_b`` orthogonal to
``y_c = Rz(psi) e_y``) so that ``euler_zyx(R)`` returns exactly psi, the yaw
convention of :mod:`pipeline.robot.state`.  The body rates follow from jerk
and yaw rate by differentiating that construction exactly (Mellinger's
``r = psi_dot z_w . z_b`` is only exact for a Z-X-Y construction).

The value/gradient pairs at the end are what the MINCO feasibility penalties
(paper, J_feas in eq. (progress_minco_objective)) need for thrust, tilt and
tilt-rate limits; each has a finite-difference test.  All functions accept
batched inputs (..., 3) with matching batch shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.constants import GRAVITY
from pipeline.robot.linalg import cross

E3 = np.array([0.0, 0.0, 1.0])
_MIN_THRUST = 1e-6  # m/s^2; below this the attitude is undefined (free fall)


def _vec(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[-1:] != (3,):
        raise ValueError(f"{name} must have shape (..., 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    return a


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def thrust_vector(acc) -> np.ndarray:
    """Mass-normalised thrust vector t = acc + g e_z (m/s^2), world frame."""
    return _vec(acc, "acc") + GRAVITY * E3


def _unit_thrust(acc) -> tuple[np.ndarray, np.ndarray]:
    t = thrust_vector(acc)
    s = np.linalg.norm(t, axis=-1)
    if np.any(s < _MIN_THRUST):
        raise ValueError("acceleration is free fall (|acc + g e_z| ~ 0): attitude undefined")
    return t / s[..., None], s


def thrust_accel(acc) -> np.ndarray:
    """Collective thrust per unit mass |acc + g e_z| (m/s^2)."""
    return _unit_thrust(acc)[1]


def thrust_force(acc, mass: float) -> np.ndarray:
    """Collective thrust in newtons, ``mass * |acc + g e_z|``."""
    if not (np.isfinite(mass) and mass > 0):
        raise ValueError(f"mass must be positive and finite, got {mass}")
    return mass * thrust_accel(acc)


def body_z_axis(acc) -> np.ndarray:
    """Desired body z axis b3 = t / |t| (Mellinger 2011, eq. 6)."""
    return _unit_thrust(acc)[0]


def rotation_from_z_yaw(z_b, yaw) -> np.ndarray:
    """Rotation [x_b y_b z_b] with body z axis ``z_b`` and Z-Y-X yaw ``yaw``.

    Also used by the geometric controller with the commanded force direction
    (Lee 2010, b_3d).  ``z_b`` must be a unit vector not parallel to y_c.
    """
    z_b = _vec(z_b, "z_b")
    yaw = np.asarray(yaw, dtype=float)
    y_c = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)
    n = cross(y_c, z_b)
    x_b = n / np.linalg.norm(n, axis=-1, keepdims=True)
    y_b = cross(z_b, x_b)
    return np.stack([x_b, y_b, z_b], -1)


def flat_rotation(acc, yaw) -> np.ndarray:
    """Desired base rotation from flat acceleration and yaw."""
    return rotation_from_z_yaw(body_z_axis(acc), yaw)


def body_rates(acc, jerk, yaw, yaw_rate) -> np.ndarray:
    """Body angular velocity (p, q, r) of :func:`flat_rotation` along the flat trajectory.

    p, q from the rate of the body z axis (Mellinger 2011, eq. 7-8); r by
    differentiating the Z-Y-X yaw construction (exact, cf. Faessler 2018).
    """
    z_b, s = _unit_thrust(acc)
    j = _vec(jerk, "jerk")
    yaw = np.asarray(yaw, dtype=float)
    R = rotation_from_z_yaw(z_b, yaw)
    x_b, y_b = R[..., :, 0], R[..., :, 1]
    zdot = (j - z_b * _dot(z_b, j)[..., None]) / s[..., None]
    x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], -1)
    y_c = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)
    n_norm = np.linalg.norm(cross(y_c, z_b), axis=-1)
    ndot = cross(-np.asarray(yaw_rate, float)[..., None] * x_c, z_b) + cross(y_c, zdot)
    p = -_dot(y_b, zdot)
    q = _dot(x_b, zdot)
    r = _dot(y_b, ndot) / n_norm
    return np.stack([p, q, r], -1)


def cos_tilt(acc) -> np.ndarray:
    """cos of the tilt angle, b3 . e_z."""
    return body_z_axis(acc)[..., 2]


def tilt_angle(acc) -> np.ndarray:
    """Angle (rad) between the body z axis and the world vertical."""
    return np.arccos(np.clip(cos_tilt(acc), -1.0, 1.0))


@dataclass(frozen=True)
class FlatAttitude:
    """Attitude, thrust and body rates implied by a flat-output state."""

    rotation: np.ndarray  # (..., 3, 3)
    thrust_accel: np.ndarray  # (...,) m/s^2
    thrust: np.ndarray  # (...,) N
    omega: np.ndarray  # (..., 3) body rates
    tilt: np.ndarray  # (...,) rad


def flat_attitude(acc, jerk, yaw, yaw_rate, mass: float) -> FlatAttitude:
    """Everything of this module at once, for feed-forward in the controller."""
    s = thrust_accel(acc)
    return FlatAttitude(
        rotation=flat_rotation(acc, yaw),
        thrust_accel=s,
        thrust=thrust_force(acc, mass),
        omega=body_rates(acc, jerk, yaw, yaw_rate),
        tilt=tilt_angle(acc),
    )


# --- value / gradient pairs for penalty costs ---------------------------------


def thrust_accel_and_grad(acc) -> tuple[np.ndarray, np.ndarray]:
    """(|t|, d|t|/d acc = b3).  Multiply both by the mass for newtons."""
    z_b, s = _unit_thrust(acc)
    return s, z_b


def cos_tilt_and_grad(acc) -> tuple[np.ndarray, np.ndarray]:
    """(b3 . e_z, (I - b3 b3^T) e_z / |t|): the tilt-limit penalty's building block."""
    z_b, s = _unit_thrust(acc)
    c = z_b[..., 2]
    return c, (E3 - z_b * c[..., None]) / s[..., None]


def tilt_angle_and_grad(acc) -> tuple[np.ndarray, np.ndarray]:
    """(tilt, d tilt / d acc); the gradient is singular at zero tilt (raises there)."""
    c, dc = cos_tilt_and_grad(acc)
    sin_t = np.sqrt(np.clip(1.0 - c * c, 0.0, None))
    if np.any(sin_t < 1e-9):
        raise ValueError("tilt gradient is undefined at zero tilt; use cos_tilt_and_grad")
    return np.arccos(np.clip(c, -1.0, 1.0)), -dc / sin_t[..., None]


def tilt_rate_sq_and_grad(acc, jerk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p^2 + q^2 = |d b3/dt|^2, grad wrt acc, grad wrt jerk): the roll/pitch body-rate penalty.

    With w = (I - b3 b3^T) jerk / |t|:  d/d jerk = 2 w / |t| and
    d/d acc = -2 ((b3 . jerk) w + |t| |w|^2 b3) / |t|^2.
    """
    z_b, s = _unit_thrust(acc)
    j = _vec(jerk, "jerk")
    zj = _dot(z_b, j)
    w = (j - z_b * zj[..., None]) / s[..., None]
    w2 = _dot(w, w)
    g_acc = -2.0 * (zj[..., None] * w + (s * w2)[..., None] * z_b) / (s * s)[..., None]
    g_jerk = 2.0 * w / s[..., None]
    return w2, g_acc, g_jerk
