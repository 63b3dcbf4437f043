"""The deterministic mission executor of Algorithm 1 (paper, Sec. VI) on one MuJoCo run.

A :class:`MissionExecutor` takes a compiled mission scene (:mod:`.mission_scene`), its Scene Graph
and a :class:`~pipeline.scenegraph.language.plan.MissionPlan` and runs the plan as a state machine
on one :class:`~pipeline.sim.runner.EpisodeRunner` (one physics state from the first step to the
last, a collision monitor over all of it):

1. *Audit* (GroundAndFilter's grounding, before motion): every distinct target reference of the plan
   is resolved; the full system needs exactly one match
   (:func:`~pipeline.scenegraph.language.resolver.resolve_unique`), ``-G`` takes the category alone
   and picks among its instances with the mission's seeded generator. With ``expected`` instances
   (the evaluator's truth) a wrong instance is a grounding failure too; any failure rejects the
   mission before motion.
2. *Navigate*: the candidate handoff set H* of the coming skill
   (:func:`~pipeline.scenegraph.navigation.regions.interaction_candidates` from the measured state;
   ``-H``: the nominal point only), TopologySearch
   (:func:`~pipeline.scenegraph.navigation.routing.route`; ``-R``:
   :func:`~pipeline.scenegraph.navigation.routing.straight_route`), AssembleCorridor + the corridor
   MINCO (:func:`~pipeline.scenegraph.navigation.routing.plan_transfer`), ExecuteTransfer
   (:class:`~pipeline.scenegraph.navigation.transfer.TransferReference` flown in MuJoCo),
   VerifyHandoff (:func:`~pipeline.scenegraph.navigation.transfer.verify_handoff`).  No candidate,
   no route, an infeasible transfer or a rejected handoff is a TransferFailure and ends the mission.
3. *ExecuteVLA*: the skill's success predicate is installed on the runner
   (:func:`~.mission_scene.step_layout`), a chunk source comes from the
   ``skills`` factory (:class:`~.oracle_skills.OracleSkills`: the expert planned from the
   handoff; the trained policy in the evaluate stage) and the runtime's
   :class:`~pipeline.runtime.episode.loop.AsyncEpisode` runs it through MPAR (or
   the method configured) on the same runner.  The milestone is what the
   predicate saw in the simulator.  After a failed skill the plan goes on
   while the run is safe (``continue_after_failure``), as the paper does.
   A failure monitor (:func:`~pipeline.runtime.episode.detectors.failure_monitor`,
   ``detection`` thresholds) watches the skill's onboard signals against what the Scene
   Graph says of it (the planned layout's object width and goal, the skill's timeout as its
   budget); its detections go into the ``local`` record and decide nothing.
4. *Recover*: from below the handoff's height (a local skill that ended
   low, e.g. a failed grasp hovering over its table) it first climbs
   straight up to that height with the arm as it is, so the gripper does not
   sweep the support; then ``retreat`` flies back to the last handoff with the arm in
   the carry (holding) or hover pose and on to the nearest point well inside a
   free-space cell (:func:`free_point`; the next route then starts in a cell,
   not through an approach box grown for another skill's arm); ``rehover``
   returns to the handoff with its arm.

Collisions, MuJoCo warnings and the loss of a held object (farther than
``payload_radius`` from the tool point during a transfer or recovery) end the
mission.  The outcome is a :class:`~.outcome.MissionResult`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from pipeline.config.runtime_schema import RecoveryConfig
from pipeline.planning.bounds import BaseBounds
from pipeline.planning.ik import RestPose
from pipeline.robot.model import HOVER_ARM
from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.detect import (
    DEFAULT_THRESHOLDS,
    DROPPED_PAYLOAD,
    MISSED_GRASP,
    STALLED,
    DetectionThresholds,
    expectation_of,
)
from pipeline.runtime.episode.detectors import failure_monitor
from pipeline.runtime.episode.latency import LatencyModel
from pipeline.runtime.episode.loop import AsyncEpisode, EpisodeSettings
from pipeline.runtime.settings import Runtime
from pipeline.scene.layout import SceneLayout, UAMInitialState
from pipeline.scenegraph.graph.codec import change_json
from pipeline.scenegraph.graph.model import SceneGraph
from pipeline.scenegraph.language.plan import ExecuteVLA, MissionPlan, Navigate, Recover
from pipeline.scenegraph.language.resolver import GroundingError, category_matches, resolve_unique
from pipeline.scenegraph.mission.mission_scene import step_layout
from pipeline.scenegraph.mission.oracle_skills import SkillUnavailable
from pipeline.scenegraph.mission.outcome import MissionResult, StageRecord, check_ablation
from pipeline.scenegraph.mission.recovery import lost_target, reobserve, retry_blocked
from pipeline.scenegraph.navigation.regions import graph_layout, interaction_candidates
from pipeline.scenegraph.navigation.retreat import free_point, recover_legs
from pipeline.scenegraph.navigation.routing import (
    RouteSettings,
    RoutingError,
    plan_transfer,
    route,
    straight_route,
)
from pipeline.scenegraph.navigation.transfer import (
    FlightLog,
    HandoffTolerance,
    PoseMove,
    TransferReference,
    collided,
    fly,
    verify_handoff,
    yaw_window,
)
from pipeline.sim.runner import EpisodeRunner
from pipeline.tasks.contacts import StepInfoExtractor
from pipeline.tasks.monitors import build_collision_monitor, build_predicate
from pipeline.tasks.skills import skill_spec

CARRY_ARM = (0.5, math.pi / 2 - 0.5, 0.0)  # the arm while holding (as regions.graph_layout)
_G_STREAM, _LATENCY_STREAM, _NOISE_STREAM = 0x6A, 0x7A7E, 0x0AC1E
_LOOK_STREAM = 0x100C  # the re-observation's depth noise
STOP_ON = (MISSED_GRASP, DROPPED_PAYLOAD, STALLED)  # with recovery, end the attempt there


@dataclass(frozen=True)
class ExecutorSettings:
    """The executor's switches (ablation), the runtime method and its tolerances."""

    ablation: str | None = None  # None (full), "-G", "-R", "-H"
    method: str = "mpar"
    condition: str = "C0"
    tolerance: HandoffTolerance = field(default_factory=HandoffTolerance)
    transfer_v_max: float = 1.0  # m/s
    transfer_a_max: float = 1.5  # m/s^2
    route: RouteSettings = field(default_factory=RouteSettings)
    continue_after_failure: bool = True
    payload_radius: float = 0.2  # m, a held object farther from the tool point is lost
    record_every: int = 25  # physics steps between recorded states
    retreat_inset: float = 0.15  # m inside a free-space cell where a retreat ends
    retreat_reach: float = 1.0  # m, the farthest a retreat goes from the handoff for one
    detection: DetectionThresholds | None = DEFAULT_THRESHOLDS  # None: no failure monitor
    recovery: RecoveryConfig | None = None  # None: the paper's executor (no retry)

    def __post_init__(self) -> None:
        check_ablation(self.ablation)
        if self.transfer_v_max <= 0 or self.transfer_a_max <= 0:
            raise ValueError("ExecutorSettings: transfer_v_max and transfer_a_max must be > 0")
        if self.payload_radius <= 0:
            raise ValueError("ExecutorSettings.payload_radius must be > 0")
        if self.recovery is not None and self.detection is None:
            raise ValueError("ExecutorSettings: recovery needs the failure monitor (detection)")


def _stream(seed: int, stream: int, step: int, attempt: int) -> list[int]:
    """A skill's random stream; a retry's own (the first try's is the paper executor's)."""
    return [int(seed), stream, step] + ([attempt] if attempt > 1 else [])


def _nth(attempt: int) -> dict:
    return {"attempt": attempt} if attempt > 1 else {}


def _pose(state) -> RestPose:
    return RestPose(state.pos, state.yaw, state.theta)


def route_info(r, cands, purpose: str, step: int) -> dict:
    """The JSON record of route ``r`` to the candidates ``cands`` (a MissionResult's route)."""
    return {
        "kind": r.kind,
        "cells": list(r.cells),
        "points": r.points.round(4).tolist(),
        "handoff": r.handoff.pos.round(4).tolist(),
        "blocked": bool(r.blocked),
        "region": [c.pos.round(4).tolist() for c in cands.candidates],
        "purpose": purpose,
        "step": step,
    }


@dataclass
class _Run:
    """The mutable state of one mission run."""

    runner: EpisodeRunner
    result: MissionResult
    graph: SceneGraph  # the executor's, then each online update's
    log: FlightLog = field(default_factory=FlightLog)
    binding: dict = field(default_factory=dict)  # Query -> node id
    handoff: RestPose | None = None
    held: str | None = None  # instance commanded held (closed gripper)

    def record(
        self, stage: str, step: int, ok: bool, reason: str, t0: float, detections=(), **details
    ):
        t = float(self.runner.t)
        rec = StageRecord(stage, step, bool(ok), reason, float(t0), t, details, list(detections))
        self.result.records.append(rec)
        return rec


class MissionExecutor:
    """Run mission plans on one compiled mission scene and its graph (module doc)."""

    def __init__(
        self,
        scene,
        graph: SceneGraph,
        runtime: Runtime,
        skills,
        settings: ExecutorSettings = ExecutorSettings(),
        params: UAMParams = DEFAULT_PARAMS,
    ) -> None:
        self.scene, self.graph, self.runtime, self.skills = scene, graph, runtime, skills
        self.settings, self.params = settings, params
        self.layout: SceneLayout = scene.layout
        self.bounds = BaseBounds.from_params(
            params, v_max=settings.transfer_v_max, a_max=settings.transfer_a_max
        )

    runner_type: type[EpisodeRunner] = EpisodeRunner  # a subclass may record more

    # -- set-up -----------------------------------------------------------------------
    def _runner(self) -> EpisodeRunner:
        lay, model = self.layout, self.scene.model
        return self.runner_type(
            model,
            self.params,
            keyframe=self.scene.init_key,
            snapshot=StepInfoExtractor(model, tuple(a.instance_id for a in lay.assets)),
            predicate=None,
            collision_monitor=build_collision_monitor(lay),
            record_every=self.settings.record_every,
        )

    def run(self, plan: MissionPlan, seed: int, expected: Mapping[str, str] | None = None):
        """Execute ``plan``; ``expected``: category -> the instance the mission means."""
        wall = time.perf_counter()
        n_exec = len(plan.executions)
        res = MissionResult(
            plan.mission,
            int(seed),
            self.settings.ablation,
            plan.instruction or "",
            plan.to_json(),
            expected_milestones=n_exec,
        )
        run = _Run(self._runner(), res, self.graph)
        run.log.add(0.0, run.runner.state().pos)
        if self._audit(plan, run, seed, expected):
            for i, step in enumerate(plan.steps):
                ok = self._step(plan, i, step, run, seed)
                if not ok:
                    break
        res.duration = float(run.runner.t)
        res.collision = collided(run.runner)
        res.warning = res.warning or run.log.warning
        res.path = {"t": run.log.t, "pos": run.log.pos}
        tr = run.runner.trace
        res.trace = {"t": np.asarray(tr.t, float), "qpos": np.asarray(tr.qpos, float)}
        res.graph_changes = [change_json(c) for c in run.graph.changes]
        res.wall_s = time.perf_counter() - wall
        return res

    def _audit(self, plan: MissionPlan, run: _Run, seed: int, expected) -> bool:
        """Ground every distinct reference before motion (module doc, 1)."""
        rng = np.random.default_rng([int(seed), _G_STREAM])
        ok_all = True
        for q in dict.fromkeys(q for _, _, q in plan.queries()):
            try:
                node = self._ground(q, rng, run.graph)
            except GroundingError as exc:
                run.record(
                    "grounding",
                    -1,
                    False,
                    f"{q.describe()}: {exc}",
                    0.0,
                    query=q.describe(),
                    kind=exc.reason,
                )
                ok_all = False
                continue
            want = (expected or {}).get(node.category)
            ok = want is None or want == node.id
            why = "the one right instance" if ok else f"{node.id}; the mission means {want}"
            run.record("grounding", -1, ok, why, 0.0, query=q.describe(), node=node.id)
            run.binding[q] = node.id
            ok_all &= ok
        if not ok_all:
            run.result.terminated = "grounding rejected before motion"
        return ok_all

    def _ground(self, q, rng, graph: SceneGraph | None = None):
        """The node ``q`` means on ``graph`` (the executor's by default)."""
        graph = self.graph if graph is None else graph
        if self.settings.ablation != "-G":
            return resolve_unique(graph, q)
        pool = [n for n in graph.objects if category_matches(q.category, n.category)]
        if not pool:
            raise GroundingError(f"no {q.category} in the scene", "none")
        return pool[int(rng.integers(len(pool)))]

    # -- steps ------------------------------------------------------------------------
    def _step(self, plan: MissionPlan, i: int, step, run: _Run, seed: int) -> bool:
        if isinstance(step, Navigate):
            return self._navigate(plan, i, step, run)
        if isinstance(step, ExecuteVLA):
            return self._execute(plan, i, step, run, seed)
        assert isinstance(step, Recover)
        return self._recover(i, step, run)

    def _nodes(self, plan: MissionPlan, i: int, step: Navigate, run: _Run):
        """(target, receptacle) node ids of the ExecuteVLA this Navigate leads to."""
        for s in plan.steps[i + 1 :]:
            if isinstance(s, ExecuteVLA) and s.skill == step.purpose:
                rec = run.binding[s.receptacle] if s.receptacle is not None else None
                return run.binding[s.target], rec
        return run.binding[step.target], None

    def _uam(self, run: _Run) -> UAMInitialState:
        s = run.runner.state()
        return UAMInitialState(tuple(s.pos), float(s.yaw), tuple(s.theta), run.held is not None)

    def _grip(self, run: _Run) -> float:
        return 1.0 if run.held is not None else 0.0

    def _navigate(self, plan: MissionPlan, i: int, step: Navigate, run: _Run, nodes=None) -> bool:
        """``nodes``: the (target, receptacle) to go to (default: of the ExecuteVLA ahead)."""
        st, t0 = self.settings, run.runner.t
        target, receptacle = nodes or self._nodes(plan, i, step, run)
        try:
            cands = interaction_candidates(
                run.graph, step.purpose, target, receptacle, uam=self._uam(run), params=self.params
            )
            if st.ablation == "-H":
                cands = cands.nominal_only()
            here = run.runner.state()
            start = cands.attach(run.graph, _pose(here))
            finder = straight_route if st.ablation == "-R" else route
            r = finder(run.graph, start, cands, st.route)
        except (RoutingError, ValueError) as exc:
            why = getattr(exc, "reason", "no_region")
            run.record("transfer", i, False, f"planning: {exc}", t0, kind=why)
            run.result.terminated = f"step {i} ({step.purpose}): no route"
            return False
        head = np.zeros((4, 3))
        head[0], head[1] = r.points[0], here.vel
        run.result.routes.append(route_info(r, cands, step.purpose, i))
        try:
            tr = plan_transfer(run.graph, head, r, self.bounds, margin=st.route.margin)
        except ValueError as exc:
            run.record("transfer", i, False, f"planning: {exc}", t0, kind="corridor")
            run.result.terminated = f"step {i} ({step.purpose}): corridor rejected"
            return False
        if not tr.ok:
            run.record(
                "transfer",
                i,
                False,
                f"infeasible transfer: {tr.feasibility}",
                t0,
                kind="infeasible",
            )
            run.result.terminated = f"step {i} ({step.purpose}): infeasible transfer"
            return False
        window = yaw_window(tr.trajectory, start.box, r.handoff.attachment.box)
        ref = TransferReference(
            tr.trajectory,
            run.runner.t,
            _pose(here),
            r.handoff.pose,
            self._grip(run),
            yaw_window=window,
        )
        flown = fly(run.runner, ref, ref.t_end, run.log, stop=self._lost(run))
        details = {"duration": ref.duration, "length": float(r.length), "route": r.kind}
        if not flown or run.result.payload_loss:
            why = self._why_stopped(run)
            run.result.nav_collision |= collided(run.runner)
            run.record("transfer", i, False, why, t0, **details)
            run.result.terminated = f"step {i} ({step.purpose}): {why}"
            return False
        run.record("transfer", i, True, "flown", t0, **details)
        t1 = run.runner.t
        check = verify_handoff(run.runner, r.handoff.pose, self._grip(run), st.tolerance, run.log)
        run.record("handoff", i, check.passed, check.reason, t1, errors=check.errors)
        if not check.passed:
            run.result.nav_collision |= collided(run.runner)
            run.result.terminated = f"step {i} ({step.purpose}): handoff rejected"
            return False
        run.handoff = r.handoff.pose
        return True

    def _lost(self, run: _Run):
        """A flight stop rule: the held object has left the gripper (payload loss)."""
        if run.held is None:
            return None
        held, radius = run.held, self.settings.payload_radius

        def stop(runner) -> bool:
            info = runner.last_info
            if info is None or runner.clock.steps % 50:
                return False
            lost = float(np.linalg.norm(info.object(held).pos - info.tcp_pos)) > radius
            run.result.payload_loss |= lost
            return lost

        return stop

    def _why_stopped(self, run: _Run) -> str:
        if collided(run.runner):
            cm = run.runner.collision_monitor
            return f"collision {cm.first_pair} at t={cm.first_time:.2f}s"
        if run.result.payload_loss:
            return "payload loss: the held object left the gripper"
        run.result.warning = run.log.warning
        return f"simulation warning: {run.log.warning}"

    def _execute(self, plan: MissionPlan, i: int, step: ExecuteVLA, run: _Run, seed: int) -> bool:
        """Run the skill; with recovery, again after a detected failure (module doc, 3)."""
        rc = self.settings.recovery
        tries = 1 if rc is None else rc.max_attempts
        for attempt in range(1, tries + 1):
            ok, safe, detections = self._attempt(i, step, run, seed, attempt)
            if ok or not safe or attempt == tries:
                break
            go_on = self._retry(plan, i, step, run, seed, attempt, detections)
            if go_on is None:  # the retry's own flight ended the mission
                run.result.milestones.append(False)
                return False
            if not go_on:
                break
        run.result.milestones.append(ok)
        return safe and (ok or self.settings.continue_after_failure)

    def _attempt(self, i: int, step: ExecuteVLA, run: _Run, seed: int, attempt: int):
        """One try of the skill: (its predicate held, the run is still safe, the detections)."""
        st, runner, t0 = self.settings, run.runner, run.runner.t
        target = run.binding[step.target]
        receptacle = run.binding[step.receptacle] if step.receptacle is not None else None
        uam = self._uam(run)
        view = step_layout(self.layout, step.skill, target, receptacle, uam)
        runner.predicate = build_predicate(view, step.skill)
        rng = np.random.default_rng(_stream(seed, _NOISE_STREAM, i, attempt))
        try:
            planned = graph_layout(run.graph, step.skill, target, receptacle, uam)
            source, timeout = self.skills(planned, step.instruction, t0, rng)
        except SkillUnavailable as exc:
            details = {"skill": step.skill, "kind": "planning", **_nth(attempt)}
            run.record("local", i, False, str(exc), t0, **details)
            return False, True, []
        monitor = None
        if st.detection is not None:
            expect = expectation_of(planned, t0, timeout)
            monitor = failure_monitor(expect, st.detection, self.params)
        # the takeover's whole-body envelope: the scene as the robot believes it once it has
        # looked again (the first layout's target pose is stale after an update)
        seen = view if run.graph.revision == 0 else planned
        takeover = self.runtime.method(st.method, st.condition, seen, self.params)
        lat_rng = np.random.default_rng(_stream(seed, _LATENCY_STREAM, i, attempt))
        latency = LatencyModel(st.condition, self.runtime.config.latency, lat_rng, t0=t0)
        episode = EpisodeSettings(
            timeout=timeout, obs_period=self.runtime.config.obs_period, record_every=st.record_every
        )
        ep = AsyncEpisode(
            self.scene,
            source,
            takeover,
            latency,
            instruction=step.instruction,
            skill=step.skill,
            settings=episode,
            scales=self.runtime.scales,
            params=self.params,
            renderer=getattr(self.skills, "renderer", None),
            runner=runner,
            layout=view,
            monitor=monitor,
            stop_on=STOP_ON if st.recovery is not None else (),
        )
        out = ep.run()
        for t, p in zip(out.trajectory["t"], out.trajectory["pos"], strict=True):
            run.log.add(t, p)
        ok = bool(out.success)
        m = out.metrics
        run.record(
            "local",
            i,
            ok,
            "success" if ok else out.warning or ep.stop_reason or out.result.reason,
            t0,
            out.detections,
            skill=step.skill,
            chunks=len(out.chunks),
            rejection=m.rejection_rate,
            phase_p50=m.phase_p50,
            phase_p95=m.phase_p95,
            **_nth(attempt),
        )
        runner.predicate = None
        spec = skill_spec(step.skill)
        if spec.predicate == "grasp":
            run.held = target if ok else None
        elif spec.predicate in ("store", "discard"):
            run.held = None
        held_mass = self.layout.asset(run.held).mass if run.held is not None else 0.0
        runner.controller.payload_mass = held_mass  # the episode's payload timer ended with it
        if out.warning:
            run.result.warning = out.warning
        if collided(runner) or out.warning:
            run.result.terminated = f"step {i} ({step.skill}): unsafe"
            return ok, False, out.detections
        return ok, True, out.detections

    def _retry(self, plan, i: int, step: ExecuteVLA, run: _Run, seed: int, attempt: int, found):
        """Recover, re-observe, re-ground and fly to a new handoff before try ``attempt + 1``
        (:mod:`.recovery`): True to try again, False not to (recorded why), None when a
        flight ended the mission."""
        rc, t0 = self.settings.recovery, run.runner.t
        trigger = min(found, key=lambda d: d.t).kind if found else None
        info = {"skill": step.skill, "attempt": attempt + 1, "trigger": trigger}
        why = retry_blocked(found, skill_spec(step.skill).target_held)
        if why is not None:
            run.record("retry", i, False, why, t0, **info)
            return False
        if not self._recover(i, Recover("retreat"), run, keep_arm=True):
            return None
        if rc.online_update:
            look = np.random.default_rng(_stream(seed, _LOOK_STREAM, i, attempt))
            before = run.graph.revision
            model, data = run.runner.model, run.runner.data
            run.graph = reobserve(
                run.graph, model, data, self.layout, run.runner.t, rc, look, held=run.held
            )
            info["graph_changes"] = sum(c.revision > before for c in run.graph.changes)
        try:
            node = resolve_unique(run.graph, step.target)
        except GroundingError as exc:
            run.record("retry", i, False, f"re-grounding: {exc}", t0, **info)
            return False
        lost = lost_target(run.graph, node.id, held=run.held)
        if lost is not None:
            run.record("retry", i, False, lost, t0, **info)
            run.result.terminated = f"step {i} ({step.skill}): {lost}"
            return None
        run.binding[step.target] = node.id
        rec = run.binding[step.receptacle] if step.receptacle is not None else None
        run.record("retry", i, True, f"after {trigger}", t0, node=node.id, **info)
        if not self._navigate(plan, i, Navigate(step.target, step.skill), run, (node.id, rec)):
            return None
        return True

    def _recover(self, i: int, step: Recover, run: _Run, keep_arm: bool = False) -> bool:
        """``keep_arm``: the arm stays as it is (a retry's retreat from a skill stopped
        mid-reach, whose arm would sweep its support on the way to the hover pose)."""
        t0 = run.runner.t
        if run.handoff is None:
            run.record("recover", i, False, "no handoff to return to", t0, kind=step.kind)
            run.result.terminated = f"step {i}: recover without a handoff"
            return False
        here = _pose(run.runner.state())
        arm = (
            run.handoff.theta
            if step.kind == "rehover"
            else (CARRY_ARM if run.held is not None else HOVER_ARM)
        )
        goal = RestPose(run.handoff.pos, run.handoff.yaw, here.theta if keep_arm else arm)
        inside = None
        if step.kind == "retreat":  # on into free space, so the next route starts in a cell
            st = self.settings
            inside = free_point(run.graph, goal.pos, st.retreat_inset, st.retreat_reach)
        legs = recover_legs(here, goal, inside)
        flown = True
        for leg in legs:
            move = PoseMove(run.runner.t, here, leg, self._grip(run))
            flown = fly(run.runner, move, move.t_end + 0.3, run.log, stop=self._lost(run))
            here = leg
            if not flown or run.result.payload_loss:
                break
        if not flown or run.result.payload_loss:
            why = self._why_stopped(run)
            run.result.nav_collision |= collided(run.runner)
            run.record("recover", i, False, why, t0, kind=step.kind)
            run.result.terminated = f"step {i} (recover): {why}"
            return False
        run.record("recover", i, True, step.kind, t0, kind=step.kind)
        return True
