"""Training windows of one kept rollout: z_t, the anchor, per-frame targets, the chunk.

Contract (``docs/architecture.md``, paper Sec. IV).  Windows are sampled every
``CHUNK_DT`` = 0.25 s along a rollout recorded by the plan stage: window i
is at t_i = i * CHUNK_DT for i = 0 .. n-1 with n = floor(T / CHUNK_DT), T the
last recorded time, so that every window's first target t_i + CHUNK_DT lies
inside the rollout.  For each window:

* ``state`` z_t = [theta_1..3, v^B, roll, pitch] (the measured state);
* ``base_pose`` the measured [x, y, z, psi] at t_i: the one anchor of the chunk;
* ``action`` the per-frame world-frame target at t_i + CHUNK_DT,
  [theta*_1..3, g, p_x, p_y, p_z, psi] (the plan's reference);
* ``chunk`` a_{t,k}, k = 0..9, in the trained form: joint targets delta-encoded
  relative to theta_t, g, dp^B = R_z(psi_t)^T (p_k - p_t), dpsi = wrap(psi_k - psi_t);
  entry k uses the per-frame target of window i + k, and past the last window it
  holds the last window's target (the final state) with ``chunk_is_pad`` True.

That is exactly what a stock ``LeRobotDataset`` with ``delta_timestamps`` of
``action`` at k * CHUNK_DT gives (it clamps to the episode end and pads), so
:func:`pipeline.data.encoding.encode_chunk` applied to a stock sample
reproduces ``chunk`` bit for bit; the stored arrays are float32 and the chunk
is computed from the float32-rounded targets and anchor.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline import constants as C
from pipeline.data.encoding import encode_chunk, proprio, wrap_angle, yaw_of

# Fields of a rollout record (pipeline/sim/rollouts.py) that windows are built from.
RECORD_FIELDS = {
    "t": (),
    "base_pos": (3,),
    "base_quat": (4,),
    "base_vel": (3,),
    "theta": (3,),
    "ref_pos": (3,),
    "ref_yaw": (),
    "ref_theta": (3,),
    "ref_grip": (),
}


@dataclass(frozen=True)
class EpisodeWindows:
    """The n windows of one episode (module doc); float32 except ``times`` and indices."""

    times: np.ndarray  # (n,) float64, t_i = i * CHUNK_DT
    record_index: np.ndarray  # (n,) int64, row of the record at t_i
    state: np.ndarray  # (n, 8) float32 z_t
    base_pose: np.ndarray  # (n, 4) float32 [x, y, z, psi], psi wrapped to [-pi, pi)
    action: np.ndarray  # (n, 8) float32 world-frame target at t_i + CHUNK_DT
    chunk: np.ndarray  # (n, CHUNK_LEN, 8) float32 trained form
    chunk_is_pad: np.ndarray  # (n, CHUNK_LEN) bool

    def __len__(self) -> int:
        return int(self.times.shape[0])


def build_windows(
    record: Mapping[str, np.ndarray], *, name: str = "episode", dt: float = C.CHUNK_DT
) -> EpisodeWindows:
    """The windows of one rollout record (module doc).

    Raises ``ValueError`` naming ``name`` and the field when a field in
    :data:`RECORD_FIELDS` is missing, has the wrong shape or a non-finite
    value, when the time grid does not contain every window time, or when
    the rollout is shorter than one window.
    """
    rec = _checked_record(record, name)
    t = rec["t"]
    n = int(np.floor(t[-1] / dt + 1e-9))
    if n < 1:
        raise ValueError(f"{name}: field 't' spans {t[-1]:.6g} s, shorter than one window ({dt} s)")
    times = np.arange(n, dtype=np.float64) * dt
    rows = _grid_rows(t, np.arange(n + 1, dtype=np.float64) * dt, name)
    now, nxt = rows[:-1], rows[1:]  # the record rows of t_i and t_i + dt
    state = proprio(rec["base_quat"][now], rec["base_vel"][now], rec["theta"][now])
    base_pose = np.concatenate([rec["base_pos"][now], yaw_of(rec["base_quat"][now])[:, None]], 1)
    action = _world_action(rec, nxt)
    state, base_pose, action = (a.astype(np.float32) for a in (state, base_pose, action))
    k = np.arange(C.CHUNK_LEN)
    frame = np.arange(n)[:, None] + k[None, :]  # the frame LeRobot gathers for entry k
    chunk = encode_chunk(action[np.minimum(frame, n - 1)], base_pose, state[:, 0:3])
    return EpisodeWindows(
        times=times,
        record_index=now.astype(np.int64),
        state=state,
        base_pose=base_pose,
        action=action,
        chunk=chunk,
        chunk_is_pad=frame > n - 1,
    )


def _world_action(rec: Mapping[str, np.ndarray], rows: np.ndarray) -> np.ndarray:
    """The plan's reference at ``rows`` as world targets (constants.WORLD_ACTION_NAMES)."""
    parts = [
        rec["ref_theta"][rows],
        rec["ref_grip"][rows, None],
        rec["ref_pos"][rows],
        wrap_angle(rec["ref_yaw"][rows])[:, None],
    ]
    return np.concatenate(parts, axis=1)


def _checked_record(record: Mapping[str, np.ndarray], name: str) -> dict[str, np.ndarray]:
    """The RECORD_FIELDS of ``record`` as finite float64 arrays of one common length."""
    out: dict[str, np.ndarray] = {}
    for field, shape in RECORD_FIELDS.items():
        if field not in record:
            raise ValueError(f"{name}: record has no field {field!r}")
        try:
            a = np.asarray(record[field], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: field {field!r} is not numeric ({exc})") from exc
        if a.ndim != 1 + len(shape) or a.shape[1:] != shape:
            raise ValueError(f"{name}: field {field!r} has shape {a.shape}, expected (n, *{shape})")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: field {field!r} contains NaN or inf")
        out[field] = a
    n_rows = out["t"].shape[0]
    for field, a in out.items():
        if a.shape[0] != n_rows:
            raise ValueError(f"{name}: field {field!r} has {a.shape[0]} rows, 't' has {n_rows}")
    if n_rows < 2 or np.any(np.diff(out["t"]) <= 0):
        raise ValueError(f"{name}: field 't' must hold at least two increasing times")
    return out


def _grid_rows(t: np.ndarray, wanted: np.ndarray, name: str, tol: float = 1e-6) -> np.ndarray:
    """Row of ``t`` at each wanted time; ValueError when one is not a grid point within tol."""
    hi = np.clip(np.searchsorted(t, wanted), 1, t.size - 1)
    rows = np.where(np.abs(t[hi - 1] - wanted) <= np.abs(t[hi] - wanted), hi - 1, hi)
    off = np.abs(t[rows] - wanted)
    if np.any(off > tol):
        bad = float(wanted[int(np.argmax(off))])
        raise ValueError(f"{name}: field 't' has no grid point at window time {bad:.6g} s")
    return rows
