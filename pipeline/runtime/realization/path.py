"""The whole-body VLA path of one action chunk (paper, Sec. V-A, eq. 1).

A chunk observed at ``t_o`` is decoded into waypoints
``w_k = (p_k, psi_k, theta_k, g_k, s_k)`` with ``s_k = (k + 1) dt``: ``k = 0``
is the first *future* waypoint.  One shared phase ``s`` indexes base, yaw and
arm together; the continuous part is interpolated by a C2 cubic spline
(``q(s) = [p(s), psi(s), theta(s)]``, 7-D, yaw unwrapped along the chunk),
so the path has continuous first and second phase derivatives, which the
takeover bridge and the realization's gradients use.  ``s`` is progress,
not a clock: realization decides its timing.  Gripper commands keep their
waypoint association (:meth:`WholeBodyPath.grip_at`).

:func:`disagreement` is the normalised disagreement ``D`` of eq. 3 between a
whole-body state and the path's configuration plus its phase-derived motion
(``q'(s)``, the motion at nominal progress rate 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from pipeline import constants as C
from pipeline.data.encoding import WorldChunk

POS, YAW, ARM = slice(0, 3), slice(3, 4), slice(4, 7)  # columns of q(s)


@dataclass(frozen=True)
class HandoffState:
    """A whole-body state as MPAR compares it with a path (measured, predicted or commanded)."""

    pos: np.ndarray  # (3,)
    vel: np.ndarray  # (3,)
    yaw: float
    yaw_rate: float
    theta: np.ndarray  # (3,)
    theta_dot: np.ndarray  # (3,)

    def config(self) -> np.ndarray:
        """[p, psi, theta] (7,)."""
        return np.concatenate([self.pos, [self.yaw], self.theta])

    def motion(self) -> np.ndarray:
        """[v, psi_dot, theta_dot] (7,)."""
        return np.concatenate([self.vel, [self.yaw_rate], self.theta_dot])


@dataclass(frozen=True)
class DisagreementScales:
    """The normalisation of ``D`` (eq. 3): one scale per component, in its own unit."""

    pos: float = 0.05  # m
    yaw: float = 0.10  # rad
    joint: float = 0.10  # rad
    vel: float = 0.25  # m/s
    yaw_rate: float = 0.5  # rad/s
    joint_rate: float = 0.5  # rad/s

    def __post_init__(self) -> None:
        for name, v in self.__dict__.items():
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise ValueError(f"DisagreementScales.{name} must be positive, got {v!r}")

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """Inverse squared scales of the configuration and the motion (7,) each."""
        cfg = np.array([self.pos] * 3 + [self.yaw] + [self.joint] * 3)
        mot = np.array([self.vel] * 3 + [self.yaw_rate] + [self.joint_rate] * 3)
        return cfg**-2.0, mot**-2.0


DEFAULT_SCALES = DisagreementScales()


class WholeBodyPath:
    """q(s) on [s_0, s_K] from the decoded waypoints of one chunk (module doc)."""

    def __init__(
        self,
        pos,
        yaw,
        theta,
        grip,
        *,
        t_obs: float,
        dt: float = C.CHUNK_DT,
        yaw_near: float | None = None,
        phases=None,
    ) -> None:
        pos = np.asarray(pos, float)
        k = pos.shape[0]
        if pos.shape != (k, 3) or k < 2:
            raise ValueError(f"WholeBodyPath: pos must be (K >= 2, 3), got {pos.shape}")
        yaw = np.unwrap(np.asarray(yaw, float).reshape(k))
        if yaw_near is not None:  # the branch of the yaw closest to the robot's
            yaw = yaw + 2 * np.pi * np.round((yaw_near - yaw[0]) / (2 * np.pi))
        theta = np.asarray(theta, float).reshape(k, 3)
        q = np.concatenate([pos, yaw[:, None], theta], axis=1)
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(grip)):
            raise ValueError("WholeBodyPath: waypoints contain NaN or inf")
        self.t_obs = float(t_obs)
        self.dt = float(dt)
        self.s = (np.arange(k) + 1.0) * self.dt if phases is None else np.asarray(phases, float)
        if self.s.shape != (k,) or np.any(np.diff(self.s) <= 0):
            raise ValueError(f"WholeBodyPath: phases must be {k} increasing numbers")
        self.q = q
        self.grip = np.asarray(grip, float).reshape(k).copy()
        spline = CubicSpline(self.s, q, axis=0, bc_type="not-a-knot")
        self._c = np.ascontiguousarray(spline.c[::-1].transpose(1, 0, 2))  # (K-1, 4, 7) ascending
        self._lengths = self._cumulative_arc()

    @classmethod
    def from_chunk(cls, chunk: WorldChunk, *, t_obs: float, yaw_near=None, dt=C.CHUNK_DT):
        return cls(
            chunk.pos, chunk.yaw, chunk.joints, chunk.grip, t_obs=t_obs, dt=dt, yaw_near=yaw_near
        )

    # -- evaluation ---------------------------------------------------------------
    @property
    def s0(self) -> float:
        return float(self.s[0])

    @property
    def s_end(self) -> float:
        return float(self.s[-1])

    def clip(self, s):
        return np.clip(s, self.s0, self.s_end)

    def evaluate(self, s, order: int = 0) -> np.ndarray:
        """d^order q / ds^order at phases ``s`` (clipped to the path), shape (..., 7)."""
        s = self.clip(np.asarray(s, float))
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.s.size - 2)
        u = s - self.s[i]
        c = self._c[i]  # (..., 4, 7)
        if order == 0:
            return c[..., 0, :] + u[..., None] * (
                c[..., 1, :] + u[..., None] * (c[..., 2, :] + u[..., None] * c[..., 3, :])
            )
        if order == 1:
            return c[..., 1, :] + u[..., None] * (
                2 * c[..., 2, :] + 3 * u[..., None] * c[..., 3, :]
            )
        if order == 2:
            return 2 * c[..., 2, :] + 6 * u[..., None] * c[..., 3, :]
        if order == 3:
            return np.broadcast_to(6 * c[..., 3, :], (*s.shape, 7)).copy()
        raise ValueError(f"WholeBodyPath.evaluate: order must be 0..3, got {order}")

    def grip_at(self, s) -> np.ndarray:
        """The gripper command of the last waypoint whose phase has been reached (g_0 before)."""
        k = np.searchsorted(self.s, np.asarray(s, float) + 1e-9, side="right") - 1
        return self.grip[np.clip(k, 0, self.s.size - 1)]

    # -- arc length of the base path --------------------------------------------
    def _cumulative_arc(self, per_piece: int = 16) -> np.ndarray:
        u = (np.arange(per_piece) + 0.5) / per_piece
        s = (self.s[:-1, None] + u[None, :] * np.diff(self.s)[:, None]).ravel()
        speed = np.linalg.norm(self.evaluate(s, 1)[:, POS], axis=1).reshape(-1, per_piece)
        return np.concatenate([[0.0], np.cumsum(speed.mean(axis=1) * np.diff(self.s))])

    def arc_to(self, s) -> np.ndarray:
        """Base arc length L_p(s_0, s) (midpoint rule, 16 nodes per knot interval)."""
        s = self.clip(np.asarray(s, float))
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, self.s.size - 2)
        a, ds = self.s[i], s - self.s[i]
        n = 8
        u = (np.arange(n) + 0.5) / n
        pts = a[..., None] + ds[..., None] * u
        speed = np.linalg.norm(self.evaluate(pts, 1)[..., POS], axis=-1).mean(axis=-1)
        return self._lengths[i] + speed * ds

    def arc_between(self, a: float, b: float) -> float:
        """L_p(a, b) of eq. 4: base arc length between two phases (order-free)."""
        return float(abs(self.arc_to(b) - self.arc_to(a)))


def disagreement(path: WholeBodyPath, state: HandoffState, s, scales: DisagreementScales):
    """D(x, q(s)) of eq. 3 for every phase in ``s`` (configuration and phase-derived motion)."""
    s = np.asarray(s, float)
    w_cfg, w_mot = scales.weights()
    q, dq = path.evaluate(s, 0), path.evaluate(s, 1)
    e_cfg = state.config() - q
    e_cfg[..., 3] = (e_cfg[..., 3] + np.pi) % (2 * np.pi) - np.pi
    e_mot = state.motion() - dq
    return (e_cfg**2 * w_cfg).sum(-1) + (e_mot**2 * w_mot).sum(-1)


def project(
    path: WholeBodyPath,
    state: HandoffState,
    scales: DisagreementScales,
    lo: float | None = None,
    hi: float | None = None,
    step: float = 0.005,
) -> tuple[float, float]:
    """(argmin, min) of D over phases in [lo, hi] (default the whole path): grid then refine."""
    a = path.s0 if lo is None else max(path.s0, float(lo))
    b = path.s_end if hi is None else min(path.s_end, float(hi))
    if b < a:
        a = b = min(max(a, path.s0), path.s_end)
    n = max(2, int(np.ceil((b - a) / step)) + 1)
    grid = np.linspace(a, b, n)
    d = disagreement(path, state, grid, scales)
    j = int(np.argmin(d))
    lo_r, hi_r = grid[max(j - 1, 0)], grid[min(j + 1, n - 1)]
    fine = np.linspace(lo_r, hi_r, 21)
    df = disagreement(path, state, fine, scales)
    k = int(np.argmin(df))
    return float(fine[k]), float(df[k])
