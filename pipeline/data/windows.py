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
    raise NotImplementedError
