"""One closed-loop episode with asynchronous chunks on the simulated clock (paper, Sec. V, VII-C).

The MuJoCo episode runner (:func:`pipeline.sim.episode.scene_runner`: physics,
whole-body controller, task predicate, collision monitor) steps at 500 Hz;
on its :class:`~pipeline.sim.clock.SimClock`:

* at ``t_o`` an observation is taken and the chunk source answers it; the
  chunk arrives at ``t_r = t_o + latency`` (:class:`.latency.LatencyModel`);
* on arrival the method's takeover (MPAR, nominal-time or RTC-Direct)
  decides; an accepted trajectory is scheduled on the :class:`CommandStream`
  from its handoff time ``t_h`` (the committed one stays active until then),
  a rejected chunk leaves the stream as it is; the next observation is taken
  at once, or ``obs_period`` after the previous one if that is later (at most
  one chunk in flight, at most 4 inferences per second by default);
* at ``t_h`` the measured state gives the post-hoc phase ``s*_h`` of eq. 4;
* under C3 the reference the controller receives is frozen for 250 ms once;
* a source that ``needs_images`` (the trained policy) gets the base and wrist
  camera images of the observed state from the episode's ``renderer``.

The controller's payload feed-forward follows the gripper command (the
target's mass from ``payload_delay`` after a close, zero on opening).

With a ``monitor`` (:class:`~.detect.FailureMonitor`) every physics step's onboard signals
(:class:`~pipeline.sim.onboard.OnboardSignals`, under the reference's grip command) are fed
to it after the step; its detections end up in the result, and nothing else changes: the
signals are read from the state, never written.  Only a detection of a kind in
``stop_on`` (the mission executor's recovery) ends the episode there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.constants import GRIPPER_CLOSE_THRESHOLD
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.latency import EXTRA_LATENCY, LatencyModel
from pipeline.runtime.episode.metrics import (
    ChunkRecord,
    EpisodeMetrics,
    HandoffRecord,
    arc_split,
    episode_metrics,
)
from pipeline.runtime.episode.sources import ChunkRequest, handoff_state
from pipeline.runtime.realization.mpar import MeasuredState, post_hoc_phase
from pipeline.runtime.realization.path import DEFAULT_SCALES, DisagreementScales
from pipeline.runtime.realization.trajectory import HoldTrajectory
from pipeline.sim.episode import scene_runner
from pipeline.sim.onboard import OnboardExtractor
from pipeline.sim.runner import EpisodeResult, MuJoCoWarning


class CommandStream:
    """Committed trajectories by start time; ``command(t)`` reads the one active at t."""

    def __init__(self, first) -> None:
        self.items = [first]

    def add(self, traj) -> None:
        self.items = [tr for tr in self.items if tr.t_start < traj.t_start] + [traj]

    def active(self, t: float):
        for tr in reversed(self.items):
            if tr.t_start <= t + 1e-12:
                return tr
        return self.items[0]

    def command(self, t: float):
        return self.active(t).command(t)

    @property
    def t_end(self) -> float:
        return self.items[-1].t_end


@dataclass(frozen=True)
class EpisodeSettings:
    """Stopping rules and the payload model of an asynchronous episode."""

    timeout: float = 30.0  # s of simulated time
    stop_after_success: float = 0.5  # s
    payload_delay: float = 0.6  # s after a close command before the payload feed-forward
    record_every: int = 25  # physics steps between recorded states
    obs_period: float = 0.25  # s, the least time between two observations (inference rate)


@dataclass
class AsyncEpisodeResult:
    """Outcome, per-chunk and per-handoff records and the episode's mechanism metrics."""

    method: str
    condition: str
    result: EpisodeResult
    handoffs: list[HandoffRecord]
    chunks: list[ChunkRecord]
    arcs: list[tuple[float, float]]
    metrics: EpisodeMetrics
    hold: tuple[float, float] | None
    warning: str | None = None
    # every record_every steps: t, base "pos", "tcp" (world) and commanded "grip" (plots,
    # the failure analysis' closest approach)
    trajectory: dict = field(default_factory=dict)
    detections: list = field(default_factory=list)  # the monitor's, in time order (detect.py)

    @property
    def success(self) -> bool:
        return bool(self.result.success) and self.warning is None


def _hold_of(runner, closed: bool) -> HoldTrajectory:
    """Hover where the episode starts, the gripper commanded as it starts (closed if holding)."""
    s = runner.state()
    return HoldTrajectory(s.pos.copy(), s.yaw, s.theta.copy(), 1.0 if closed else 0.0)


class AsyncEpisode:
    """Run one episode of ``source`` through ``takeover`` under ``latency`` (module doc)."""

    def __init__(
        self,
        scene,
        source,
        takeover,
        latency: LatencyModel,
        *,
        instruction: str = "",
        skill: str | None = None,
        settings: EpisodeSettings = EpisodeSettings(),
        scales: DisagreementScales = DEFAULT_SCALES,
        params: UAMParams = DEFAULT_PARAMS,
        renderer=None,
        runner=None,
        layout=None,
        monitor=None,
        stop_on: tuple[str, ...] = (),
    ) -> None:
        """``runner``: go on with an existing episode runner (a mission's, from its current
        time and state, its predicate and collision monitor as set); ``layout``: the view
        the episode's target and held object come from (default ``scene.layout``);
        ``monitor``: a failure monitor fed every step's onboard signals (module doc);
        ``stop_on``: detection kinds that end the episode (a retry follows; none by default)."""
        self.scene, self.source, self.takeover, self.latency = scene, source, takeover, latency
        if getattr(source, "needs_images", False) and renderer is None:
            raise ValueError(f"{type(source).__name__} needs camera images: pass a renderer")
        self.renderer = renderer
        self.instruction, self.settings, self.scales = instruction, settings, scales
        if runner is None:
            runner = scene_runner(scene, params, skill=skill, record_every=settings.record_every)
        self.runner = runner
        self.t0 = runner.t
        self.monitor, self.stop_on = monitor, frozenset(stop_on)
        self._signals = OnboardExtractor(runner.model) if monitor is not None else None
        layout = scene.layout if layout is None else layout
        grasped = layout.held_id or layout.target_id  # what the gripper holds when closed
        self.target_mass = layout.asset(grasped).mass if grasped else 0.0
        self.stream = CommandStream(_hold_of(self.runner, layout.held_id is not None))
        self.handoffs: list[HandoffRecord] = []
        self.chunks: list[ChunkRecord] = []
        self.arcs: list[tuple[float, float]] = []
        self._held_ref = None
        self._grip_closed = layout.held_id is not None  # scene_runner set its payload
        self._ended = False  # after run(), events still on a shared runner's clock are void
        # set by an observer on the clock (the aggregation recorder) to end the episode
        self.stop_reason: str | None = None
        if self._grip_closed:
            runner.controller.payload_mass = self.target_mass

    # -- events on the simulated clock ---------------------------------------------
    def _measured(self) -> MeasuredState:
        r = self.runner
        va = r.uam.base_vadr
        return MeasuredState(handoff_state(r.state()), r.data.qacc[va : va + 3].copy())

    def _observe(self, now: float) -> None:
        if self._ended:
            return
        state = self.runner.state()
        prefix, p_len, s_len = None, 0, 0
        if hasattr(self.takeover, "prefix"):
            prefix, p_len, s_len = self.takeover.prefix(self.stream, now)
        images = self.renderer.render(self.runner.data) if self.renderer is not None else None
        request = ChunkRequest(now, state, self.instruction, prefix, p_len, s_len, images)
        reply = self.source.infer(request)
        obs_state = handoff_state(state)
        delay = self.latency.latency(reply.infer_s)
        self.runner.clock.schedule(
            now + delay, lambda t, rp=reply, t_o=now, x=obs_state: self._arrive(t, rp, t_o, x)
        )

    def _arrive(self, now: float, reply, t_o: float, obs_state) -> None:
        if self._ended:
            return
        kw = {"obs_state": obs_state} if hasattr(self.takeover, "prefix") else {}
        res = self.takeover(reply.chunk, t_o, now, self._measured(), self.stream, **kw)
        chunk = reply.chunk
        reach = float(np.linalg.norm(np.asarray(chunk.pos)[-1] - obs_state.pos))
        grip = tuple(round(float(g), 3) for g in np.asarray(chunk.grip))
        self.chunks.append(
            ChunkRecord(
                t_o,
                now,
                res.accepted,
                res.reason,
                res.realize_ms,
                res.unsafe,
                res.iterations,
                grip,
                reach,
            )
        )
        if res.accepted:
            self.stream.add(res.trajectory)
            self.runner.clock.schedule(res.t_h, lambda t, r=res, t_r=now: self._handoff(t, r, t_r))
        t_next = t_o + self.settings.obs_period
        if now + 1e-9 >= t_next:
            self._observe(now)
        else:  # the policy is asked at most every obs_period
            self.runner.clock.schedule(t_next, self._observe)

    def _handoff(self, now: float, res, t_r: float) -> None:
        if self._ended:
            return
        measured = handoff_state(self.runner.state())
        s_star = post_hoc_phase(res.path, measured, self.scales, prefer=res.s_nom)
        projected = bool(res.alignment is not None and res.alignment.accepted)
        rec = HandoffRecord(res.path.t_obs, t_r, now, res.s_nom, res.s_tilde, s_star, projected)
        self.handoffs.append(rec)
        self.arcs.append(arc_split(res.path, s_star, res.s_tilde))

    # -- the loop -------------------------------------------------------------------
    def _reference(self, t: float):
        if self.latency.held(t):
            if self._held_ref is None:
                self._held_ref = self.stream.command(t).reference()
            return self._held_ref
        self._held_ref = None
        return self.stream.command(t).reference()

    def _payload(self, ref) -> None:
        closed = ref.grip_close > GRIPPER_CLOSE_THRESHOLD
        ctrl, clock = self.runner.controller, self.runner.clock
        if closed and not self._grip_closed:
            clock.schedule_in(self.settings.payload_delay, self._payload_on)
        elif not closed and self._grip_closed:
            ctrl.payload_mass = 0.0
        self._grip_closed = closed

    def _payload_on(self, _now: float) -> None:
        if self._grip_closed and not self._ended:
            self.runner.controller.payload_mass = self.target_mass

    def run(self) -> AsyncEpisodeResult:
        r, st = self.runner, self.settings
        self._observe(r.t)
        warning = None
        n = round(st.timeout / r.clock.dt)
        base_t, base_p, tcp_p, grip = [], [], [], []
        try:
            for i in range(n):
                ref = self._reference(r.t)
                self._payload(ref)
                r.step(ref)
                if self.monitor is not None:
                    for d in self.monitor.update(self._signals(r.data, r.t, ref.grip_close)):
                        if d.kind in self.stop_on and self.stop_reason is None:
                            self.stop_reason = f"detected {d.kind}: {d.message}"
                if i % st.record_every == 0:
                    base_t.append(r.t)
                    base_p.append(r.state().pos.copy())
                    tcp_p.append(r.uam.tcp_pos(r.data))
                    grip.append(float(ref.grip_close))
                if r.collision_monitor is not None and r.collision_monitor.collided:
                    break
                if self.stop_reason is not None:
                    break
                pred = r.predicate
                done = pred is not None and pred.success
                if done and r.t >= pred.success_time + st.stop_after_success:
                    break
        except MuJoCoWarning as exc:
            warning = str(exc)
        self._ended = True  # its pending observations and arrivals end with it
        result = r.result()
        metrics = episode_metrics(self.handoffs, self.chunks, self.arcs)
        metrics.collisions = int(result.collision)
        return AsyncEpisodeResult(
            self.takeover.name,
            self.latency.condition,
            result,
            self.handoffs,
            self.chunks,
            self.arcs,
            metrics,
            self.latency.hold,
            warning,
            {
                "t": np.asarray(base_t),
                "pos": np.asarray(base_p),
                "tcp": np.asarray(tcp_p),
                "grip": np.asarray(grip),
            },
            list(self.monitor.detections) if self.monitor is not None else [],
        )


def expected_latency(settings, condition: str) -> float:
    """The latency RTC-Direct plans its inference delay for: median native plus the condition's."""
    return float(settings.native_median + EXTRA_LATENCY[condition])
