"""The evaluate stage's library call: every kind of trial in one pass, one report.

The kinds of trial (:mod:`.trial_kind`; the registry :data:`KINDS`): local-skill trials
(:mod:`.local_skills`, Tables II and III), cross-site mission trials (:mod:`.missions`,
Tables I and IV) and the monolithic baseline's (:mod:`.monolithic`, Table I's first
column).  Their shards sit under one root (``<task>/<seed>/<condition>/<method>``,
``missions/<family>/<seed>/<variant>``, ``whole_task/<family>/<seed>``), run on the
executor together and are indexed together (``index.json``), so a pruning pass of one
never removes another's shards; an entry's kind is its key's prefix (:func:`kind_of`).
The report is one ``report.md`` with all four tables.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.eval.aggregation_report import aggregation_section
from pipeline.eval.local_skills import LOCAL_SKILLS, bundle_runtime, collect
from pipeline.eval.missions import MISSIONS
from pipeline.eval.monolithic import WHOLE_TASK
from pipeline.eval.report import write_report
from pipeline.eval.trial_kind import EvalRun, TrialKind

KINDS: tuple[TrialKind, ...] = (LOCAL_SKILLS, MISSIONS, WHOLE_TASK)  # run and reported in order


def kind_of(key: str) -> TrialKind:
    """The kind of the trial keyed ``key``: the kind with the longest prefix of it (the
    local-skill trials, under none, take every other key)."""
    return max((k for k in KINDS if k.owns(key)), key=lambda k: len(k.prefix))


def _crashed(job, reason: str) -> dict:
    return kind_of(job.key).crashed(job, reason)


def run_evaluation(
    ev,
    executor,
    *,
    root: Path,
    report_dir: Path,
    runtime,
    preset: str | None = None,
    bundle: Path | None = None,
    missions: Path | None = None,
    baseline: Path | None = None,
    rounds: Path | None = None,
) -> tuple[dict, Path]:
    """Run (or reuse) every trial of the ``eval`` group ``ev`` into ``root`` and write the
    report into ``report_dir``; returns (metrics, report path).

    ``bundle``: the verified runtime bundle (its manifest hash keys the trials, its
    runtime parameters realize the chunks, its scene graphs guide the missions; None: the
    ``runtime`` group ``runtime``'s parameters); ``missions``: the missions stage's scenes
    (None, or ``eval.missions.enabled`` false: no mission trials); ``baseline``: the
    monolithic whole-task policy's checkpoint (with ``eval.missions.baseline``: Table I's
    first column on the same scenes); ``rounds``: the aggregate stage's ``rounds.json``
    (the report's aggregation section); ``preset``: named in the report.
    """
    # lazy: loads mujoco, pxr, trimesh
    from pipeline.scenegraph.mission.mission_set import read_mission_set

    params, sha = bundle_runtime(runtime, bundle)
    if not ev.missions.enabled:
        missions = None
    scenes = read_mission_set(missions) if missions is not None else []
    run = EvalRun(
        ev,
        Path(root),
        Path(report_dir),
        params,
        bundle=str(bundle) if bundle else None,
        bundle_sha=sha,
        missions_root=missions,
        missions=tuple(scenes),
        baseline=None if baseline is None else str(baseline),
        preset=preset,
    )
    jobs = [job for kind in KINDS for job in kind.jobs(run)]
    index, built, cached, timings = collect(jobs, run.root, executor, crashed=_crashed)
    trials = {k.name: [e for e in index if kind_of(e["key"]) is k] for k in KINDS}
    run.report_dir.mkdir(parents=True, exist_ok=True)
    summaries = {k.name: k.summarise(run, trials, timings) for k in KINDS}
    metrics = {name: v for s in summaries.values() for name, v in s.metrics.items()}
    metrics.update(n_built=built, n_cached=cached)
    extra = [line for s in summaries.values() for line in s.lines]
    if rounds is not None:
        extra += aggregation_section(rounds, run.report_dir)
    t = summaries[LOCAL_SKILLS.name].tables
    report = write_report(
        run.report_dir,
        trials[LOCAL_SKILLS.name],
        t["success"],
        t["mech"],
        t["failures"],
        t["collisions"],
        t["info"],
        extra,
    )
    return metrics, report
