"""One small protocol for the evaluation's kinds of trial (like dm_control's ``Task``).

A kind of trial (the local-skill trials of :mod:`.local_skills`, the mission trials of
:mod:`.missions`, the monolithic baseline's of :mod:`.monolithic`) is a :class:`TrialKind`:

* ``name`` and ``prefix``: what it is called and the key prefix its shards sit under (the
  only way an index entry's kind is known: :func:`pipeline.eval.evaluate.kind_of`);
* ``jobs(run)``: its shard jobs for one :class:`EvalRun` (none where the run asks for none);
* ``run(folder, inputs)``: what each of those jobs builds (their ``ShardJob.build``), the
  trial's index entry;
* ``crashed(job, reason)``: the index entry of a job that crashed or timed out;
* ``summarise(run, trials, timings)``: its :class:`Summary` (figures, report lines) from
  every kind's index entries by kind name (Table I sets the baseline beside the missions).

The registry, in the order the trials run and the report reads, is
:data:`pipeline.eval.evaluate.KINDS`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.infra.shards import ShardJob

Trials = Mapping[str, Sequence[dict]]  # index entries by kind name


@dataclass(frozen=True)
class EvalRun:
    """One evaluation's inputs, as every kind of trial reads them."""

    ev: Any  # the ``eval`` group (:class:`~pipeline.config.schema.EvalConfig`)
    root: Path  # the trials' shards and their index.json
    report_dir: Path  # the report's folder (there before the summaries draw plots in it)
    runtime: Mapping  # the runtime parameters the trials realize chunks with
    bundle: str | None = None  # the verified runtime bundle (None: no trained policy)
    bundle_sha: str | None = None  # its manifest's sha256: it keys the trials
    missions_root: Path | None = None  # the missions stage's scenes (None: no mission trials)
    missions: tuple[Mapping, ...] = ()  # their index entries
    baseline: str | None = None  # the monolithic whole-task policy's checkpoint
    preset: str | None = None  # named in the report's header


@dataclass(frozen=True)
class Summary:
    """What one kind of trial adds to the evaluation."""

    metrics: Mapping[str, Any] = field(default_factory=dict)
    lines: tuple[str, ...] = ()  # report.md's markdown after the local-skill plots
    tables: Mapping[str, Any] | None = None  # the local-skill tables report.md lays out


@dataclass(frozen=True)
class TrialKind:
    """A kind of trial (module doc)."""

    name: str
    prefix: str
    jobs: Callable[[EvalRun], list[ShardJob]]
    run: Callable[[Path, Mapping], dict]
    crashed: Callable[[ShardJob, str], dict]
    summarise: Callable[[EvalRun, Trials, Mapping[str, dict]], Summary]

    def owns(self, key: str) -> bool:
        """Whether ``key`` sits under this kind's prefix."""
        return key.startswith(self.prefix)
