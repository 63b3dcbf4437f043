"""The failure detectors (:class:`~.detect.Detector`) and the default monitor.

Thresholds are :class:`~.detect.DetectionThresholds`; "opening" is the distance between the
pads' inner faces from the finger encoders (:func:`pipeline.sim.onboard.pad_opening`), and a
grasp *holds* when both pads read at least ``min_pad_force`` and the opening is not past the
expected width (narrower than ``width - width_margin``).

* :class:`MissedGrasp` - closure commanded for ``close_settle`` (the fingers have closed:
  the controller's rate limit closes them from fully open in 0.3 s) and the grasp does not
  hold for ``confirm``.  The closure a skill starts with while holding is not a grasp.
* :class:`DroppedPayload` - the skill holds (it started holding, or a grasp held after
  ``close_settle``), closure is still commanded, and both pads read below ``vanish_force``
  for ``drop_window``, or the opening is past the width for ``confirm``.  Opening the
  gripper is a release, not a drop.
* :class:`Stalled` - the TCP is farther than ``arrive_radius`` from its goal and its
  distance has not shrunk by ``stall_progress`` for ``stall_window``; once arrived the
  skill works at its goal, and no stall is looked for.
* :class:`LocalTimeout` - the skill has run its time budget.
"""

from __future__ import annotations

import numpy as np

from pipeline.robot.params import DEFAULT_PARAMS, UAMParams
from pipeline.runtime.episode.detect import (
    DEFAULT_THRESHOLDS,
    DROPPED_PAYLOAD,
    EPS,
    LOCAL_TIMEOUT,
    MISSED_GRASP,
    STALLED,
    Detection,
    DetectionThresholds,
    Detector,
    FailureMonitor,
    SkillExpectation,
)


def grip_signal(sig, params: UAMParams = DEFAULT_PARAMS) -> dict[str, float]:
    """The gripper's readings of one step as a detection's ``signal``."""
    return {
        "grip_command": sig.grip_command,
        "finger_left": float(sig.finger_q[0]),
        "finger_right": float(sig.finger_q[1]),
        "opening": sig.opening(params),
        "pad_left": float(sig.pad_force[0]),
        "pad_right": float(sig.pad_force[1]),
    }


def past_width(sig, width: float | None, th: DetectionThresholds, params: UAMParams) -> bool:
    """Whether the pads have closed past the expected width (never without a width)."""
    return width is not None and sig.opening(params) < width - th.width_margin


def grasp_fault(sig, width: float | None, th: DetectionThresholds, params: UAMParams):
    """Why the grasp does not hold at this step (module doc), None when it holds."""
    if past_width(sig, width, th, params):
        return (
            f"the pads closed to {1e3 * sig.opening(params):.1f} mm, past the expected width "
            f"{1e3 * width:.1f} mm"
        )
    left, right = (float(f) for f in sig.pad_force)
    if min(left, right) < th.min_pad_force:
        return (
            f"pad forces left {left:.3f} N, right {right:.3f} N; both must reach "
            f"{th.min_pad_force:.2f} N"
        )
    return None


def _since(start: float | None, holds: bool, t: float) -> float | None:
    """When a condition began holding (None while it does not)."""
    return (t if start is None else start) if holds else None


class MissedGrasp(Detector):
    """Closure commanded long enough, and the grasp does not hold (module doc)."""

    kind = MISSED_GRASP

    def _start(self) -> None:
        self.since: float | None = None  # when the current closure began
        self.judged = self.expect.holding  # the closure the skill starts with is no grasp
        self.bad_since: float | None = None

    def _check(self, sig) -> Detection | None:
        if not sig.closed:
            self.since, self.judged, self.bad_since = None, False, None
            return None
        self.since = sig.t if self.since is None else self.since
        if self.judged or sig.t - self.since + EPS < self.th.close_settle:
            return None
        why = grasp_fault(sig, self.expect.width, self.th, self.params)
        if why is None:
            self.judged = True  # it holds: what happens next is a drop's to see
            return None
        self.bad_since = _since(self.bad_since, True, sig.t)
        if sig.t - self.bad_since + EPS < self.th.confirm:
            return None
        signal = {**grip_signal(sig, self.params), "closed_for": sig.t - self.since}
        return Detection(self.kind, sig.t, signal, f"missed grasp: {why}")


class DroppedPayload(Detector):
    """A held object lost while closure is still commanded (module doc)."""

    kind = DROPPED_PAYLOAD

    def _start(self) -> None:
        self.since: float | None = None
        self.held = self.expect.holding
        self.quiet_since: float | None = None
        self.past_since: float | None = None

    def _check(self, sig) -> Detection | None:
        th, width = self.th, self.expect.width
        if not sig.closed:  # a release
            self.since, self.held, self.quiet_since, self.past_since = None, False, None, None
            return None
        self.since = sig.t if self.since is None else self.since
        if not self.held:
            settled = sig.t - self.since + EPS >= th.close_settle
            self.held = settled and grasp_fault(sig, width, th, self.params) is None
            return None
        quiet = float(np.max(sig.pad_force)) < th.vanish_force
        self.quiet_since = _since(self.quiet_since, quiet, sig.t)
        self.past_since = _since(self.past_since, past_width(sig, width, th, self.params), sig.t)
        if self.quiet_since is not None and sig.t - self.quiet_since + EPS >= th.drop_window:
            why = f"both pads below {th.vanish_force:.2f} N for {sig.t - self.quiet_since:.3f} s"
        elif self.past_since is not None and sig.t - self.past_since + EPS >= th.confirm:
            mm = 1e3 * sig.opening(self.params)
            why = f"the pads closed to {mm:.1f} mm, past {1e3 * width:.1f} mm"
        else:
            return None
        return Detection(self.kind, sig.t, grip_signal(sig, self.params), f"dropped payload: {why}")


class Stalled(Detector):
    """No progress of the TCP towards its goal for a while before arriving (module doc)."""

    kind = STALLED

    def _start(self) -> None:
        self.arrived = self.expect.goal is None
        self.best: float | None = None  # the distance at the last progress
        self.best_t = 0.0

    def _check(self, sig) -> Detection | None:
        if self.arrived:
            return None
        d = float(np.linalg.norm(sig.tcp_pos - self.expect.goal))
        th = self.th
        if d <= th.arrive_radius:
            self.arrived = True
            return None
        if self.best is None or d <= self.best - th.stall_progress:
            self.best, self.best_t = d, sig.t
            return None
        if sig.t - self.best_t + EPS < th.stall_window:
            return None
        signal = {"distance": d, "best_distance": self.best, "no_progress_for": sig.t - self.best_t}
        why = (
            f"the TCP is {d:.3f} m from its goal and came no {th.stall_progress:.2f} m nearer "
            f"than {self.best:.3f} m in {sig.t - self.best_t:.2f} s"
        )
        return Detection(self.kind, sig.t, signal, f"stalled: {why}")


class LocalTimeout(Detector):
    """The skill has run its time budget (module doc)."""

    kind = LOCAL_TIMEOUT

    def _check(self, sig) -> Detection | None:
        elapsed, budget = sig.t - self.expect.t0, self.expect.budget
        if elapsed + EPS < budget:
            return None
        signal = {"elapsed": elapsed, "budget": budget}
        return Detection(
            self.kind, sig.t, signal, f"local timeout: {elapsed:.2f} s of {budget:.2f} s"
        )


DETECTORS = (MissedGrasp, DroppedPayload, Stalled, LocalTimeout)


def failure_monitor(
    expect: SkillExpectation,
    thresholds: DetectionThresholds = DEFAULT_THRESHOLDS,
    params: UAMParams = DEFAULT_PARAMS,
) -> FailureMonitor:
    """A monitor running every detector of :data:`DETECTORS` on ``expect``."""
    return FailureMonitor([cls(expect, thresholds, params) for cls in DETECTORS])
