"""What a mission run leaves behind: per-stage records and the mission outcome (Table IV).

Stages, as the paper's Table IV counts them:

* ``grounding``: one record per distinct target reference of the plan (the
  object, each receptacle): resolved to the one right instance?
* ``transfer``: one per Navigate entered: planned (route, corridor MINCO) and
  flown without collision?
* ``handoff``: one per completed transfer: the measured state settled inside
  the interaction region's tolerances?
* ``local``: one per ExecuteVLA entered: the skill's success predicate,
  evaluated on the simulator state?
* ``recover``: one per Recover entered (not in Table IV).
* ``retry``: one per retry of a local skill after a detected failure (the
  ``full+recovery`` variant, :mod:`.recovery`): re-observed and re-grounded, or
  why not (not in Table IV); the retry's transfer, handoff and ``local`` records
  follow it, the latter with its ``attempt``.

The mission succeeds only when every milestone's predicate held in order,
with no collision, no payload loss, no warning and no terminated step;
:attr:`MissionResult.failure` is the first failed stage and its reason.

A ``local`` record also lists the failures its skill's onboard monitor detected
(:class:`~pipeline.runtime.episode.detect.Detection`, recorded only: they decide nothing
above).  :meth:`MissionResult.to_json` writes them as each record's last key,
``detections``; :meth:`MissionResult.from_json` reads a record back, one written before
the key existed with no detections.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from pipeline.runtime.episode.detect import Detection, detections_from_json

STAGES = ("grounding", "transfer", "handoff", "local", "recover", "retry")
ABLATIONS = (None, "-G", "-R", "-H")


def check_ablation(ablation: str | None) -> str | None:
    if ablation not in ABLATIONS:
        raise ValueError(f"unknown ablation {ablation!r} (known: -G, -R, -H or none)")
    return ablation


@dataclass
class StageRecord:
    """One entered stage: the plan step it belongs to, whether it succeeded and why."""

    stage: str
    step: int  # plan step index (-1: the audit before motion)
    ok: bool
    reason: str
    t_start: float = 0.0
    t_end: float = 0.0
    details: dict = field(default_factory=dict)
    detections: list[Detection] = field(default_factory=list)  # a local skill's (module doc)

    def __post_init__(self) -> None:
        if self.stage not in STAGES:
            raise ValueError(f"StageRecord.stage must be one of {STAGES}, got {self.stage!r}")

    @classmethod
    def from_json(cls, data, where: str = "record") -> StageRecord:
        """A record of :meth:`MissionResult.to_json` (``detections`` may be absent)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where} must be a stage record dict, got {type(data).__name__}")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names[:4] if n not in data]
        unknown = sorted(set(data) - set(names))
        if missing or unknown:
            raise ValueError(f"{where}: missing keys {missing}, unknown keys {unknown}")
        kw = {n: data[n] for n in names if n in data}
        kw["detections"] = detections_from_json(data.get("detections"), f"{where}.detections")
        return cls(**kw)


@dataclass
class MissionResult:
    """A mission run's outcome, stage records and the geometry its plot needs."""

    mission: str | None
    seed: int
    ablation: str | None
    instruction: str
    plan: dict | None
    records: list[StageRecord] = field(default_factory=list)
    milestones: list[bool] = field(default_factory=list)  # per ExecuteVLA, the predicate held
    expected_milestones: int = 0
    collision: bool = False
    nav_collision: bool = False  # a collision during a transfer or recovery
    payload_loss: bool = False
    warning: str | None = None
    terminated: str | None = None  # why the FSM stopped early (None: ran to the end)
    duration: float = 0.0  # s of simulated time
    path: dict = field(default_factory=lambda: {"t": [], "pos": []})
    routes: list[dict] = field(default_factory=list)  # per Navigate: points, cells, handoff, region
    graph_changes: list[dict] = field(default_factory=list)  # the online updates' (recovery)
    wall_s: float = 0.0
    trace: dict = field(default_factory=dict, repr=False)  # t, qpos at 20 Hz (not in to_json)

    def detections(self) -> list[tuple[int, Detection]]:
        """(plan step, detection) of every stage's detections, in record order."""
        return [(r.step, d) for r in self.records for d in r.detections]

    def retries(self) -> list[dict]:
        """Every retry (step, skill, attempt, trigger, whether it got to try again and why,
        and ``then``: whether that try's predicate held, None when there was none)."""
        out = []
        for r in self.stage("retry"):
            attempt = r.details.get("attempt")
            tried = [
                x.ok
                for x in self.stage("local")
                if x.step == r.step and x.details.get("attempt") == attempt
            ]
            out.append(
                {
                    "step": r.step,
                    "skill": r.details.get("skill"),
                    "attempt": attempt,
                    "trigger": r.details.get("trigger"),
                    "ok": r.ok,
                    "reason": r.reason,
                    "then": tried[0] if tried else None,
                }
            )
        return out

    def stage(self, name: str) -> list[StageRecord]:
        return [r for r in self.records if r.stage == name]

    def counts(self) -> dict[str, tuple[int, int]]:
        """Stage -> (successes, entries)."""
        return {s: (sum(r.ok for r in self.stage(s)), len(self.stage(s))) for s in STAGES}

    @property
    def interface_success(self) -> bool:
        """Every reference grounded, every transfer flown and every handoff verified."""
        want = self.expected_milestones
        ok = [all(r.ok for r in self.stage(s)) for s in ("grounding", "transfer", "handoff")]
        return all(ok) and len(self.stage("handoff")) == want and not self.collision

    @property
    def success(self) -> bool:
        return (
            self.expected_milestones > 0
            and len(self.milestones) == self.expected_milestones
            and all(self.milestones)
            and not (self.collision or self.payload_loss or self.warning or self.terminated)
        )

    @property
    def failure(self) -> tuple[str, str] | None:
        """(stage, reason) of the first failure, None for a success; a failed try that a
        later try of the same step replaced, and the retries' own records, are not it."""
        if self.success:
            return None
        last_try = {r.step: k for k, r in enumerate(self.records) if r.stage == "local"}
        for k, r in enumerate(self.records):
            replaced = r.stage == "local" and last_try[r.step] != k
            if not r.ok and r.stage != "retry" and not replaced:
                return r.stage, r.reason
        if self.payload_loss:
            return "transfer", "payload loss"
        return "mission", self.terminated or self.warning or "a milestone was not observed"

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("trace")
        changes = d.pop("graph_changes")  # the new keys go last: the old ones keep their order
        d["path"] = {
            "t": [float(t) for t in self.path["t"]],
            "pos": np.round(np.asarray(self.path["pos"], float), 4).tolist(),
        }
        d["success"] = self.success
        d["interface_success"] = self.interface_success
        d["counts"] = {k: list(v) for k, v in self.counts().items()}
        d["failure"] = list(self.failure) if self.failure else None
        d["graph_changes"] = changes
        d["retries"] = self.retries()
        return d

    @classmethod
    def from_json(cls, data) -> MissionResult:
        """The result of :meth:`to_json` (its derived keys and any a caller added, such as the
        evaluation's ``variant``, are left out; ``trace`` is empty)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a mission result must be a dict, got {type(data).__name__}")
        names = [f.name for f in fields(cls) if f.name != "trace"]
        missing = [n for n in names[:5] if n not in data]
        if missing:
            raise ValueError(f"mission result has no {missing} (keys: {sorted(data)})")
        kw = {n: data[n] for n in names if n in data}
        records = data.get("records") or []
        kw["records"] = [StageRecord.from_json(r, f"records[{i}]") for i, r in enumerate(records)]
        return cls(**kw)
