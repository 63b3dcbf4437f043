"""The episode runner: physics, controller, predicates and collisions in one loop.

Every physics step (``PHYSICS_TIMESTEP``) the runner measures the whole-body
state, asks the reference source for the current reference, runs the
whole-body controller, steps MuJoCo, advances the simulated clock and feeds
the task's success predicate and the collision monitor one snapshot of the
new state.  Nothing here reads the wall clock, so an episode is a pure
function of the model, the initial state and the references.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.mj import mujoco
from pipeline.robot.controller import WholeBodyController
from pipeline.robot.mjio import UAMInterface
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.robot.state import WholeBodyReference, WholeBodyState
from pipeline.sim.clock import SimClock

ReferenceSource = Callable[[float, WholeBodyState], WholeBodyReference]


class MuJoCoWarning(RuntimeError):
    """MuJoCo raised a warning (instability, contact overflow, bad control...)."""


@dataclass
class Trace:
    """States sampled during an episode (every ``record_every`` physics steps)."""

    t: list[float] = field(default_factory=list)
    qpos: list[np.ndarray] = field(default_factory=list)
    qvel: list[np.ndarray] = field(default_factory=list)
    act: list[np.ndarray] = field(default_factory=list)
    ctrl: list[np.ndarray] = field(default_factory=list)
    ref_pos: list[np.ndarray] = field(default_factory=list)
    grip_close: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


@dataclass
class EpisodeResult:
    success: bool
    success_time: float | None
    collision: bool
    collision_time: float | None
    collision_pair: tuple[str, str] | None
    duration: float
    reason: str
    trace: Trace


class EpisodeRunner:
    """Runs one episode on a compiled model that contains the UAM.

    ``monitors`` are objects with ``update(info)`` (the task predicate and the
    collision monitor); ``snapshot`` turns (model, data, t, grip command) into
    the ``info`` they consume.  Both are optional so the runner also drives
    robot-only models.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        params: UAMParams = DEFAULT_PARAMS,
        *,
        keyframe: int | str | None = 0,
        snapshot: Callable | None = None,
        predicate=None,
        collision_monitor=None,
        payload_mass: float = 0.0,
        record_every: int = 10,
    ) -> None:
        self.model = model
        self.params = params
        self.data = mujoco.MjData(model)
        self.uam = UAMInterface(model)
        self.controller = WholeBodyController(params, model.opt.timestep, payload_mass=payload_mass)
        self.clock = SimClock(model.opt.timestep)
        self.keyframe = keyframe
        self.snapshot = snapshot
        self.predicate = predicate
        self.collision_monitor = collision_monitor
        self.record_every = max(1, int(record_every))
        self.last_info = None
        self.reset()

    # -- state ----------------------------------------------------------------
    def reset(self) -> None:
        """Back to the keyframe (or qpos0), clock at zero."""
        if self.keyframe is None:
            mujoco.mj_resetData(self.model, self.data)
        else:
            key = self.keyframe
            kid = key if isinstance(key, int) else self.model.key(key).id
            mujoco.mj_resetDataKeyframe(self.model, self.data, kid)
        mujoco.mj_forward(self.model, self.data)
        self.clock.reset()
        self.controller.reset(self.state())
        self.trace = Trace()

    @property
    def t(self) -> float:
        return self.clock.t

    def state(self) -> WholeBodyState:
        """The measured whole-body state."""
        return self.uam.read_state(self.data)

    # -- stepping -------------------------------------------------------------
    def step(self, ref: WholeBodyReference) -> None:
        """One control + physics step towards ``ref``."""
        cmd = self.controller.compute(self.state(), ref)
        self.uam.apply(self.data, cmd)
        mujoco.mj_step(self.model, self.data)
        self.clock.tick()
        self._check_warnings()
        if self.snapshot is not None:
            info = self.snapshot(self.model, self.data, self.clock.t, ref.grip_close)
            self.last_info = info
            for monitor in (self.predicate, self.collision_monitor):
                if monitor is not None:
                    monitor.update(info)
        if self.clock.steps % self.record_every == 0:
            self.record(ref)

    def record(self, ref: WholeBodyReference) -> None:
        """Append the current state (and ``ref``) to the trace; ``step`` calls it on its grid."""
        d, tr = self.data, self.trace
        tr.t.append(self.clock.t)
        tr.qpos.append(d.qpos.copy())
        tr.qvel.append(d.qvel.copy())
        tr.act.append(d.act.copy())
        tr.ctrl.append(d.ctrl.copy())
        tr.ref_pos.append(np.asarray(ref.pos, float).copy())
        tr.grip_close.append(float(ref.grip_close))

    def _check_warnings(self) -> None:
        counts = self.data.warning.number  # one vector read: iterating the list costs 0.15 ms
        if counts.any():
            names = [mujoco.mjtWarning(i).name for i in np.flatnonzero(counts)]
            raise MuJoCoWarning(f"MuJoCo warning {', '.join(names)} at t={self.clock.t:.3f}s")

    def run(
        self,
        source: ReferenceSource,
        duration: float,
        *,
        stop_on_success: bool = False,
        stop_on_collision: bool = False,
        progress: Callable[[float], None] | None = None,
    ) -> EpisodeResult:
        """Step until ``duration`` simulated seconds (or success/collision)."""
        n = round(duration / self.clock.dt)
        for _ in range(n):
            self.step(source(self.clock.t, self.state()))
            if stop_on_success and self._success():
                break
            if stop_on_collision and self._collided():
                break
            if progress is not None and self.clock.steps % 250 == 0:
                progress(self.clock.t)
        return self.result()

    def _success(self) -> bool:
        return bool(self.predicate is not None and self.predicate.success)

    def _collided(self) -> bool:
        return bool(self.collision_monitor is not None and self.collision_monitor.collided)

    def result(self) -> EpisodeResult:
        cm, pred = self.collision_monitor, self.predicate
        collided = self._collided()
        success = self._success() and not collided
        if pred is None:
            reason = "no predicate"
        elif collided:
            reason = f"collision {cm.first_pair} at t={cm.first_time:.3f}s"
        else:
            reason = "success" if success else pred.reason()
        return EpisodeResult(
            success=success,
            success_time=getattr(pred, "success_time", None),
            collision=collided,
            collision_time=getattr(cm, "first_time", None) if collided else None,
            collision_pair=getattr(cm, "first_pair", None) if collided else None,
            duration=self.clock.t,
            reason=reason,
            trace=self.trace,
        )
