"""The scaffolding every ``stages/<name>.py`` shares: config in, metrics and tracking out.

    HEADLINE = ("n_scenes",)              # the figures DVC shows (fnmatch patterns)
    def run(cfg, tracker) -> dict:        # the stage's library call; returns its metrics
        ...
    def main(argv=None) -> int:
        return stage_main("scenes", PARAMS, run, argv, HEADLINE)

``stage_main`` reads the configuration (``params.yaml``, as DVC runs it, or a
Hydra composition when overrides are given), opens the stage's MLflow child
run, calls the body, adds the wall time and the peak memory of the stage's
process tree (``peak_memory_mb``, :mod:`pipeline.infra.memwatch`), writes ``metrics/<stage>.json``
(every figure) and ``metrics/headline/<stage>.json`` (the ``HEADLINE`` figures and the wall
time: what ``dvc metrics show`` and ``dvc exp show`` print) atomically, and
logs the metrics and the full file.
"""

from __future__ import annotations

import argparse
import fnmatch
import logging
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from pipeline.config import PARAMS_FILE, Config, ConfigError, load_config, load_params
from pipeline.infra import tracking
from pipeline.infra.atomic import write_json
from pipeline.infra.memwatch import PeakMemory


def stage_config(argv: Sequence[str] | None, prog: str = "stage") -> Config:
    """``--params FILE`` (default ``params.yaml``), or Hydra ``overrides`` of configs/."""
    parser = argparse.ArgumentParser(prog=prog)
    parser.add_argument("--params", type=Path, help=f"materialised config (default {PARAMS_FILE})")
    parser.add_argument(
        "overrides", nargs="*", help="compose configs/ with these, e.g. preset=smoke"
    )
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.params and args.overrides:
        parser.error("give either --params or Hydra overrides, not both")
    if args.overrides:
        return load_config(args.overrides)
    return load_params(args.params or PARAMS_FILE)


GATE_STAGE = "check_params"  # the first stage: params.yaml checked before any output goes


def gated(cfg: Config, paths: Sequence[str] = ()) -> list[str]:
    """A stage's data inputs ``paths`` and, last, the gate's metrics file: every stage
    depends on it, so DVC runs the gate first and stops there on a bad ``params.yaml``,
    before it deletes any stage's previous outputs (``stages/check_params.py``)."""
    return [*paths, cfg.paths.metrics_file(GATE_STAGE)]


ALWAYS_HEADLINE = ("seconds",)  # in every stage's headline file


def headline(metrics: dict, patterns: Sequence[str]) -> dict:
    """The metrics whose names match one of ``patterns`` (``fnmatch``: ``round*_success_rate``)
    or :data:`ALWAYS_HEADLINE`, in the metrics' order."""
    keep = (*patterns, *ALWAYS_HEADLINE)
    return {k: v for k, v in metrics.items() if any(fnmatch.fnmatchcase(k, p) for p in keep)}


def stage_main(
    stage: str,
    params: Sequence[str],
    body: Callable[[Config, tracking.StageRun], dict],
    argv: Sequence[str] | None = None,
    headline_keys: Sequence[str] = (),
) -> int:
    """Run one stage (see the module doc); returns the process exit status.

    ``params`` are the dotted config prefixes the stage reads (its dvc.yaml
    ``params:`` are their leaf keys); they become the child run's params.
    ``headline_keys`` are the stage's ``HEADLINE`` patterns (:func:`headline`).
    """
    tracking.set_env_defaults()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    prog = f"python -m stages.{stage}"
    try:
        cfg = stage_config(argv, prog=prog)
    except (ConfigError, FileNotFoundError) as exc:  # one line, as pipeline.config prints
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    with tracking.stage_run(stage, cfg, params) as run:
        t0 = time.perf_counter()
        with PeakMemory() as memory:
            metrics = dict(body(cfg, run))
        metrics["seconds"] = round(time.perf_counter() - t0, 3)
        if memory.peak_mb is not None:  # the stage's process tree, sampled each second
            metrics["peak_memory_mb"] = memory.peak_mb
        path = write_json(cfg.paths.metrics_file(stage), metrics)
        write_json(cfg.paths.headline_file(stage), headline(metrics, headline_keys))
        run.log_metrics(metrics)
        run.log_artifact(path)
    logging.getLogger(f"stages.{stage}").info("metrics: %s", metrics)
    return 0
