"""MPAR realization timing and oracle-source mechanism figures (issue 7); run on demand.

    .venv/bin/python -m benchmarks.bench_mpar [--episodes 3] [--tasks ...] [--conditions ...]
        [--methods ...] [--preset default] [--repeats 30] [--out outputs/bench_mpar.json]

Every episode is :func:`pipeline.runtime.episode.local.oracle_episode` on the scene of
``layout_for_seed(task, seed)``, seeds ``0..N-1``, planned with ``plan_skill``
(a scene whose plan raises or is infeasible is skipped and listed), paired:
the same seed for every method and condition.  It prints

1. realization time per chunk on one core (BLAS limited to one thread before
   numpy loads, and ``threadpool_limits(1)``): p50/p95/max of
   ``ChunkRecord.realize_ms`` (wall) over every chunk of every episode per
   method, MPAR's p95 against the issue's aim (20 ms) and T_lead; then one
   recorded takeover input (the middle accepted chunk of the first MPAR
   episode, C2 where run) re-run ``--repeats`` times, wall and thread-CPU
   medians: the whole call, the same call with its parts timed inside it
   (projection + bridge search, the realization: building the
   :class:`~pipeline.runtime.realization.realize.ProgressProblem` and ``solve()``, the
   dense check; the names ``Takeover.__call__`` looks up in
   ``pipeline.runtime.realization.mpar``, so the split follows the code as it is), and as
   baselines in the same process ``ProgressProblem(...)``, ``solve()`` and
   ``check_feasibility`` alone on the recorded arguments;
2. per (method, condition): successes, phase-error P50/P95 and skipped /
   repeated arc aggregated episode-first and task-balanced as in the paper
   (per-episode P50/P95 over its handoffs or summed arcs, the median over
   the episodes of each task, the median across tasks), pooled rejection,
   collision-bearing runs and unsafe publications; a Table III layout
   (nominal-time vs MPAR under C2/C3 with reductions), a Table II layout
   (successes per task and condition), the paired nominal - MPAR episode
   differences over C2 + C3 with 95 % bootstrap CIs, and the failure reasons.

Everything also goes to ``--out`` as JSON (NaN written as null).
"""

# ruff: noqa: E402 (the imports follow the BLAS thread settings)
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before numpy: L-BFGS-B is ~10x slower with 2 on 2 cores

import argparse
import json
import math
import tempfile
import time
import traceback
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits
from tqdm import tqdm

from benchmarks._mpar_report import (
    AIM_MS,
    REDUCED,
    cell_figures,
    chunk_timing,
    failure_reasons,
    paired_bootstrap,
    print_cells,
    print_paired,
    print_reductions,
    print_table2,
    print_table3,
    print_timing,
    rejection_reasons,
)
from benchmarks._scene import planned
from pipeline.config.compose import load_config
from pipeline.eval.stats import reduction, wilson
from pipeline.planning.feasibility import check_feasibility
from pipeline.robot.params import DEFAULT_PARAMS
from pipeline.runtime.episode.latency import CONDITIONS
from pipeline.runtime.episode.local import oracle_episode
from pipeline.runtime.episode.loop import CommandStream
from pipeline.runtime.realization import mpar
from pipeline.runtime.realization.realize import ProgressProblem
from pipeline.runtime.settings import METHODS, Runtime, runtime_settings
from pipeline.sim.synthesis import build_scene

TASKS = ("grasp_rect_block", "water_plant", "store_block")  # the paper's Table II tasks
MECHANISM = ("C2", "C3")  # the paper's predesignated conditions of Table III


# -- capturing one takeover input ---------------------------------------------------
class _Capture:
    """A :class:`~pipeline.runtime.realization.mpar.Takeover` that records its inputs and
    results."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, []

    @property
    def name(self) -> str:
        return self.inner.name

    def __call__(self, chunk, t_o, t_r, measured, active):
        snap = CommandStream(active.items[0])  # the stream as it is now: the episode adds later
        snap.items = list(active.items)
        res = self.inner(chunk, t_o, t_r, measured, active)
        self.calls.append(((chunk, t_o, t_r, measured, snap), res))
        return res


@dataclass(frozen=True)
class _CapturingSettings(Runtime):
    """A :class:`Runtime` whose MPAR / nominal-time takeovers are wrapped in :class:`_Capture`."""

    captures: list = field(default_factory=list, compare=False, hash=False)

    def method(self, name: str, condition: str, layout=None, params=DEFAULT_PARAMS):
        takeover = super().method(name, condition, layout, params)
        if name == "rtc_direct":  # the episode asks RTC-Direct for its prefix: leave it bare
            return takeover
        cap = _Capture(takeover)
        self.captures.append(cap)
        return cap


def _capturing(settings: Runtime) -> _CapturingSettings:
    return _CapturingSettings(**{f.name: getattr(settings, f.name) for f in fields(settings)})


def _representative(calls):
    """The middle one of the accepted calls (a deterministic pick, not the first hover)."""
    ok = [c for c in calls if c[1].accepted]
    return ok[len(ok) // 2] if ok else None


# -- isolated timing ----------------------------------------------------------------
# The parts of a takeover, timed inside the real call: the names mpar.py calls, looked up in its
# namespace at call time, so the breakdown follows whatever Takeover.__call__ does now.
PARTS = {
    "predict_handoff": "projection_bridge",
    "align_phase": "projection_bridge",
    "search_bridge": "projection_bridge",
    "ProgressProblem": "realization",
    "check_feasibility": "dense_check",
    "nearby_scene": "dense_check",
    "with_clearance": "dense_check",
}


class _Probe:
    """Patch the functions of :data:`PARTS` in ``pipeline.runtime.realization.mpar`` with timers.

    ``times`` sums (wall, thread CPU) seconds per function over the calls since it was
    cleared; a call made inside another timed call counts to the outer one only.
    ``last`` keeps the arguments of each function's latest call (to time it alone
    afterwards); ``ProgressProblem.solve`` is timed apart from the constructor, as ``solve``.
    """

    def __init__(self) -> None:
        self.times: dict[str, np.ndarray] = {}
        self.last: dict[str, tuple] = {}
        self._depth = 0
        self._saved: dict[str, object] = {}

    def _timed(self, name: str, fn):
        def wrapper(*args, **kwargs):
            self.last[name] = (args, kwargs)
            if self._depth:
                return fn(*args, **kwargs)
            self._depth += 1
            t0 = _clocks()
            try:
                return fn(*args, **kwargs)
            finally:
                self.times[name] = self.times.get(name, 0.0) + _clocks() - t0
                self._depth -= 1

        return wrapper

    def __enter__(self):
        for name in PARTS:
            if callable(getattr(mpar, name, None)):
                self._saved[name] = getattr(mpar, name)
                setattr(mpar, name, self._timed(name, self._saved[name]))
        self._solve = ProgressProblem.solve  # called by Takeover, not by the constructor
        ProgressProblem.solve = self._timed("solve", self._solve)
        return self

    def __exit__(self, *exc) -> None:
        for name, fn in self._saved.items():
            setattr(mpar, name, fn)
        ProgressProblem.solve = self._solve


def _clocks() -> np.ndarray:
    """(wall, this thread's CPU) seconds: CPU time leaves out preemption on a loaded host."""
    return np.array([time.perf_counter(), time.thread_time()])


def _median_ms(fn, repeats: int, warmup: int = 3) -> list[float]:
    """[wall, CPU] median milliseconds of ``fn()`` over ``repeats`` calls."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = _clocks()
        fn()
        out.append(_clocks() - t0)
    return (1e3 * np.median(out, axis=0)).tolist()


def isolated_timing(capture: _Capture, repeats: int) -> dict:
    """Re-run one recorded takeover, inside and apart from its parts (module doc, 1)."""
    call = _representative(capture.calls)
    if call is None:
        return {"error": "no accepted chunk recorded"}
    args, rec = call
    tk = capture.inner
    again = tk(*args)
    same = (again.accepted, again.s_tilde, again.iterations) == (
        rec.accepted,
        rec.s_tilde,
        rec.iterations,
    )
    takeover = _median_ms(lambda: tk(*args), repeats)
    inside: dict[str, list[np.ndarray]] = {}
    with _Probe() as probe:
        for i in range(repeats + 3):
            probe.times.clear()
            t0 = _clocks()
            tk(*args)
            total = _clocks() - t0
            if i < 3:  # warm-up
                continue
            groups = {g: np.zeros(2) for g in ("projection_bridge", "realization", "dense_check")}
            for name, t in probe.times.items():
                groups[PARTS.get(name, "realization")] += t
                inside.setdefault(name, []).append(1e3 * t)
            groups["rest"] = total - sum(groups.values())
            for g, t in groups.items():
                inside.setdefault(g, []).append(1e3 * t)
            inside.setdefault("total", []).append(1e3 * total)
        last = dict(probe.last)
    medians = {k: np.median(v, axis=0).tolist() for k, v in inside.items()}
    alone = {}
    if "ProgressProblem" in last:  # the recorded problem, solved alone
        p_args, p_kw = last["ProgressProblem"]
        problem = ProgressProblem(*p_args, **p_kw)
        alone["ProgressProblem(...)"] = _median_ms(
            lambda: ProgressProblem(*p_args, **p_kw), repeats
        )
        alone["ProgressProblem.solve()"] = _median_ms(problem.solve, repeats)
    if "check_feasibility" in last:
        c_args, c_kw = last["check_feasibility"]
        alone["check_feasibility(...)"] = _median_ms(
            lambda: check_feasibility(*c_args, **c_kw), repeats
        )
    _, t_o, t_r, _, _ = args
    return {
        "method": tk.name,
        "t_obs": t_o,
        "t_arrive": t_r,
        "recorded_ms": rec.realize_ms,
        "iterations": rec.iterations,
        "rerun_matches_record": bool(same),
        "repeats": repeats,
        "units": "[wall ms, thread CPU ms] medians",
        "takeover_ms": takeover,
        "inside_ms": medians,
        "alone_ms": alone,
    }


# -- the run ------------------------------------------------------------------------
def _record(task: str, seed: int, out) -> dict:
    m = out.metrics
    return {
        "task": task,
        "seed": seed,
        "method": out.method,
        "condition": out.condition,
        "success": bool(out.success),
        "reason": out.result.reason,
        "warning": out.warning,
        "handoffs": m.handoffs,
        "chunks": m.chunks,
        "rejected": m.rejected,
        "phase_p50": m.phase_p50,
        "phase_p95": m.phase_p95,
        "skipped_arc": m.skipped_arc,
        "repeated_arc": m.repeated_arc,
        "unsafe_publications": m.unsafe_publications,
        "collisions": m.collisions,
        "projected": m.projected,
        "rejection_reasons": dict(m.rejection_reasons),
        "realize_ms": [c.realize_ms for c in out.chunks],
        "accepted": [bool(c.accepted) for c in out.chunks],
        "hold": list(out.hold) if out.hold else None,
    }


def run_grid(args, settings: _CapturingSettings, workdir: Path):
    """Every (task, seed, condition, method) episode; the capture of the isolated timing."""
    n_cells = len(args.conditions) * len(args.methods)
    bar = tqdm(total=len(args.tasks) * args.episodes * n_cells, desc="episodes", unit="ep")
    eps, skipped, errors = [], [], []
    timing_cond = "C2" if "C2" in args.conditions else args.conditions[0]
    timing_method = next((m for m in ("mpar", "nominal_time") if m in args.methods), None)
    kept = None
    for task in args.tasks:
        for seed in range(args.episodes):
            layout, plan, why = planned(task, seed)
            if why is not None:
                skipped.append({"task": task, "seed": seed, "reason": why})
                tqdm.write(f"skipped {task} seed {seed}: {why}")
                bar.total -= n_cells
                bar.refresh()
                continue
            scene = build_scene(layout, workdir / f"{task}_{seed}")
            for cond in args.conditions:
                for method in args.methods:
                    settings.captures.clear()
                    bar.set_postfix_str(f"{task} s{seed} {cond} {method}")
                    try:
                        out = oracle_episode(scene, plan, method, cond, settings, seed)
                    except Exception as exc:  # recorded: one broken episode must not end the run
                        errors.append(
                            {
                                "task": task,
                                "seed": seed,
                                "condition": cond,
                                "method": method,
                                "error": repr(exc),
                                "traceback": traceback.format_exc(),
                            }
                        )
                        tqdm.write(f"error {task} seed {seed} {cond} {method}: {exc!r}")
                        bar.update()
                        continue
                    eps.append(_record(task, seed, out))
                    if kept is None and method == timing_method and cond == timing_cond:
                        if settings.captures and _representative(settings.captures[0].calls):
                            kept = settings.captures[0]
                    bar.update()
    bar.close()
    settings.captures.clear()
    return eps, skipped, errors, kept


def summarise(eps: list[dict], methods, conditions, tasks, t_lead: float) -> dict:
    cells = {
        m: {
            c: cell_figures([e for e in eps if e["method"] == m and e["condition"] == c])
            for c in conditions
        }
        for m in methods
    }
    out: dict = {"cells": cells, "timing": chunk_timing(eps, methods, t_lead)}
    if {"mpar", "nominal_time"} <= set(methods):
        out["reduction_pct"] = {
            c: {k: reduction(cells["nominal_time"][c][k], cells["mpar"][c][k]) for k in REDUCED}
            for c in conditions
        }
    table2 = {"tasks": {}, "conditions": {}, "all": {}}
    for m in methods:
        mine = [e for e in eps if e["method"] == m]
        for t in tasks:
            sel = [e for e in mine if e["task"] == t]
            table2["tasks"].setdefault(t, {})[m] = f"{sum(e['success'] for e in sel)}/{len(sel)}"
        for c in conditions:
            sel = [e for e in mine if e["condition"] == c]
            table2["conditions"].setdefault(c, {})[m] = (
                f"{sum(e['success'] for e in sel)}/{len(sel)}"
            )
        table2["all"][m] = f"{sum(e['success'] for e in mine)}/{len(mine)}"
        w = wilson(sum(e["success"] for e in mine), len(mine))
        table2.setdefault("wilson95", {})[m] = [w.low, w.high]
    out["table2"] = table2
    mech = [c for c in MECHANISM if c in conditions]
    if {"mpar", "nominal_time"} <= set(methods) and mech:
        rows = {}
        for name, key in (
            ("Phase P50 [s]", "phase_p50_s"),
            ("Phase P95 [s]", "phase_p95_s"),
            ("Skipped arc [cm]", "skipped_arc_cm"),
            ("Repeated arc [cm]", "repeated_arc_cm"),
            ("Rejection [%]", "rejection_pct"),
        ):
            nom = {c: cells["nominal_time"][c][key] for c in mech}
            mp = {c: cells["mpar"][c][key] for c in mech}
            red = {c: reduction(nom[c], mp[c]) for c in mech}
            rows[name] = {"nominal_time": nom, "mpar": mp, "reduction_pct": red}
        pooled = {}
        for m in ("nominal_time", "mpar"):
            sel = [e for e in eps if e["method"] == m and e["condition"] in mech]
            n = sum(e["chunks"] for e in sel)
            pooled[m] = 100.0 * sum(e["rejected"] for e in sel) / n if n else math.nan
        pooled["reduction_pct"] = reduction(pooled["nominal_time"], pooled["mpar"])
        out["table3"] = {"conditions": mech, "rows": rows, "rejection_pooled": pooled}
        out["paired"] = {
            "conditions": mech,
            "metrics": {
                "phase P50 [s]": paired_bootstrap(eps, "phase_p50", mech),
                "phase P95 [s]": paired_bootstrap(eps, "phase_p95", mech),
                "skipped arc [cm]": paired_bootstrap(eps, "skipped_arc", mech, scale=100.0),
                "repeated arc [cm]": paired_bootstrap(eps, "repeated_arc", mech, scale=100.0),
            },
        }
    out["failure_reasons"] = failure_reasons(eps, methods)
    out["rejection_reasons"] = rejection_reasons(eps, methods)
    return out


def _clean(x):
    """JSON-safe: NaN and inf as null, tuples as lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        return _clean(x.item())
    return x


def write_json(path: Path, report: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_clean(report), indent=1, allow_nan=False))
    tmp.replace(path)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3, help="scenes (seeds 0..N-1) per task")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--conditions", nargs="+", default=list(CONDITIONS), choices=CONDITIONS)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--preset", default="default")
    parser.add_argument("--repeats", type=int, default=30, help="re-runs of the isolated takeover")
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_mpar.json"))
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    with threadpool_limits(1):
        blas = [(p["internal_api"], p["num_threads"]) for p in threadpool_info()]
        base = runtime_settings(load_config([f"preset={args.preset}"]).runtime)
        settings = _capturing(base)
        t_lead = base.config.t_lead
        with tempfile.TemporaryDirectory(prefix="bench_mpar_") as tmp:
            eps, skipped, errors, capture = run_grid(args, settings, Path(tmp))
        iso = isolated_timing(capture, args.repeats) if capture is not None else None
    summary = summarise(eps, args.methods, args.conditions, args.tasks, t_lead)
    wall = time.perf_counter() - t0
    print(
        f"preset {args.preset}; tasks {' '.join(args.tasks)}; {args.episodes} scenes per task; "
        f"{len(eps)} episodes in {wall:.0f} s; BLAS threads {blas}; "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; load average "
        f"{load0[0]:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs"
    )
    for s in skipped:
        print(f"skipped scene {s['task']} seed {s['seed']}: {s['reason']}")
    for e in errors:
        print(
            f"episode error {e['task']} seed {e['seed']} {e['condition']} {e['method']}: "
            f"{e['error']}"
        )
    print_timing(summary["timing"], iso, t_lead)
    print_cells(summary["cells"], args.methods, args.conditions)
    if "reduction_pct" in summary:
        print_reductions(summary["reduction_pct"])
    if "table3" in summary:
        print_table3(summary["table3"])
    print_table2(summary["table2"], args.methods)
    print_paired(summary.get("paired", {}))
    print("\n== Failure reasons (result.reason up to its first ':'), per method ==")
    for m, counts in summary["failure_reasons"].items():
        print(f"{m:<14}{json.dumps(counts)}")
    print("\n== Rejection reasons (all conditions), per method ==")
    for m, counts in summary["rejection_reasons"].items():
        print(f"{m:<14}{json.dumps(counts)}")
    report = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "wall_s": wall,
        "blas_threads": blas,
        "load_average": [load0[0], os.getloadavg()[0]],
        "t_lead_s": t_lead,
        "aim_ms": AIM_MS,
        "skipped_scenes": skipped,
        "errors": errors,
        "isolated": iso,
        **summary,
        "episodes": eps,
    }
    write_json(args.out, report)
    print(f"\nwrote {args.out}")
    return report


if __name__ == "__main__":
    main()
