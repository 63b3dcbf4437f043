"""The trained policy as a chunk source: render, ask the server (or in process), decode.

At each observation the episode renders the base and wrist cameras from the
live simulation (:class:`~pipeline.sim.render.MultiViewRenderer`, the same
cameras and preset as the dataset) and hands them over in the request;
:class:`PolicySource` builds the observation dict of
:mod:`pipeline.runtime.serving.inference` (images, z_t, the anchor pose, the
instruction, an RTC prefix when the method sends one), sends it through a
client (:class:`~pipeline.runtime.serving.client.PolicyClient` over websockets or
:class:`~pipeline.runtime.serving.client.InProcessClient`) and turns the reply's
world-frame ``actions`` into a :class:`~pipeline.data.encoding.WorldChunk`.
The reported inference time (server ``infer_ms`` plus the client's round
trip) is what condition C0 uses in ``measured`` mode.
"""

from __future__ import annotations

import numpy as np

from pipeline import constants as C
from pipeline.data.encoding import WorldChunk, proprio
from pipeline.runtime.episode.sources import ChunkReply, ChunkRequest, anchor_of


class PolicySource:
    """A :class:`~pipeline.runtime.episode.sources.ChunkSource` backed by a policy client."""

    needs_images = True

    def __init__(self, client, *, seed: int | None = None) -> None:
        self.client, self.seed, self.calls = client, seed, 0

    def observation(self, request: ChunkRequest) -> dict:
        if request.images is None:
            raise ValueError("PolicySource: the request carries no camera images")
        s = request.state
        obs = {
            C.OBS_IMAGE_BASE: np.ascontiguousarray(request.images[C.CAMERA_BASE]),
            C.OBS_IMAGE_WRIST: np.ascontiguousarray(request.images[C.CAMERA_WRIST]),
            C.OBS_STATE: proprio(s.quat, s.vel, s.theta).astype(np.float64),
            C.ANCHOR_POSE: anchor_of(s).astype(np.float64),
            "prompt": request.instruction,
        }
        if request.prefix is not None and request.prefix_len + request.soft_len > 0:
            obs["rtc.prefix"] = np.asarray(request.prefix, np.float64)
            obs["rtc.prefix_len"] = int(request.prefix_len)
            obs["rtc.soft_len"] = int(request.soft_len)
        if self.seed is not None:
            obs["seed"] = int(self.seed) * 100_003 + self.calls
        return obs

    def infer(self, request: ChunkRequest) -> ChunkReply:
        reply = self.client.infer(self.observation(request))
        self.calls += 1
        actions = np.asarray(reply["actions"], float)
        if actions.shape != (C.CHUNK_LEN, C.ACTION_DIM) or not np.all(np.isfinite(actions)):
            raise ValueError(f"policy reply: actions of shape {actions.shape} or not finite")
        ms = float(reply.get("server_timing", {}).get("infer_ms", 0.0))
        ms = max(ms, float(reply.get("client_timing", {}).get("round_trip_ms", 0.0)))
        chunk = WorldChunk(
            joints=actions[:, 0:3], grip=actions[:, 3], pos=actions[:, 4:7], yaw=actions[:, 7]
        )
        return ChunkReply(chunk, ms / 1e3)
