"""Run one local skill in simulation: scene + chunk source + method + latency condition.

The one entry the runtime console command, the benchmark and the evaluate
stage share: :func:`oracle_episode` plans the expert for a layout and drives
the episode with the oracle chunk source; :func:`run_episode` takes any
:class:`~pipeline.runtime.episode.sources.ChunkSource` (a policy through the server
or in process).  Both return an :class:`~pipeline.runtime.episode.loop.AsyncEpisodeResult`;
:func:`local_episode` is the episode before it runs (so a caller can put events on its
clock, as the failure-detection tests and benchmark do).

Both watch the episode with the failure monitor (:mod:`.detectors`) of the layout's skill,
its time budget the episode's timeout; its detections are recorded in the result and change
nothing else (``detection=None`` runs without one).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.detect import (
    DEFAULT_THRESHOLDS,
    DetectionThresholds,
    expectation_of,
)
from pipeline.runtime.episode.detectors import failure_monitor
from pipeline.runtime.episode.latency import LatencyModel
from pipeline.runtime.episode.loop import AsyncEpisode, AsyncEpisodeResult, EpisodeSettings
from pipeline.runtime.episode.sources import OracleSource
from pipeline.runtime.settings import Runtime

LATENCY_STREAM = 0x7A7E  # the latency draws' own stream, apart from the oracle noise
_NOISE_STREAM = 0x0AC1E


def local_episode(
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
    detection: DetectionThresholds | None = DEFAULT_THRESHOLDS,
) -> AsyncEpisode:
    """The episode :func:`run_episode` runs, not yet run."""
    takeover = settings.method(method, condition, scene.layout, params)
    rng = np.random.default_rng([seed, LATENCY_STREAM])
    latency = LatencyModel(condition, settings.config.latency, rng)
    episode = EpisodeSettings() if episode is None else episode
    episode = dataclasses.replace(episode, obs_period=settings.config.obs_period)
    monitor = None
    if detection is not None:
        expect = expectation_of(scene.layout, 0.0, episode.timeout)
        monitor = failure_monitor(expect, detection, params)
    return AsyncEpisode(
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
        monitor=monitor,
    )


def run_episode(
    scene, source, method: str, condition: str, settings: Runtime, seed: int, **options
) -> AsyncEpisodeResult:
    """One episode on a compiled ``scene`` (paired across methods: same seed, same draws);
    ``options``: :func:`local_episode`'s keywords."""
    return local_episode(scene, source, method, condition, settings, seed, **options).run()


def oracle_source(plan, settings: Runtime, seed: int) -> OracleSource:
    """The oracle chunk source of ``plan`` (its noise, if any, seeded by ``seed``)."""
    noise = settings.config.oracle
    rng = None if noise.exact else np.random.default_rng([seed, _NOISE_STREAM])
    return OracleSource(plan, noise=noise, rng=rng, scales=settings.scales)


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
    detection: DetectionThresholds | None = DEFAULT_THRESHOLDS,
) -> AsyncEpisodeResult:
    """:func:`run_episode` with the oracle source of ``plan``, timed out ``slack`` s after it."""
    episode = EpisodeSettings(timeout=plan.duration + slack)
    return run_episode(
        scene,
        oracle_source(plan, settings, seed),
        method,
        condition,
        settings,
        seed,
        instruction=instruction,
        episode=episode,
        params=params,
        detection=detection,
    )
