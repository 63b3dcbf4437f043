"""The expert's relabel of the states a policy visits: what the aggregation learns from.

The relabel of a visited state is the chunk the expert's plan gives from the progress
``tau`` that best matches the state (:class:`~pipeline.runtime.episode.sources.OracleSource`:
the plan's reference at ``tau + s_k``, ``s_k = (k + 1) 0.25 s``, relative to the measured
anchor), the same targets the oracle chunk source sends.  It is cheap (a windowed search
over the plan, no optimisation), and it steers back onto the plan's path rather than
along a new one; :func:`replan_error` measures how far it is from a full replan of the
skill from the visited state, which the aggregate stage reports.

A state the expert's plan cannot recover from is not relabelled (:func:`unrecoverable`):
the skill's object knocked more than ``KNOCK_M`` from where it rested before the plan
closes the gripper, or an object the plan holds (after the close happened) more than
``DROP_M`` from the TCP.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pipeline import constants as C
from pipeline.data.encoding import encode_chunk
from pipeline.expert.wholebody import plan_skill
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.episode.sources import OracleSource, anchor_of
from pipeline.scene.layout import UAMInitialState

KNOCK_M = 0.03  # the object moved this far before the plan grasps it: the plan is void
DROP_M = 0.10  # a held object this far from the TCP: dropped
GRASP_M = 0.05  # a commanded close with the object this near the TCP: the grasp happened


@dataclass(frozen=True)
class Relabel:
    """One visited state's supervision: the expert's progress and chunk from it."""

    tau: float  # s, the plan time matching the state
    world: np.ndarray  # (K, 8) float64 world targets [theta*, g, p, psi]
    is_pad: np.ndarray  # (K,) bool, entries past the plan's end


class Relabeler:
    """Relabels the visited states of one rollout, in time order (the search is monotone).

    The progress is kept between the plan's gripper events as the world has them: before
    an event until the world shows it happened (:meth:`observe`: a close, once the
    gripper is commanded closed with the object within ``GRASP_M`` of the TCP; an open,
    once it is commanded open), and after it once it has.  A policy hovering at the grasp
    pose without closing matches the plan's dwell after the close by its pose alone;
    gated, its relabel closes the gripper there.  A policy that opens before the plan's
    matched progress does gets the relabel of after the release, not a plan still
    holding what the gripper let go.
    """

    def __init__(self, plan, scales, t0: float = 0.0) -> None:
        self.plan = plan
        self.oracle = OracleSource(plan, scales=scales, t0=t0)
        self.events = sorted(plan.events, key=lambda e: e.time)
        self.done = 0  # how many of the events have happened

    @property
    def gate(self) -> float:
        """The latest progress allowed now: just before the next event not yet done."""
        if self.done >= len(self.events):
            return float("inf")
        return self.events[self.done].time - 1e-3

    @property
    def floor(self) -> float:
        """The earliest progress allowed now: just after the last event done."""
        return self.events[self.done - 1].time + 1e-3 if self.done else 0.0

    def observe(self, info, obj: str) -> None:
        """Count the next event as done once ``info`` (a StepInfo) shows it (class doc)."""
        if info is None or self.done >= len(self.events):
            return
        event = self.events[self.done]
        if event.close:
            gap = np.linalg.norm(np.asarray(info.object(obj).pos) - np.asarray(info.tcp_pos))
            happened = info.grip_closed and gap < GRASP_M
        else:
            happened = not info.grip_closed
        if happened:
            self.done += 1

    def __call__(self, t: float, state) -> Relabel:
        tau = min(max(self.oracle.progress(t, state), self.floor), self.gate)
        self.oracle.tau = tau
        return Relabel(tau, self.oracle.targets(tau), self.oracle.padded(tau))

    def grasped_at(self, tau: float) -> bool:
        """Whether the plan commands the gripper closed at ``tau``."""
        return bool(self.plan.sample_times([tau])["grip"][0] > C.GRIPPER_CLOSE_THRESHOLD)


def window_arrays(state, relabel: Relabel) -> dict[str, np.ndarray]:
    """One window's dataset fields (:class:`~pipeline.data.windows.EpisodeWindows`).

    As the export's windows: float32 z_t, anchor and per-frame action (the chunk's first
    target), the chunk encoded from the float32-rounded targets and anchor.
    """
    z = state.proprio().astype(np.float32)
    anchor = anchor_of(state)
    anchor[3] = (anchor[3] + np.pi) % (2 * np.pi) - np.pi
    anchor = anchor.astype(np.float32)
    world = relabel.world.astype(np.float32)
    return {
        "state": z,
        "base_pose": anchor,
        "action": world[0],
        "chunk": encode_chunk(world, anchor, z[0:3]),
        "chunk_is_pad": relabel.is_pad.astype(bool),
    }


def unrecoverable(info, layout, relabeler: Relabeler, tau: float, rest) -> str | None:
    """Why the expert cannot go on from this step (module doc), or None.

    ``info`` is the runner's last :class:`~pipeline.tasks.stepinfo.StepInfo`; ``rest`` the
    skill object's position before the episode.
    """
    if info is None:
        return None
    obj = layout.held_id or layout.target_id
    pos = np.asarray(info.object(obj).pos)
    if relabeler.grasped_at(tau):
        gap = float(np.linalg.norm(pos - np.asarray(info.tcp_pos)))
        if gap > DROP_M:
            return f"{obj!r} {gap:.3f} m from the TCP while the plan holds it (dropped)"
        return None
    moved = float(np.linalg.norm(pos - np.asarray(rest)))
    if layout.held_id is None and moved > KNOCK_M:
        return f"{obj!r} knocked {moved:.3f} m from its rest before the grasp"
    return None


def replan_error(layout, goal, state, relabel: Relabel, params=None) -> dict[str, float]:
    """The cheap relabel against a full replan of the skill from ``state`` (module doc).

    The replan starts from the state's pose and joints at rest (its velocities are not a
    planner input), so the comparison is meant for states before the interaction.
    Returns the mean base-target distance [m], the mean joint-target difference [rad]
    and the gripper agreement of the two chunks.
    """
    pos, theta = (tuple(float(v) for v in a) for a in (state.pos, state.theta))
    start = UAMInitialState(pos, float(state.yaw), theta, layout.uam.grip_closed)
    plan = plan_skill(
        dataclasses.replace(layout, uam=start), goal, DEFAULT_PARAMS if params is None else params
    )
    fresh = OracleSource(plan).targets(0.0)
    ours = relabel.world
    grip = (fresh[:, 3] > C.GRIPPER_CLOSE_THRESHOLD) == (ours[:, 3] > C.GRIPPER_CLOSE_THRESHOLD)
    return {
        "pos_m": float(np.linalg.norm(fresh[:, 4:7] - ours[:, 4:7], axis=1).mean()),
        "joint_rad": float(np.abs(fresh[:, 0:3] - ours[:, 0:3]).mean()),
        "grip_agree": float(grip.mean()),
    }
