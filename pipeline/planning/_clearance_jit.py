"""numba kernel of the whole-body clearance penalty with its kinematics (issue 20).

The compiled twin of :meth:`pipeline.expert.obstacles.GroupedCollisionPenalty.evaluate`
from the sampled flat outputs to the cost and its gradients, per sample:

* the flat attitude ``R = [x y z]`` of :func:`pipeline.robot.flatness.flat_rotation`
  (``z = t / |t|`` with ``t = acc + g e_z``, ``x = (y_c x z) / |y_c x z|``, ``y = z x x``);
* the arm chain of :mod:`pipeline.robot.kinematics` in the base frame (joints 1 and 2
  about -y, joint 3 about the link axis), each sphere's centre ``c_s`` on its body, and
  the world centre ``p + R c_s``;
* every collision group's term: ``fn(margin + radius - distance)`` summed over its
  spheres and obstacles (the box distances of :mod:`._sdf_jit`);
* the reverse pass: ``dC/dp = sum_s g_s``, ``dC/dtheta_j = sum_s (a_j x (c_s - o_j)) .
  R^T g_s`` over the spheres joint j moves, and ``dC/dR = sum_s g_s c_s^T`` through the
  attitude's vector-Jacobian product (:func:`pipeline.planning.collision.flat_rotation_vjp`).

The operations are numpy's, in another order, so the results agree to rounding, not to
the bit (the tests compare both and check the gradients by finite differences).
Returns ``ST_FREE_FALL`` (from :mod:`._penalty_jit`) where the attitude is undefined.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pipeline.planning import jitswitch
from pipeline.planning._penalty_jit import MIN_THRUST, ST_FREE_FALL, ST_OK, fn_code, penalty_fn
from pipeline.planning._sdf_jit import _box, _plane

__all__ = ["ST_OK", "fn_code", "grouped_penalty"]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@njit(**_JIT)
def _chain(th, shoulder, l1, l2, bpos, brot):
    """Body origins ``bpos`` (4, 3) and rotations ``brot`` (4, 3, 3) in the base frame."""
    c0, s0, c1, s1 = math.cos(th[0]), math.sin(th[0]), math.cos(th[1]), math.sin(th[1])
    c2, s2 = math.cos(th[2]), math.sin(th[2])
    ry0 = np.array([[c0, 0.0, -s0], [0.0, 1.0, 0.0], [s0, 0.0, c0]])
    ry1 = np.array([[c1, 0.0, -s1], [0.0, 1.0, 0.0], [s1, 0.0, c1]])
    rz2 = np.array([[c2, -s2, 0.0], [s2, c2, 0.0], [0.0, 0.0, 1.0]])
    brot[0] = np.eye(3)
    brot[1] = ry0
    _mm(ry0, ry1, brot[2])
    _mm(brot[2], rz2, brot[3])
    bpos[0] = 0.0
    bpos[1] = shoulder
    bpos[2] = bpos[1] - l1 * brot[1][:, 2]
    bpos[3] = bpos[2] - l2 * brot[2][:, 2]


@njit(**_JIT)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(**_JIT)
def _mv(R, v):
    """R v for a 3x3 ``R`` (loops: numba's ``@`` calls BLAS, slow on 3x3)."""
    return np.array([_dot(R[0], v), _dot(R[1], v), _dot(R[2], v)])


@njit(**_JIT)
def _mtv(R, v):
    """R^T v."""
    return np.array(
        [
            R[0, 0] * v[0] + R[1, 0] * v[1] + R[2, 0] * v[2],
            R[0, 1] * v[0] + R[1, 1] * v[1] + R[2, 1] * v[2],
            R[0, 2] * v[0] + R[1, 2] * v[1] + R[2, 2] * v[2],
        ]
    )


@njit(**_JIT)
def _mm(A, B, out):
    for i in range(3):
        for k in range(3):
            out[i, k] = A[i, 0] * B[0, k] + A[i, 1] * B[1, k] + A[i, 2] * B[2, k]


@njit(**_JIT)
def _cross(a, b):
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@njit(**_JIT)
def _attitude(acc, yaw, gravity):
    """(R (3, 3) columns x y z, s = |t|, n = |y_c x z|, z, y_c), or s < MIN_THRUST."""
    t = np.array([acc[0], acc[1], acc[2] + gravity])
    s = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    z = t / s
    y_c = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    n = _cross(y_c, z)
    nn = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    x = n / nn
    R = np.empty((3, 3))
    R[:, 0], R[:, 1], R[:, 2] = x, _cross(z, x), z
    return R, s, nn, z, y_c


@njit(**_JIT)
def _attitude_vjp(R, s, nn, z, y_c, yaw, G):
    """(dC/dacc (3,), dC/dyaw) from dC/dR = ``G``: :func:`.collision.flat_rotation_vjp`."""
    x = R[:, 0]
    gx, gy, gz = G[:, 0].copy(), G[:, 1].copy(), G[:, 2].copy()
    gx += _cross(gy, z)
    gz += _cross(x, gy)
    gn = (gx - x * _dot(x, gx)) / nn
    gz += _cross(gn, y_c)
    x_c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    g_yaw = -_dot(x_c, _cross(z, gn))
    return (gz - z * _dot(z, gz)) / s, g_yaw


@njit(**_JIT)
def _group_terms(g, w, tables, boxes, planes, fn, mu, gw):
    """Group ``g``'s cost over its spheres at world centres ``w`` (S, 3); adds -dC/dw."""
    gsph, gthr, gsptr, gbptr, glptr = tables
    bc, br, bh = boxes
    pn, po = planes
    tmp, gsum = np.zeros(3), np.zeros(3)
    cost = 0.0
    for a in range(gsptr[g], gsptr[g + 1]):
        si = gsph[a]
        x0, x1, x2 = w[si, 0], w[si, 1], w[si, 2]
        gsum[:] = 0.0
        for b in range(gbptr[g], gbptr[g + 1]):
            d = _box(x0, x1, x2, bc, br, bh, b, True, tmp)
            f, df = penalty_fn(fn, mu, gthr[a] - d)
            cost += f
            gsum += df * tmp
        for j in range(glptr[g], glptr[g + 1]):
            d = _plane(x0, x1, x2, pn, po, j)
            f, df = penalty_fn(fn, mu, gthr[a] - d)
            cost += f
            gsum += df * pn[j]
        gw[si] -= gsum
    return cost


@njit(**_JIT)
def grouped_penalty(flat, arm, spheres, tables, boxes, planes, fn, mu, out):
    """Cost and gradients of every sample (module doc): ``ST_OK`` or ``ST_FREE_FALL``.

    ``flat`` = (pos (P, 3), acc (P, 3), yaw (P,), theta (P, 3)); ``arm`` = (shoulder (3,),
    (l1, l2, gravity)); ``spheres`` = (body index (S,), offset on it (S, 3), joints
    upstream (S,)); ``tables`` = (sphere rows, their thresholds, and per group the first
    sphere row, box and plane, G + 1 each); ``boxes`` = (centres, rotations, half
    extents), ``planes`` = (normals, offsets), every group's in one array.  ``out`` =
    (cost (P,), dC/dp (P, 3), dC/dacc (P, 3), dC/dyaw (P,), dC/dtheta (P, 3)), filled.
    """
    pos, acc, yaw, theta = flat
    shoulder, lengths = arm
    body, offs, n_joints = spheres
    cost, g_pos, g_acc, g_yaw, g_th = out
    n_s, n_g = body.shape[0], tables[2].shape[0] - 1
    bpos, brot = np.empty((4, 3)), np.empty((4, 3, 3))
    loc, w, gw = np.empty((n_s, 3)), np.empty((n_s, 3)), np.empty((n_s, 3))
    ey = np.array([0.0, -1.0, 0.0])
    for p in range(pos.shape[0]):
        t2 = acc[p, 2] + lengths[2]
        if math.sqrt(acc[p, 0] ** 2 + acc[p, 1] ** 2 + t2 * t2) < MIN_THRUST:
            return ST_FREE_FALL
        _chain(theta[p], shoulder, lengths[0], lengths[1], bpos, brot)
        R, s, nn, z, y_c = _attitude(acc[p], yaw[p], lengths[2])
        for si in range(n_s):
            loc[si] = bpos[body[si]] + _mv(brot[body[si]], offs[si])
            w[si] = pos[p] + _mv(R, loc[si])
        gw[:] = 0.0
        c = 0.0
        for g in range(n_g):
            c += _group_terms(g, w, tables, boxes, planes, fn, mu, gw)
        cost[p] = c
        G = np.zeros((3, 3))
        axes = (ey, ey, brot[3][:, 2].copy())
        g_pos[p] = 0.0
        g_th[p] = 0.0
        for si in range(n_s):
            g_pos[p] += gw[si]
            for i in range(3):
                for k in range(3):
                    G[i, k] += gw[si, i] * loc[si, k]
            gl = _mtv(R, gw[si])
            for j in range(n_joints[si]):
                g_th[p, j] += _dot(_cross(axes[j], loc[si] - bpos[j + 1]), gl)
        g_acc[p], g_yaw[p] = _attitude_vjp(R, s, nn, z, y_c, yaw[p], G)
    return ST_OK


jitswitch.stamp_caches([grouped_penalty], ("_penalty_jit", "_sdf_jit", "_clearance_jit"))
