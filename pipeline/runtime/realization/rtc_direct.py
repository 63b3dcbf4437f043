"""RTC-Direct: real-time chunking with its references forwarded, no realization (paper, Sec. VII-C).

The baseline used by AirVLA: each request carries the already-committed
actions as an inpainting prefix (inference delay ``d`` from the
condition's expected latency, execution horizon ``s``), so the returned
chunk continues what is being executed; on arrival the chunk's action
references take over at once, on the chunk's own clock (s = t - t_o), and
go to the controller without constrained realization or a feasibility
check (:class:`~pipeline.runtime.realization.trajectory.DirectTrajectory`); the gripper
command of entry k is executed over [t_o + k dt, t_o + (k + 1) dt), as a
chunk executor does.  Unsafe publication does not apply to it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from pipeline import constants as C
from pipeline.data.encoding import WorldChunk
from pipeline.runtime.realization.mpar import TakeoverResult
from pipeline.runtime.realization.path import HandoffState, WholeBodyPath
from pipeline.runtime.realization.trajectory import DirectTrajectory


class RtcDirect:
    """The RTC-Direct takeover (module doc)."""

    name = "rtc_direct"

    def __init__(self, expected_latency: float, exec_horizon: int = 4) -> None:
        if not (math.isfinite(expected_latency) and expected_latency >= 0):
            raise ValueError(f"RtcDirect: expected_latency must be >= 0, got {expected_latency}")
        if not 1 <= exec_horizon <= C.CHUNK_LEN:
            raise ValueError(f"RtcDirect: exec_horizon must be in [1, {C.CHUNK_LEN}]")
        self.delay = min(C.CHUNK_LEN, math.ceil(expected_latency / C.CHUNK_DT - 1e-9))
        self.soft = max(0, C.CHUNK_LEN - exec_horizon - self.delay)

    def prefix(self, stream, t_obs: float) -> tuple[np.ndarray, int, int]:
        """The committed actions at t_obs + s_k in world form, with (prefix_len, soft_len)."""
        rows = []
        for k in range(C.CHUNK_LEN):
            c = stream.command(t_obs + (k + 1) * C.CHUNK_DT)
            rows.append(np.concatenate([c.theta, [c.grip], c.pos, [c.yaw]]))
        return np.asarray(rows), self.delay, self.soft

    def __call__(
        self, chunk: WorldChunk, t_o: float, t_r: float, measured, active, obs_state: HandoffState
    ) -> TakeoverResult:
        start = time.perf_counter()
        pos = np.concatenate([obs_state.pos[None], chunk.pos])
        yaw = np.concatenate([[obs_state.yaw], chunk.yaw])
        theta = np.concatenate([obs_state.theta[None], chunk.joints])
        grip = np.concatenate([chunk.grip[:1], chunk.grip])  # a_0 is executed from t_o on
        phases = np.arange(C.CHUNK_LEN + 1) * C.CHUNK_DT
        path = WholeBodyPath(
            pos, yaw, theta, grip, t_obs=t_o, phases=phases, yaw_near=active.command(t_r).yaw
        )
        traj = DirectTrajectory(path, t_r)
        s = float(path.clip(t_r - t_o))
        ms = 1e3 * (time.perf_counter() - start)
        return TakeoverResult(
            accepted=True,
            reason="forwarded",
            t_h=t_r,
            s_nom=s,
            s_tilde=s,
            path=path,
            trajectory=traj,
            realize_ms=ms,
        )
