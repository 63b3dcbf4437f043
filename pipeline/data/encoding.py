"""The 8-D state and action encoding of the paper (Sec. IV), in pure numpy.

* Proprioception z_t = [theta_1..3, v^B, roll, pitch]: v^B = R_z(psi)^T v is the
  world velocity in the yaw-aligned body frame B, Euler angles Z-Y-X as in
  :mod:`pipeline.robot.state`.
* A chunk a_{t,k} in the trained form (``constants.ACTION_NAMES``):
  [theta*_k - theta_t, g_k, dp^B = R_z(psi_t)^T (p_k - p_t), dpsi = wrap(psi_k - psi_t)],
  all ten entries relative to the one anchor [p_t, psi_t] measured at t.
* The per-frame world targets it is made from (``constants.WORLD_ACTION_NAMES``):
  [theta*_1..3, g, p_x, p_y, p_z, psi].

:func:`encode_chunk` must give bit-identical results at dataset build time and on
float32 tensors read back from a stock LeRobotDataset, so it converts every input to
float64, computes elementwise in one fixed order (no BLAS, whose summation order and
FMA use depend on shapes) and takes the anchor's cos/sin per element with
:mod:`math` (numpy's SIMD transcendental loops may depend on length and strides).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline import constants as C


def _array(x, name: str, trailing: tuple[int, ...]) -> np.ndarray:
    """``x`` as a finite float64 array whose shape ends in ``trailing``, else ValueError."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not convertible to a float array ({exc})") from exc
    if a.ndim < len(trailing) or a.shape[a.ndim - len(trailing) :] != trailing:
        want = "(..., " + ", ".join(map(str, trailing)) + ")"
        raise ValueError(f"{name}: shape {a.shape}, expected {want}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi), the same formula as ``pipeline.robot.state.wrap_angle``."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def _rpy(base_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) of (..., 4) wxyz quaternions."""
    norm = np.sqrt(np.sum(base_quat * base_quat, axis=-1, keepdims=True))
    if np.any(norm == 0.0):
        raise ValueError("base_quat: zero quaternion")
    w, x, y, z = np.moveaxis(base_quat / norm, -1, 0)
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    pitch = np.arcsin(np.clip(-r20, -1.0, 1.0))
    return np.arctan2(r21, r22), pitch, np.arctan2(r10, r00)


def yaw_of(base_quat) -> np.ndarray:
    """ZYX yaw psi of (..., 4) wxyz quaternions, wrapped to [-pi, pi): the anchor's heading."""
    return wrap_angle(_rpy(_array(base_quat, "base_quat", (4,)))[2])


def proprio(base_quat, base_vel, theta) -> np.ndarray:
    """z_t = [theta_1..3, v^B, roll, pitch] (Sec. IV), vectorised over leading axes.

    Agrees with ``WholeBodyState.proprio()``; v^B is the world velocity seen from the
    yaw-aligned body frame, so the policy's input is invariant to the base heading.
    """
    q = _array(base_quat, "base_quat", (4,))
    v = _array(base_vel, "base_vel", (3,))
    th = _array(theta, "theta", (3,))
    roll, pitch, yaw = _rpy(q)
    c, s = np.cos(yaw), np.sin(yaw)
    vb = np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], -1)
    lead = np.broadcast_shapes(th.shape[:-1], vb.shape[:-1])
    parts = [th, vb, roll[..., None], pitch[..., None]]
    return np.concatenate([np.broadcast_to(p, (*lead, p.shape[-1])) for p in parts], axis=-1)


def _anchor_trig(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of the anchor yaw, per element with :mod:`math` (shape-independent)."""
    flat = psi.reshape(-1).tolist()
    c = np.array([math.cos(a) for a in flat], dtype=np.float64).reshape(psi.shape)
    s = np.array([math.sin(a) for a in flat], dtype=np.float64).reshape(psi.shape)
    return c[..., None], s[..., None]  # broadcast over the chunk axis K


def _chunk_args(chunk, anchor_pose, theta, chunk_name: str):
    x = _array(chunk, chunk_name, (C.ACTION_DIM,))
    if x.ndim < 2:
        raise ValueError(f"{chunk_name}: shape {x.shape}, expected (..., K, {C.ACTION_DIM})")
    anchor = _array(anchor_pose, "anchor_pose", (4,))
    th = _array(theta, "theta", (3,))
    try:
        np.broadcast_shapes(x.shape[:-2], anchor.shape[:-1], th.shape[:-1])
    except ValueError as exc:
        msg = f"{chunk_name} {x.shape}, anchor_pose {anchor.shape}, theta {th.shape}"
        raise ValueError(f"leading shapes do not broadcast: {msg}") from exc
    return x, anchor, th


def encode_chunk64(world_targets, anchor_pose, theta) -> np.ndarray:
    """:func:`encode_chunk` before its float32 cast (float64; inverse of :func:`decode_chunk`)."""
    w, anchor, th = _chunk_args(world_targets, anchor_pose, theta, "world_targets")
    c, s = _anchor_trig(anchor[..., 3])
    dx = w[..., 4] - anchor[..., None, 0]
    dy = w[..., 5] - anchor[..., None, 1]
    dz = w[..., 6] - anchor[..., None, 2]
    parts = [
        w[..., 0:3] - th[..., None, :],
        w[..., 3:4],
        (c * dx + s * dy)[..., None],
        (c * dy - s * dx)[..., None],
        dz[..., None],
        wrap_angle(w[..., 7] - anchor[..., None, 3])[..., None],
    ]
    lead = np.broadcast_shapes(*(p.shape[:-1] for p in parts))
    return np.concatenate([np.broadcast_to(p, (*lead, p.shape[-1])) for p in parts], axis=-1)


def encode_chunk(world_targets, anchor_pose, theta) -> np.ndarray:
    """World targets (..., K, 8) -> the trained chunk form (..., K, 8) float32 (Sec. IV).

    Joint targets become deltas to theta_t, base targets become offsets in the anchor's
    yaw-aligned frame and a wrapped yaw offset. Depends only on the input values (not
    their dtype or layout), so build-time and stock-LeRobot chunks agree bit for bit.
    """
    return encode_chunk64(world_targets, anchor_pose, theta).astype(np.float32)


def decode_chunk(chunk, anchor_pose, theta) -> np.ndarray:
    """Trained chunk (..., K, 8) -> float64 world targets (..., K, 8), inverse of encoding.

    theta* = theta_t + delta, p = p_t + R_z(psi_t) dp^B, psi = wrap(psi_t + dpsi): what the
    runtime realizes, since all ten offsets share the one anchor measured at t.
    """
    x, anchor, th = _chunk_args(chunk, anchor_pose, theta, "chunk")
    c, s = _anchor_trig(anchor[..., 3])
    bx, by = x[..., 4], x[..., 5]
    parts = [
        x[..., 0:3] + th[..., None, :],
        x[..., 3:4],
        (anchor[..., None, 0] + (c * bx - s * by))[..., None],
        (anchor[..., None, 1] + (s * bx + c * by))[..., None],
        (anchor[..., None, 2] + x[..., 6])[..., None],
        wrap_angle(anchor[..., None, 3] + x[..., 7])[..., None],
    ]
    lead = np.broadcast_shapes(*(p.shape[:-1] for p in parts))
    return np.concatenate([np.broadcast_to(p, (*lead, p.shape[-1])) for p in parts], axis=-1)


@dataclass(frozen=True)
class WorldChunk:
    """A decoded chunk in world terms, for the runtime (shapes (K, ...) or (..., K, ...))."""

    joints: np.ndarray  # (K, 3) absolute arm joint targets theta*
    grip: np.ndarray  # (K,) gripper command g
    pos: np.ndarray  # (K, 3) base position targets, world
    yaw: np.ndarray  # (K,) base yaw targets, wrapped to [-pi, pi)

    @property
    def close(self) -> np.ndarray:
        """Boolean close command per entry: g > GRIPPER_CLOSE_THRESHOLD."""
        return self.grip > C.GRIPPER_CLOSE_THRESHOLD


def decode_to_world(chunk, anchor_pose, theta) -> WorldChunk:
    """:func:`decode_chunk` split into the named world targets the runtime realizes."""
    w = decode_chunk(chunk, anchor_pose, theta)
    return WorldChunk(joints=w[..., 0:3], grip=w[..., 3], pos=w[..., 4:7], yaw=w[..., 7])


def chunk_from_stock(action_seq, anchor_pose, state) -> np.ndarray:
    """The project's processor for a stock LeRobot sample: its chunk in the trained form.

    ``action_seq`` is the (..., K, 8) ``action`` gathered with delta_timestamps k * 0.25 s,
    ``anchor_pose`` the ``anchor.base_pose`` feature and theta_t = ``state[..., 0:3]``; the
    result equals the stored ``target.action_chunk`` bit for bit.
    """
    z = _array(state, "state", (C.STATE_DIM,))
    return encode_chunk(action_seq, anchor_pose, z[..., 0:3])
