"""The evaluate stage's library call: local-skill and mission trials in one pass, one report.

Local-skill trials (:mod:`.local_skills`, Tables II and III) and cross-site
mission trials (:mod:`.missions`, Tables I and IV) are shards under one root
(``<task>/<seed>/<condition>/<method>`` and ``missions/<family>/<seed>/<variant>``),
run on the executor together and indexed together (``index.json``), so a
pruning pass of one never removes the other's shards.  The report is one
``report.md`` with all four tables.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.eval import diagnostic
from pipeline.eval.local_skills import _crashed, bundle_runtime, collect, local_jobs, local_results
from pipeline.eval.missions import crashed_mission, mission_jobs
from pipeline.eval.monolithic import PREFIX as WHOLE_PREFIX
from pipeline.eval.monolithic import crashed_whole_task, whole_task_jobs

MISSION_PREFIX = "missions/"


def _crashed_any(job, reason: str) -> dict:
    if job.key.startswith(WHOLE_PREFIX):
        return crashed_whole_task(job, reason)
    return (crashed_mission if job.key.startswith(MISSION_PREFIX) else _crashed)(job, reason)


def run_evaluation(
    cfg,
    root: Path,
    report_dir: Path,
    executor,
    bundle_dir: Path | None,
    missions_root: Path | None,
    baseline_policy: Path | None = None,
    aggregation: Path | None = None,
) -> tuple[dict, Path]:
    """Run (or reuse) every trial and write the report; returns (metrics, report path).

    ``bundle_dir``: the verified runtime bundle (its manifest hash keys the trials, its
    runtime parameters realize the chunks, its scene graphs guide the missions);
    ``missions_root``: the missions stage's scenes (None, or ``eval.missions.enabled``
    false: no mission trials); ``baseline_policy``: the monolithic whole-task policy's
    checkpoint (with ``eval.missions.baseline``: Table I's first column on the same scenes);
    ``aggregation``: the aggregate stage's ``rounds.json`` (the report's aggregation section).
    """
    from pipeline.eval.mission_report import mission_section
    from pipeline.eval.mission_tables import ablation_table, cross_site_table, mission_failures
    from pipeline.eval.report import write_report
    from pipeline.scenegraph.mission.mission_set import read_mission_set

    runtime, sha = bundle_runtime(cfg, bundle_dir)
    jobs = local_jobs(cfg, root, runtime, bundle_dir, sha)
    mcfg = cfg.eval.missions
    entries = []
    if missions_root is not None and mcfg.enabled:
        entries = read_mission_set(missions_root)
        bundle = str(bundle_dir) if bundle_dir else None
        jobs += mission_jobs(
            entries, missions_root, root, mcfg, runtime=runtime, bundle=bundle, bundle_sha=sha
        )
        if mcfg.baseline and baseline_policy is not None:
            jobs += whole_task_jobs(
                entries,
                missions_root,
                root,
                policy_dir=str(baseline_policy),
                runtime=runtime,
                method=mcfg.method,
                condition=mcfg.condition,
                timeout=mcfg.baseline_timeout,
            )
    index, built, cached, timings = collect(jobs, root, executor, crashed=_crashed_any)
    local = [e for e in index if not e["key"].startswith((MISSION_PREFIX, WHOLE_PREFIX))]
    missions = [e for e in index if e["key"].startswith(MISSION_PREFIX)]
    whole = [e for e in index if e["key"].startswith(WHOLE_PREFIX)]
    metrics, t = local_results(cfg, local)
    metrics.update(n_built=built, n_cached=cached)
    timed = [{**e, **timings[e["key"]]} for e in local if e["key"] in timings]
    metrics.update(diagnostic.realization_metrics(timed, cfg.eval.methods))
    extra = []
    report_dir.mkdir(parents=True, exist_ok=True)
    if missions:
        families = list(dict.fromkeys(e["mission"] for e in entries))
        abl_fams = [f for f in families if f in mcfg.ablation_families]
        cross = cross_site_table(missions, families, whole)
        variants = [v for v in mcfg.variants]
        ablation = ablation_table(missions, abl_fams, variants) if len(variants) > 1 else None
        failures = mission_failures(missions)
        extra = mission_section(
            report_dir, missions, root, cross, ablation, failures, families, abl_fams
        )
        ov = cross["overall"]["ours"]
        metrics.update(
            n_missions=len(missions),
            mission_success_full=round(ov.rate, 4),
            mission_successes_full=ov.successes,
        )
        if whole:
            base = cross["overall"]["baseline"]
            metrics.update(
                n_whole_task=len(whole),
                mission_success_whole_task=round(base.rate, 4),
                mission_successes_whole_task=base.successes,
            )
        for v, row in (ablation or {}).items():
            for key in (
                "grounding",
                "transfer",
                "handoff",
                "local",
                "interface",
                "mission",
                "nav_collision",
            ):
                k, n = row[key]
                metrics[f"mission_{key}_{v.strip('-')}"] = round(k / n, 4) if n else None
    if aggregation is not None:
        from pipeline.eval.aggregation_report import aggregation_section

        extra = [*extra, *aggregation_section(aggregation, report_dir)]
    report = write_report(
        report_dir, local, t["success"], t["mech"], t["failures"], t["collisions"], t["info"], extra
    )
    return metrics, report
