"""MINCO cost-and-gradient timing (issue 3); run on demand, prints figures (not a test).

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_minco.py

One evaluation = solve the banded system for s = 3 in 3-D, energy and its
gradient, a sampled velocity penalty (K = 16 intervals per piece), and the
full adjoint propagation to waypoints and durations.  ``core`` calls the
fast-path functions directly; ``problem`` is :meth:`Problem.cost_and_grad`
(adds the time map and variable packing), what L-BFGS actually calls.
Both are timed on the numba kernels (``jit``, the default) and on the numpy
reference path (``numpy``, what ``UAM_NO_JIT=1`` selects); ``penalty`` is
the part of ``core`` spent in ``VelocityPenalty.evaluate`` (numpy in
:mod:`pipeline.planning.penalties` on both paths).
The C++ reference (GCOPTER) takes about 4.6 us at N = 10 and 44 us at
N = 100 on one core ("quoted").  When g++ is available the script also
compiles ``minco_ref.cpp`` (the same evaluation in plain C++) and times it
on this machine ("C++ here"), so the ratio can be read without the
difference between machines (and stops if either path disagrees with it on
the cost or the gradients).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

from pipeline.planning import _jit
from pipeline.planning import minco as mc
from pipeline.planning.optimize import Problem, TrajectorySpec
from pipeline.planning.penalties import SmoothL1, VelocityPenalty
from pipeline.planning.sampling import integrate, power_tables, sample_hat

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
    """Seconds to the first kernel result: numba import plus cache load (or a cold compile)."""
    t0 = time.perf_counter()
    if not _jit.available():
        return math.nan
    with _jit.enabled(True):
        head, tail, q, T = _inputs(3, np.random.default_rng(1))
        pen = VelocityPenalty(V_MAX, "base", weight=WEIGHT, fn=SmoothL1(MU))
        core_eval(mc.layout(S, 3), np.concatenate([head, q, tail]), T, pen)
    return time.perf_counter() - t0


def _time_paths(n: int, rng: np.random.Generator) -> tuple[dict, tuple]:
    """{path: (core us, problem us, penalty us, cost, dC/dT_0, dC/dq_0x)} and the inputs."""
    head, tail, q, T = _inputs(n, rng)
    pen = VelocityPenalty(V_MAX, "base", weight=WEIGHT, fn=SmoothL1(MU))
    lay = mc.layout(S, n)
    fixed = np.concatenate([head, q, tail])
    prob = Problem([TrajectorySpec("base", S, head, tail, q)], T, [pen], n_intervals=K)
    x = prob.initial_guess()
    out = {}
    for path, on in (("jit", True), ("numpy", False)):
        if on and not _jit.available():
            continue
        with _jit.enabled(on):
            cost, g_fix, g_t = core_eval(lay, fixed, T, pen)
            t_core = _time(lambda lay=lay, f=fixed, T=T, p=pen: core_eval(lay, f, T, p))
            t_prob = _time(lambda prob=prob, x=x: prob.cost_and_grad(x))
            samples = {"base": _samples(lay, fixed, T)}
            t_pen = _time(lambda p=pen, s=samples: p.evaluate(s))
        out[path] = (t_core, t_prob, t_pen, cost, g_t[0], g_fix[0, S])
    return out, (head, tail, q, T)


def main() -> None:
    rng = np.random.default_rng(0)
    exe = _compile_reference()
    first = _first_call_seconds()
    print(f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}; s={S}, dim={DIM}, K={K}")
    print(f"first kernel call {first:.2f} s (numba import + cache load; compiles once per machine)")
    cols = ("core us", "/quoted", "/C++ here", "problem us", "/quoted", "penalty us")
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
            nums = (t_core, t_core / ref, t_core / c_us, t_prob, t_prob / ref, t_pen)
            print(f"{n:>5} {path:<9}" + "".join(f" {v:10.1f}" for v in nums))
        if exe:
            print(f"{n:>5} {'C++ here':<9} {c_us:10.1f} {c_us / ref:10.1f} {1.0:10.1f}")
        active = _active_fraction(head, tail, q, T)
        print(f"      (speed limit active at {100 * active:.0f}% of samples)")


def _active_fraction(head, tail, q, T) -> float:
    traj = mc.Minco.solve(S, head, tail, q, T).trajectory
    _, (v,) = traj.sample(float(T.min()) / K, orders=(1,))
    return float(np.mean(np.linalg.norm(v, axis=1) > V_MAX))


if __name__ == "__main__":
    main()
