"""The switch between the numba kernels of :mod:`._minco_jit` and the numpy reference path.

The MINCO fast-path functions (``minco._factor`` and friends,
``sampling.sample_hat``/``integrate``/``power_tables``) ask :func:`kernels`
on every call: it returns the compiled kernel module, or None when the
numpy path is in force.  The kernels are on by default; set the
environment variable ``UAM_NO_JIT=1`` before the first import, call
:func:`set_enabled`, or use :func:`enabled` as a context manager to force
the numpy path (the tests compare the two).  numba is imported only on the
first kernel use (it costs ~0.4 s), so processes that never plan don't pay
for it; without numba installed the numpy path is used with one warning.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

ENV_VAR = "UAM_NO_JIT"

_state: dict[str, object] = {
    "on": os.environ.get(ENV_VAR, "").strip().lower() not in ("1", "true", "yes", "on"),
    "module": None,  # the kernel module once imported
    "missing": False,  # numba failed to import: never try again
}


def kernels() -> ModuleType | None:
    """The :mod:`._minco_jit` module when the kernels are on, else None (numpy path)."""
    if not _state["on"]:
        return None
    mod = _state["module"]
    return _load() if mod is None else mod


def _load() -> ModuleType | None:
    if _state["missing"]:
        return None
    try:
        from pipeline.planning import _minco_jit
    except ImportError as exc:  # numba missing or broken: stay correct, just slower
        warnings.warn(f"numba unavailable ({exc}); MINCO uses the numpy path", stacklevel=3)
        _state["missing"] = True
        return None
    _state["module"] = _minco_jit
    return _minco_jit


def available() -> bool:
    """Whether the kernels can run here (numba imports), whatever the switch says."""
    return _state["module"] is not None or _load() is not None


def is_enabled() -> bool:
    """Whether the fast-path functions currently use the numba kernels."""
    return kernels() is not None


def set_enabled(on: bool) -> bool:
    """Turn the kernels on or off for this process; returns the previous setting."""
    prev = bool(_state["on"])
    _state["on"] = bool(on)
    return prev


@contextmanager
def enabled(on: bool) -> Iterator[None]:
    """Run a block with the kernels on (``True``) or on the numpy path (``False``)."""
    prev = set_enabled(on)
    try:
        yield
    finally:
        set_enabled(prev)
