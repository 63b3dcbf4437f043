"""MINCO cost-and-gradient timing (issue 3); run on demand, prints figures (not a test).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_minco.py [--cold]

One evaluation = solve the banded system for s = 3 in 3-D, energy and its
gradient, a sampled velocity penalty (K = 16 intervals per piece), the time
cost and the full adjoint propagation to waypoints and durations.  Paths:

* ``jit``: the fused evaluation of :mod:`pipeline.planning.fused` (three
  compiled calls on per-problem work buffers: MINCO forward, the penalty
  kernel, integration and adjoint); ``core`` is
  :meth:`FusedEvaluator.raw`, ``problem`` is :meth:`Problem.cost_and_grad`
  (adds the argument and status checks), what L-BFGS actually calls;
* ``staged``: the fast-path functions one by one (``minco._factor`` ...,
  each a numba kernel), what :class:`Minco` and :meth:`Problem.result_at`
  still use; ``core`` only;
* ``numpy``: the same functions on the numpy reference path (what
  ``UAM_NO_JIT=1`` selects); ``problem`` is then the numpy
  :meth:`Problem.cost_and_grad`.

``penalty`` is the part spent in the velocity penalty (the
``_penalty_jit.norm_limit`` kernel for ``jit``, ``VelocityPenalty.evaluate``
in numpy otherwise).  The C++ reference (GCOPTER) takes about 4.6 us at
N = 10 and 44 us at N = 100 on one core ("quoted"); the aim is within 10x.
When g++ is available the script also compiles ``minco_ref.cpp`` (the same
evaluation in plain C++) and times it on this machine ("C++ here"), so the
ratio can be read without the difference between machines (and stops if a
path disagrees with it on the cost or the gradients).  ``--cold`` also
measures the compile from an empty numba cache in a subprocess (tens of
seconds; once per machine and source change otherwise, as ``cache=True``
keeps the compiled code).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from pipeline.planning import jitswitch
from pipeline.planning import minco as mc
from pipeline.planning.optimize import Problem, TrajectorySpec
from pipeline.planning.penalties import SmoothL1, VelocityPenalty
from pipeline.planning.sampling import integrate, power_tables, sample_hat
from pipeline.planning.timemap import duration_grad

CPP_US = {10: 4.6, 100: 44.0}
S, DIM, K = 3, 3, 16
V_MAX, WEIGHT, MU = 1.9, 1e3, 1e-2


def _inputs(n: int, rng: np.random.Generator):
    head = np.zeros((S, DIM))
    tail = np.zeros((S, DIM))
    tail[0] = [float(n), 0.0, 1.0]
    q = np.cumsum(np.ones((n - 1, DIM)), 0) + rng.normal(0.0, 0.2, (n - 1, DIM))
    return head, tail, q, rng.uniform(0.8, 1.2, n)


def core_eval(lay, fixed, T, pen: VelocityPenalty):
    """One cost-and-gradient evaluation through the fast-path functions."""
    tp, tinv = power_tables(T, 2 * S + 1)
    tpn = tp[:, : 2 * S]
    lu, piv = mc._factor(lay, tpn)
    chat = mc._solve(lay, lu, piv, fixed) * tpn
    j, g_c, g_t = mc._energy(chat, tp, tinv, S)
    x = sample_hat(chat, tinv, K, 3)
    v, grads = pen.evaluate({"base": x})
    grads = {n: {d: pen.weight * g for d, g in by.items()} for n, by in grads.items()}
    cp, gp, gtp = integrate(pen.weight * v, grads, {"base": x}, T, tp, tinv, K, {"base": 2 * S})
    g_fix, g_t = mc._propagate(lay, lu, piv, chat, tinv, g_c + gp["base"], g_t + gtp + 1.0)
    return j + cp + T.sum(), g_fix, g_t


def _samples(lay, fixed, T) -> np.ndarray:
    """The sampled derivatives the velocity penalty of :func:`core_eval` reads."""
    tp, tinv = power_tables(T, 2 * S + 1)
    lu, piv = mc._factor(lay, tp[:, : 2 * S])
    return sample_hat(mc._solve(lay, lu, piv, fixed) * tp[:, : 2 * S], tinv, K, 3)


def _time(fn, repeat: int = 7) -> float:
    number = max(1, int(0.2 / max(timeit.timeit(fn, number=20) / 20, 1e-7)))
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _compile_reference() -> Path | None:
    """Build minco_ref.cpp with g++ -O2 into a temporary folder (None without g++)."""
    gxx = shutil.which("g++")
    if gxx is None:
        return None
    out = Path(tempfile.mkdtemp()) / "minco_ref"
    src = Path(__file__).with_name("minco_ref.cpp")
    subprocess.run([gxx, "-O2", "-std=c++17", "-o", str(out), str(src)], check=True)
    return out


def _run_reference(exe: Path, head, tail, q, T) -> tuple[float, float, float, float]:
    """(cost, us per evaluation, dC/dT_0, dC/dq_0x) from the C++ program."""
    nums = [V_MAX, WEIGHT, MU, *head.ravel(), *tail.ravel(), *q.ravel(), *T]
    text = f"{len(T)} {K} " + " ".join(repr(float(v)) for v in nums)
    res = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    f = res.stdout.split()
    return float(f[1]), float(f[3]), float(f[5]), float(f[7])


def _first_call_seconds() -> float:
    """Seconds to the first fused evaluation: numba import plus cache load (or a cold compile)."""
    t0 = time.perf_counter()
    if not jitswitch.available():
        return math.nan
    with jitswitch.enabled(True):
        head, tail, q, T = inputs = _inputs(3, np.random.default_rng(1))
        prob, x = _problem(*inputs)
        prob.cost_and_grad(x)
        core_eval(mc.layout(S, 3), np.concatenate([head, q, tail]), T, prob.penalties[0])
    return time.perf_counter() - t0


def _cold_compile_seconds() -> float:
    """:func:`_first_call_seconds` in a fresh process with an empty numba cache."""
    code = "from benchmarks.bench_minco import _first_call_seconds as f; print(f())"
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True
        )
    return float(out.stdout.split()[-1]) if out.returncode == 0 else math.nan


def _problem(head, tail, q, T):
    """The benchmark's evaluation as a :class:`Problem` (time weight 1) and its variables."""
    pen = VelocityPenalty(V_MAX, "base", weight=WEIGHT, fn=SmoothL1(MU))
    prob = Problem([TrajectorySpec("base", S, head, tail, q)], T, [pen], n_intervals=K)
    return prob, prob.initial_guess()


def _staged_row(lay, fixed, T, pen, samples, t_prob: float) -> tuple:
    """The row of :func:`_time_paths` for :func:`core_eval` on the current path."""
    cost, g_fix, g_t = core_eval(lay, fixed, T, pen)
    t_core = _time(lambda: core_eval(lay, fixed, T, pen))
    return t_core, t_prob, _time(lambda: pen.evaluate(samples)), cost, g_t[0], g_fix[0, S]


def _time_paths(n: int, rng: np.random.Generator) -> tuple[dict, tuple]:
    """{path: (core us, problem us, penalty us, cost, dC/dT_0, dC/dq_0x)} and the inputs."""
    head, tail, q, T = inputs = _inputs(n, rng)
    prob, x = _problem(*inputs)
    pen = prob.penalties[0]
    lay = mc.layout(S, n)
    fixed = np.concatenate([head, q, tail])
    samples = {"base": _samples(lay, fixed, T)}
    out = {}
    if jitswitch.available():
        with jitswitch.enabled(True):
            ev = prob.fused_evaluator()
            grad = np.empty(x.size)
            cost = ev.raw(x, grad)
            kernel, args = ev._calls[0]  # the velocity penalty's kernel on the fused buffers
            t_core = _time(lambda: ev.raw(x, grad))
            t_prob = _time(lambda: prob.cost_and_grad(x))
            t_pen = _time(lambda: kernel(*args))
            out["jit"] = (t_core, t_prob, t_pen, cost, ev.duration_grad[0], grad[0])
            out["staged"] = _staged_row(lay, fixed, T, pen, samples, math.nan)
    with jitswitch.enabled(False):
        c_prob, g_prob = prob.cost_and_grad(x)
        t_prob = _time(lambda: prob.cost_and_grad(x))
        out["numpy"] = _staged_row(lay, fixed, T, pen, samples, t_prob)
        assert np.isclose(c_prob, out["numpy"][3], rtol=1e-12)  # the problem is core_eval's
        assert np.isclose(g_prob[-n] / duration_grad(x[-n]), out["numpy"][4], rtol=1e-9)
    return out, (head, tail, q, T)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", action="store_true", help="also time a cold numba compile")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    exe = _compile_reference()
    first = _first_call_seconds()
    print(f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; s={S}, dim={DIM}, K={K}")
    print(f"first kernel call {first:.2f} s (numba import + cache load)")
    if args.cold:
        print(f"cold compile {_cold_compile_seconds():.1f} s (empty numba cache, fresh process)")
    cols = ("core us", "/quoted", "/C++ here", "problem us", "/quoted", "/C++ here", "penalty us")
    print(f"{'N':>5} {'path':<9}" + "".join(f" {c:>10}" for c in cols))
    for n in (10, 100):
        res, (head, tail, q, T) = _time_paths(n, rng)
        ref = CPP_US[n]
        c_us = math.nan
        if exe:
            c_cost, c_us, c_gt, c_gq = _run_reference(exe, head, tail, q, T)
            for cost, g_t0, g_q0 in (r[3:] for r in res.values()):
                assert np.isclose(c_cost, cost, rtol=1e-9), (c_cost, cost)
                assert np.isclose(c_gt, g_t0, rtol=1e-7) and np.isclose(c_gq, g_q0, rtol=1e-7)
        for path, (t_core, t_prob, t_pen, *_) in res.items():
            nums = (t_core, t_core / ref, t_core / c_us, t_prob, t_prob / ref, t_prob / c_us, t_pen)
            print(f"{n:>5} {path:<9}" + "".join(_cell(v) for v in nums))
        if exe:
            print(f"{n:>5} {'C++ here':<9} {c_us:10.1f} {c_us / ref:10.1f} {1.0:10.1f}")
        active = _active_fraction(head, tail, q, T)
        print(f"      (speed limit active at {100 * active:.0f}% of samples)")


def _cell(v: float) -> str:
    return f" {v:10.1f}" if math.isfinite(v) else f" {'-':>10}"


def _active_fraction(head, tail, q, T) -> float:
    traj = mc.Minco.solve(S, head, tail, q, T).trajectory
    _, (v,) = traj.sample(float(T.min()) / K, orders=(1,))
    return float(np.mean(np.linalg.norm(v, axis=1) > V_MAX))


if __name__ == "__main__":
    main()
