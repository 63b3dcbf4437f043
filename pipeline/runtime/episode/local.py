"""Run one local skill in simulation: scene + chunk source + method + latency condition.

The one entry the runtime console command, the benchmark and the evaluate
stage share: :func:`oracle_episode` plans the expert for a layout and drives
the episode with the oracle chunk source; :func:`run_episode` takes any
:class:`~pipeline.runtime.episode.sources.ChunkSource` (a policy through the server
or in process).  Both return an :class:`~pipeline.runtime.episode.loop.AsyncEpisodeResult`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.latency import LatencyModel
from pipeline.runtime.episode.loop import AsyncEpisode, AsyncEpisodeResult, EpisodeSettings
from pipeline.runtime.episode.sources import OracleSource
from pipeline.runtime.settings import Runtime

LATENCY_STREAM = 0x7A7E  # the latency draws' own stream, apart from the oracle noise
_NOISE_STREAM = 0x0AC1E


def run_episode(
    scene,
    source,
    method: str,
    condition: str,
    settings: Runtime,
    seed: int,
    *,
    instruction: str = "",
    episode: EpisodeSettings | None = None,
    params: UAMParams = DEFAULT_PARAMS,
    renderer=None,
) -> AsyncEpisodeResult:
    """One episode on a compiled ``scene`` (paired across methods: same seed, same draws)."""
    takeover = settings.method(method, condition, scene.layout, params)
    rng = np.random.default_rng([seed, LATENCY_STREAM])
    latency = LatencyModel(condition, settings.config.latency, rng)
    episode = EpisodeSettings() if episode is None else episode
    episode = dataclasses.replace(episode, obs_period=settings.config.obs_period)
    ep = AsyncEpisode(
        scene,
        source,
        takeover,
        latency,
        instruction=instruction,
        skill=scene.layout.task,
        settings=episode,
        scales=settings.scales,
        params=params,
        renderer=renderer,
    )
    return ep.run()


def oracle_episode(
    scene,
    plan,
    method: str,
    condition: str,
    settings: Runtime,
    seed: int,
    *,
    slack: float = 4.0,
    instruction: str = "",
    params: UAMParams = DEFAULT_PARAMS,
) -> AsyncEpisodeResult:
    """:func:`run_episode` with the oracle source of ``plan``, timed out ``slack`` s after it."""
    noise = settings.config.oracle
    rng = None if noise.exact else np.random.default_rng([seed, _NOISE_STREAM])
    source = OracleSource(plan, noise=noise, rng=rng, scales=settings.scales)
    episode = EpisodeSettings(timeout=plan.duration + slack)
    return run_episode(
        scene,
        source,
        method,
        condition,
        settings,
        seed,
        instruction=instruction,
        episode=episode,
        params=params,
    )
