"""One BLAS kernel on every x86-64 machine, and one BLAS thread in every stage process.

numpy and scipy each bring an OpenBLAS built for many CPUs, which picks its kernels for
the CPU it starts on (``DYNAMIC_ARCH``): "Haswell" kernels on this project's AMD EPYC
machines, "SkylakeX" ones on an Intel CPU with AVX-512.  The kernels round differently in
the last bits, and the planner's optimisation amplifies that: the plan stage's rollouts
on the smoke scenes differ in every file between ``OPENBLAS_CORETYPE=Haswell`` and
``=SkylakeX`` (or ``=Sandybridge``) on one machine.  A borderline episode (pad forces
just under the 0.20 N keep threshold) can then be kept on one machine and rejected on
another.  The thread count matters too: 1, 2 or 8 BLAS threads gave the same bytes when
this was first measured, but on 2026-12-25 (1725c48) the smoke episode ``grasp_bottle/0``
planned with two threads differed in its last bits from the one-thread plan.

:func:`pin_blas_kernel` sets ``OPENBLAS_CORETYPE=Haswell`` (what this project's machines
pick by themselves, so their outputs do not change) before numpy loads, on x86-64 CPUs
that have AVX2 and FMA, which those kernels need.  A value the user set is kept, and
nothing is set on other CPUs (their results may differ in the last bits).

It also sets ``OPENBLAS_NUM_THREADS=1`` (unless the user set it).  Two worker processes on
two cores, each with OpenBLAS's default of a thread per core, once made an evaluation trial
400 times slower: its expert plan spent minutes in scipy's threaded ``dtrtrs`` waiting for
descheduled BLAS threads (py-spy: ``exec_blas_async_wait``), because ``threadpool_limits(1)``
in the trial had run before scipy's OpenBLAS was loaded.  The work is spread over
processes, not BLAS threads (and one thread everywhere gives everywhere the same bytes).

The DVC stages call :func:`pin_blas` first (``stages/__init__.py``), and worker processes
inherit the variables.  This module imports nothing outside the standard library.
"""

from __future__ import annotations

import os
import platform
import sys

ENV = "OPENBLAS_CORETYPE"
CORETYPE = "Haswell"
THREADS_ENV = "OPENBLAS_NUM_THREADS"
NEEDS = frozenset({"avx2", "fma"})  # what the Haswell kernels execute


def cpu_flags(cpuinfo: str = "/proc/cpuinfo") -> frozenset[str]:
    """The first processor's feature flags in ``cpuinfo`` (empty if unreadable)."""
    try:
        with open(cpuinfo, encoding="utf-8") as f:
            for line in f:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


def worker_variables(cpuinfo: str = "/proc/cpuinfo") -> dict[str, str]:
    """The BLAS variables a stage process hands its workers (what :func:`pin_blas` sets
    there, or the user's own values), without setting them: for a process whose numpy is
    loaded already and which starts workers of its own (a test, a benchmark)."""
    out = {THREADS_ENV: os.environ.get(THREADS_ENV, "1")}
    kernel = os.environ.get(ENV) or _kernel_for(cpuinfo)
    if kernel is not None:
        out[ENV] = kernel
    return out


def _kernel_for(cpuinfo: str) -> str | None:
    """:data:`CORETYPE` on an x86-64 CPU with the flags its kernels need, else None."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    return CORETYPE if NEEDS <= cpu_flags(cpuinfo) else None


def pin_blas(cpuinfo: str = "/proc/cpuinfo") -> str | None:
    """One BLAS thread (``OPENBLAS_NUM_THREADS=1`` unless set) and :func:`pin_blas_kernel`;
    returns the kernel in force (or None)."""
    if "numpy" not in sys.modules:
        os.environ.setdefault(THREADS_ENV, "1")
    return pin_blas_kernel(cpuinfo)


def pin_blas_kernel(cpuinfo: str = "/proc/cpuinfo") -> str | None:
    """Set ``OPENBLAS_CORETYPE`` (module doc); the value in force, or None where none is
    set (another CPU, or numpy already loaded, when the variable would come too late)."""
    if ENV in os.environ:
        return os.environ[ENV]
    if "numpy" in sys.modules:
        return None
    kernel = _kernel_for(cpuinfo)
    if kernel is not None:
        os.environ[ENV] = kernel
    return kernel
