"""Chunk sources: what answers an observation with an action chunk.

The runtime sees one interface, :class:`ChunkSource` (``infer(request) ->
ChunkReply``), whether the chunk comes from a trained policy (through the
policy server or in process) or from the oracle used until one exists:

:class:`OracleSource` is the expert planner's future reference, decoded into
chunks exactly as the dataset encodes them (``pipeline.data.windows``: the
targets at ``tau + s_k``, ``s_k = (k + 1) 0.25 s``, relative to the measured
anchor pose and joints), optionally with seeded noise in the trained
representation.  ``tau`` is the expert's progress that best matches the
observed state (a monotone search over the plan by the disagreement of
eq. 3), so the oracle behaves like a policy that conditions on what it sees.
With an RTC prefix it inpaints like real-time chunking ideally would: the
trained-form chunk is the prefix where its weight is 1, a weighted blend on
the soft ramp (``pipeline.policy.compact.rtc.prefix_weights``), fresh after.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline import constants as C
from pipeline.config.runtime_schema import OracleConfig
from pipeline.data.encoding import WorldChunk, decode_to_world, encode_chunk64
from pipeline.robot.state import WholeBodyState
from pipeline.runtime.realization.path import DEFAULT_SCALES, DisagreementScales, HandoffState


@dataclass(frozen=True)
class ChunkRequest:
    """One observation: time, measured state, instruction, optional RTC prefix (world form)."""

    t_obs: float
    state: WholeBodyState
    instruction: str = ""
    prefix: np.ndarray | None = None  # (10, 8) world targets [theta*, g, p, psi]
    prefix_len: int = 0
    soft_len: int = 0
    images: dict | None = None  # camera name -> (H, W, 3) uint8, for sources that need them


@dataclass(frozen=True)
class ChunkReply:
    """The decoded chunk and the measured inference time (s) of producing it."""

    chunk: WorldChunk
    infer_s: float


class ChunkSource(Protocol):
    def infer(self, request: ChunkRequest) -> ChunkReply: ...


def anchor_of(state: WholeBodyState) -> np.ndarray:
    """[x, y, z, psi] of a measured state (the chunk's one anchor)."""
    return np.concatenate([state.pos, [state.yaw]])


def world_targets(chunk: WorldChunk) -> np.ndarray:
    """(K, 8) [theta*, g, p, psi] of a decoded chunk (constants.WORLD_ACTION_NAMES)."""
    return np.concatenate([chunk.joints, chunk.grip[:, None], chunk.pos, chunk.yaw[:, None]], 1)


def handoff_state(state: WholeBodyState) -> HandoffState:
    """The measured state in the terms MPAR compares (world velocity, body yaw rate)."""
    R = state.R
    yaw_rate = float((R @ state.omega)[2])
    return HandoffState(
        state.pos.copy(),
        state.vel.copy(),
        state.yaw,
        yaw_rate,
        state.theta.copy(),
        state.theta_dot.copy(),
    )


def oracle_noise(noise: OracleConfig, rng: np.random.Generator, shape) -> np.ndarray:
    """Noise of the trained-form chunk (standard deviations ``noise``; zeros when exact)."""
    sd = np.array([noise.noise_joint] * 3 + [0.0] + [noise.noise_pos] * 3 + [noise.noise_yaw])
    return rng.standard_normal(shape) * sd if sd.any() else np.zeros(shape)


class OracleSource:
    """The expert's future reference as chunks (module doc).

    ``plan`` is a :class:`~pipeline.expert.wholebody.WholeBodyPlan`;
    ``search`` the window (s) around the expected progress that the match
    searches.
    """

    def __init__(
        self,
        plan,
        *,
        noise: OracleConfig | None = None,
        rng=None,
        scales: DisagreementScales = DEFAULT_SCALES,
        search: float = 1.0,
        grid: float = 0.01,
        t0: float = 0.0,
    ) -> None:
        if rng is None and noise is not None and not noise.exact:
            raise ValueError("OracleSource: noise needs an explicit numpy Generator (rng)")
        self.plan, self.noise, self.rng, self.search = plan, noise, rng, float(search)
        self.times = np.arange(0.0, plan.duration + grid, grid)
        tab = plan.sample_times(self.times)
        self._cfg = np.concatenate([tab["pos"], tab["yaw"][:, None], tab["theta"]], 1)
        self._mot = np.concatenate([tab["vel"], tab["yaw_rate"][:, None], tab["theta_dot"]], 1)
        self._w_cfg, self._w_mot = scales.weights()
        self.tau = 0.0
        self._t_last = float(t0)  # the episode's start on the simulated clock

    def progress(self, t_obs: float, state: WholeBodyState) -> float:
        """The plan time whose reference best matches ``state`` (monotone, windowed)."""
        x = handoff_state(state)
        lo = self.tau - 0.25 * self.search
        hi = self.tau + max(t_obs - self._t_last, 0.0) + self.search
        sel = (self.times >= lo) & (self.times <= hi)
        e_cfg = x.config() - self._cfg[sel]
        e_cfg[:, 3] = (e_cfg[:, 3] + np.pi) % (2 * np.pi) - np.pi
        e_mot = x.motion() - self._mot[sel]
        d = (e_cfg**2 * self._w_cfg).sum(1) + (e_mot**2 * self._w_mot).sum(1)
        tau = float(self.times[sel][int(np.argmin(d))])
        self.tau, self._t_last = max(tau, self.tau - 0.25 * self.search), t_obs
        return self.tau

    def targets(self, tau: float) -> np.ndarray:
        """(K, 8) world targets [theta*, g, p, psi] of the plan at ``tau + s_k`` (clamped to
        its end, where :meth:`padded` says so)."""
        tab = self.plan.sample_times(tau + (np.arange(C.CHUNK_LEN) + 1.0) * C.CHUNK_DT)
        return np.concatenate(
            [tab["theta"], tab["grip"][:, None], tab["pos"], tab["yaw"][:, None]], axis=1
        )

    def padded(self, tau: float) -> np.ndarray:
        """(K,) bool: entry k lies past the plan's end (its target is the final state)."""
        s = tau + (np.arange(C.CHUNK_LEN) + 1.0) * C.CHUNK_DT
        return s > self.plan.duration + 1e-9

    def infer(self, request: ChunkRequest) -> ChunkReply:
        start = time.perf_counter()
        state = request.state
        world = self.targets(self.progress(request.t_obs, state))
        anchor = anchor_of(state)
        chunk = encode_chunk64(world, anchor, state.theta)
        if self.rng is not None and self.noise is not None:
            chunk = chunk + oracle_noise(self.noise, self.rng, chunk.shape)
        if request.prefix is not None and request.prefix_len + request.soft_len > 0:
            chunk = inpaint(
                chunk,
                encode_chunk64(request.prefix, anchor, state.theta),
                request.prefix_len,
                request.soft_len,
            )
        out = decode_to_world(chunk, anchor, state.theta)
        return ChunkReply(out, time.perf_counter() - start)


def inpaint(chunk: np.ndarray, prefix: np.ndarray, prefix_len: int, soft_len: int) -> np.ndarray:
    """The ideal RTC result in trained form: W * prefix + (1 - W) * chunk (module doc)."""
    from pipeline.policy.compact.rtc import prefix_weights  # lazy: loads torch

    w = prefix_weights(int(prefix_len), int(soft_len), chunk.shape[0]).numpy().astype(float)
    return w[:, None] * prefix + (1.0 - w[:, None]) * chunk


@dataclass(frozen=True)
class ShadowRecord:
    """One observation answered by a source and, beside it, by the expert (world targets)."""

    t_obs: float
    chunk: np.ndarray  # (K, 8) [theta*, g, p, psi] of the source's reply
    expert: np.ndarray  # (K, 8) the expert's chunk from the same observed state


class ShadowedSource:
    """A source whose every observation is also answered by an expert source, for diagnosis.

    Only ``source``'s reply reaches the runtime; the expert (an :class:`OracleSource`:
    the expert plan's reference from the progress matching the observed state, the
    cheap relabel of a visited state) is asked without the RTC prefix, so its chunk is
    what the expert would do from there.  ``records`` keeps both chunks per observation.
    """

    def __init__(self, source: ChunkSource, expert: ChunkSource) -> None:
        self.source, self.expert = source, expert
        self.records: list[ShadowRecord] = []

    def infer(self, request: ChunkRequest) -> ChunkReply:
        reply = self.source.infer(request)
        plain = ChunkRequest(request.t_obs, request.state, request.instruction)
        expert = self.expert.infer(plain).chunk
        self.records.append(
            ShadowRecord(float(request.t_obs), world_targets(reply.chunk), world_targets(expert))
        )
        return reply
