"""Execute a whole-body expert plan in MuJoCo and judge the rollout (paper, Sec. IV).

"A whole-body planner generates coordinated aerial-base, arm, and gripper
references ..., retaining feasible rollouts as expert behaviors": the plan
(:class:`~pipeline.expert.wholebody.WholeBodyPlan`) is sampled once at the
physics step and fed to the episode runner of :func:`scene_runner` (whole-
body controller, success predicate, collision monitor).  The controller's
payload feed-forward follows the plan's payload changes (the grasped
object's mass from the lift on, zero after a release).  The episode stops
on the first unintended contact, a MuJoCo warning, or after the plan plus a
settle time (capped by the skill's time limit); the rollout is *kept* only
if the predicate held without collision, otherwise it is rejected with one
of the reasons of :func:`classify`.

With ``ExecutionOptions.perturb`` > 0 the execution is perturbed DART-style
(:class:`Perturbation`): during the approach phase the controller tracks the
plan plus a smooth seeded offset of the base position (peak ``perturb`` m,
faded in at the start and out over the last ``ramp`` s of the approach), while
the recorded references stay the clean plan's.  The recorded states then
leave the plan and the targets lead back to it, so the dataset holds the
corrections a policy needs once its own errors take it off the plan.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.expert.wholebody import WholeBodyPlan
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.robot.state import WholeBodyReference
from pipeline.scene.compiler import CompiledScene
from pipeline.sim.episode import scene_runner
from pipeline.sim.runner import EpisodeResult, MuJoCoWarning
from pipeline.tasks.skills import skill_spec

KEPT = "kept"
KINDS = ("kept", "collision", "predicate", "planning", "mujoco_warning")
REF_KEYS = ("pos", "vel", "acc", "jerk", "yaw", "yaw_rate", "theta", "theta_dot", "grip")


@dataclass(frozen=True)
class ExecutionOptions:
    """How a plan is run: settle time after it, recording rate, stopping rules."""

    settle: float = 0.5  # s held at the final reference after the plan ends
    record_every: int = 25  # physics steps between recorded states (50 ms: 0.25 s windows on it)
    stop_on_collision: bool = True
    stop_after_success: float | None = None  # s after success to stop (None: run the plan)
    timeout: float | None = None  # s; default the skill's time limit
    perturb: float = 0.0  # m, peak base-position offset tracked during the approach (DART)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.perturb) and self.perturb >= 0):
            raise ValueError(f"ExecutionOptions.perturb must be >= 0, got {self.perturb!r}")
        if not (math.isfinite(self.settle) and self.settle >= 0):
            raise ValueError(f"ExecutionOptions.settle must be >= 0, got {self.settle!r}")
        if not (isinstance(self.record_every, int) and self.record_every >= 1):
            raise ValueError(f"ExecutionOptions.record_every must be >= 1, got {self.record_every}")
        for name in ("stop_after_success", "timeout"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"ExecutionOptions.{name} must be >= 0 or None, got {v!r}")


@dataclass(frozen=True)
class Outcome:
    """Kept or rejected, with a detailed ``reason`` and a coarse ``key`` for counting."""

    kind: str  # one of KINDS
    reason: str
    key: str

    @property
    def kept(self) -> bool:
        return self.kind == KEPT


def coarse_reason(text: str) -> str:
    """Counting key: numbers and instance indices removed (``bottle_1`` -> ``bottle``)."""
    text = re.sub(r"\s*(at )?t=[-+0-9.e]+s?", "", text)
    text = re.sub(r"_\d+\b", "", text)
    return re.sub(r"\s+", " ", re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", text)).strip(" :,")


def classify(
    result: EpisodeResult | None = None,
    *,
    planning_error: str | None = None,
    warning: str | None = None,
) -> Outcome:
    """Kept, or rejected by collision / predicate / planning / MuJoCo warning."""
    if planning_error is not None:
        reason = f"planning failed: {planning_error}"
        return Outcome("planning", reason, coarse_reason(reason.split(";")[0]))
    if warning is not None:
        reason = warning if warning.startswith("MuJoCo warning") else f"MuJoCo warning: {warning}"
        return Outcome("mujoco_warning", reason, coarse_reason(reason))
    if result is None:
        raise ValueError("classify needs an episode result, a planning error or a warning")
    if result.collision:
        a, b = result.collision_pair
        reason = f"collision with {a} - {b} at t={result.collision_time:.2f}s"
        return Outcome("collision", reason, coarse_reason(f"collision with {a} - {b}"))
    if not result.success:
        reason = f"predicate not met: {result.reason}"
        return Outcome("predicate", reason, coarse_reason(reason))
    return Outcome(KEPT, KEPT, KEPT)


@dataclass(eq=False)
class Rollout:
    """An executed plan: outcome, runner result, recorded arrays and captured frames."""

    outcome: Outcome
    result: EpisodeResult
    arrays: dict[str, np.ndarray]
    captures: list[tuple[float, object]] = field(default_factory=list)

    @property
    def kept(self) -> bool:
        return self.outcome.kept


class _TableSource:
    """The plan sampled at the physics step: a constant-time reference source."""

    def __init__(
        self, plan: WholeBodyPlan, dt: float, until: float, perturbation: Perturbation | None = None
    ) -> None:
        self.dt = dt
        self.table = plan.sample_times(np.arange(round(until / dt) + 2) * dt)  # the clean plan
        self.n = self.table["t"].size
        self.tracked = (
            self.table if perturbation is None else _perturbed(self.table, perturbation, dt)
        )

    def index(self, t: float) -> int:
        return min(round(t / self.dt), self.n - 1)

    def __call__(self, t: float, state=None) -> WholeBodyReference:
        k, s = self.index(t), self.tracked
        return WholeBodyReference(
            s["pos"][k],
            s["vel"][k],
            s["acc"][k],
            s["jerk"][k],
            float(s["yaw"][k]),
            float(s["yaw_rate"][k]),
            s["theta"][k],
            s["theta_dot"][k],
            float(s["grip"][k]),
        )


@dataclass(frozen=True, eq=False)
class Perturbation:
    """A smooth base-position offset over the plan's approach phase, on the physics grid.

    Per axis, the sum of ``waves`` sinusoids with frequencies drawn in
    ``band`` Hz and random phases, scaled so its peak is at most ``amplitude``;
    times a smoothstep gate that rises over the first ``ramp`` s of the
    approach and falls to zero over its last ``ramp`` s (zero everywhere else,
    so contact and release run on the clean plan).  ``offset(t)`` gives the
    offset (m, per axis) at the times ``t``.
    """

    amplitude: float
    t_end: float  # s, end of the approach phase
    rng: np.random.Generator
    ramp: float = 1.0
    waves: int = 3
    band: tuple[float, float] = (0.15, 0.5)

    def __post_init__(self) -> None:
        freq = self.rng.uniform(*self.band, (self.waves, 3))
        phase = self.rng.uniform(0.0, 2 * math.pi, (self.waves, 3))
        object.__setattr__(self, "_freq", freq)
        object.__setattr__(self, "_phase", phase)

    def gate(self, t) -> np.ndarray:
        t = np.asarray(t, float)
        r = min(self.ramp, 0.5 * self.t_end) if self.t_end > 0 else 1.0
        x = np.clip(np.minimum(t, self.t_end - t) / r, 0.0, 1.0)
        return x * x * (3.0 - 2.0 * x)

    def offset(self, t) -> np.ndarray:
        """(n, 3) offsets at times ``t`` (n,)."""
        t = np.asarray(t, float)
        w = np.sin(2 * math.pi * self._freq[None] * t[:, None, None] + self._phase[None])
        return self.amplitude / self.waves * w.sum(1) * self.gate(t)[:, None]


def _perturbed(table: dict[str, np.ndarray], pert: Perturbation, dt: float) -> dict:
    """The reference table with the perturbation's offset (and its derivatives) added."""
    off = pert.offset(table["t"])
    vel = np.gradient(off, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    jerk = np.gradient(acc, dt, axis=0)
    out = dict(table)
    for k, d in (("pos", off), ("vel", vel), ("acc", acc), ("jerk", jerk)):
        out[k] = table[k] + d
    return out


def _horizon(plan: WholeBodyPlan, opt: ExecutionOptions) -> float:
    limit = skill_spec(plan.skill).time_limit if opt.timeout is None else opt.timeout
    return min(plan.duration + opt.settle, limit)


def _recorded(runner, source: _TableSource, plan: WholeBodyPlan) -> dict[str, np.ndarray]:
    tr = runner.trace.arrays()
    idx = np.array([source.index(t) for t in tr["t"]], dtype=int)
    out = {k: tr[k] for k in ("t", "qpos", "qvel", "act", "ctrl")}
    uam = runner.uam  # the robot's own columns, so the dataset needs no MuJoCo model
    qa, va = uam.base_qadr, uam.base_vadr
    out["base_pos"], out["base_quat"] = tr["qpos"][:, qa : qa + 3], tr["qpos"][:, qa + 3 : qa + 7]
    out["base_vel"], out["base_omega"] = tr["qvel"][:, va : va + 3], tr["qvel"][:, va + 3 : va + 6]
    out["theta"], out["theta_dot"] = tr["qpos"][:, uam.arm_qadr], tr["qvel"][:, uam.arm_vadr]
    out.update({f"ref_{k}": source.table[k][idx] for k in REF_KEYS})
    out.update({f"plan_{k}": v for k, v in plan.arrays().items()})
    return out


def _stop(runner, opt: ExecutionOptions) -> bool:
    if opt.stop_on_collision and runner.collision_monitor.collided:
        return True
    pred = runner.predicate
    if opt.stop_after_success is None or not pred.success:
        return False
    return runner.t >= pred.success_time + opt.stop_after_success


def execute_plan(
    scene: CompiledScene,
    plan: WholeBodyPlan,
    options: ExecutionOptions | None = None,
    params: UAMParams = DEFAULT_PARAMS,
    *,
    capture: Callable | None = None,
    capture_times: Sequence[float] = (),
    rng: np.random.Generator | None = None,
) -> Rollout:
    """Run ``plan`` on ``scene`` and classify the rollout (module doc).

    ``capture(data)`` is called at each of ``capture_times`` (simulated s),
    e.g. a renderer; its results come back in ``Rollout.captures``.  ``rng``
    draws the perturbation (needed when ``options.perturb`` > 0).
    """
    opt = ExecutionOptions() if options is None else options
    if opt.perturb > 0 and rng is None:
        raise ValueError("execute_plan: a perturbed execution needs an explicit rng")
    runner = scene_runner(scene, params, skill=plan.skill, record_every=opt.record_every)
    dt, horizon = runner.clock.dt, _horizon(plan, opt)
    pert = None
    if opt.perturb > 0:
        approach = plan.phases[0]
        pert = Perturbation(opt.perturb, approach.t0 + approach.duration, rng)
    source = _TableSource(plan, dt, horizon, pert)
    ctrl = runner.controller
    for t, mass in plan.payload:
        runner.clock.schedule(t, lambda _now, m=mass: setattr(ctrl, "payload_mass", m))
    captures: list[tuple[float, object]] = []
    for t in capture_times if capture is not None else ():
        runner.clock.schedule(t, lambda now: captures.append((now, capture(runner.data))))
    runner.record(source(0.0))  # the record grid starts at t = 0 (the first window)
    warning = None
    try:
        for _ in range(round(horizon / dt)):
            runner.step(source(runner.t))
            if _stop(runner, opt):
                break
    except MuJoCoWarning as exc:
        warning = str(exc)
    result = runner.result()
    outcome = classify(result, warning=warning)
    return Rollout(outcome, result, _recorded(runner, source, plan), captures)
