"""One BLAS kernel on every x86-64 machine, so the expert's plans are the same bytes there.

numpy and scipy each bring an OpenBLAS built for many CPUs, which picks its kernels for
the CPU it starts on (``DYNAMIC_ARCH``): "Haswell" kernels on this project's AMD EPYC
machines, "SkylakeX" ones on an Intel CPU with AVX-512.  The kernels round differently in
the last bits, and the planner's optimisation amplifies that: the plan stage's rollouts
on the smoke scenes differ in every file between ``OPENBLAS_CORETYPE=Haswell`` and
``=SkylakeX`` (or ``=Sandybridge``) on one machine, while 1, 2 or 8 BLAS threads give the
same bytes.  A borderline episode (pad forces just under the 0.20 N keep threshold) can
then be kept on one machine and rejected on another.

:func:`pin_blas_kernel` sets ``OPENBLAS_CORETYPE=Haswell`` (what this project's machines
pick by themselves, so their outputs do not change) before numpy loads, on x86-64 CPUs
that have AVX2 and FMA, which those kernels need.  A value the user set is kept, and
nothing is set on other CPUs (their results may differ in the last bits).  The DVC stages
call it first (``stages/__init__.py``), and worker processes inherit the variable.
This module imports nothing outside the standard library.
"""

from __future__ import annotations

import os
import platform
import sys

ENV = "OPENBLAS_CORETYPE"
CORETYPE = "Haswell"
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


def pin_blas_kernel(cpuinfo: str = "/proc/cpuinfo") -> str | None:
    """Set ``OPENBLAS_CORETYPE`` (module doc); the value in force, or None where none is
    set (another CPU, or numpy already loaded, when the variable would come too late)."""
    if ENV in os.environ:
        return os.environ[ENV]
    if "numpy" in sys.modules:
        return None
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    if not NEEDS <= cpu_flags(cpuinfo):
        return None
    os.environ[ENV] = CORETYPE
    return CORETYPE
