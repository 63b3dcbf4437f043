"""The switch between the numba kernels (:mod:`._minco_jit`, :mod:`._fused_jit`) and numpy.

The MINCO fast-path functions (``minco._factor`` and friends,
``sampling.sample_hat``/``integrate``/``power_tables``) ask :func:`kernels`
on every call: it returns the compiled kernel module, or None when the
numpy path is in force; :meth:`.optimize.Problem.cost_and_grad` asks
:func:`fused` for the one-call evaluation of :mod:`.fused`, and the scene's
distances ask :func:`sdf` for :mod:`._sdf_jit`, the expert's clearance penalty
:func:`clearance` for :mod:`._clearance_jit`.  The kernels
are on by default; set the
environment variable ``UAM_NO_JIT=1`` before the first import, call
:func:`set_enabled`, or use :func:`enabled` as a context manager to force
the numpy path (the tests compare the two).  numba is imported only on the
first kernel use (it costs ~0.4 s), so processes that never plan don't pay
for it; without numba installed the numpy path is used with one warning.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import warnings
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

ENV_VAR = "UAM_NO_JIT"

_state: dict[str, object] = {
    "on": os.environ.get(ENV_VAR, "").strip().lower() not in ("1", "true", "yes", "on"),
    "module": None,  # the kernel module once imported
    "missing": False,  # numba failed to import: never try again
    # and, once imported by _lazy, "fused", "sdf", ...: the other kernel modules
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
        from pipeline.planning import _minco_jit  # lazy: the switch loads numba on first use
    except ImportError as exc:  # numba missing or broken: stay correct, just slower
        warnings.warn(f"numba unavailable ({exc}); MINCO uses the numpy path", stacklevel=3)
        _state["missing"] = True
        return None
    _state["module"] = _minco_jit
    return _minco_jit


def _lazy(name: str) -> ModuleType | None:
    """The kernel module ``._<name>_jit`` when the kernels are on (numba, on first use)."""
    if kernels() is None:
        return None
    mod = _state.get(name)
    if mod is None:
        mod = _state[name] = importlib.import_module(f"pipeline.planning._{name}_jit")
    return mod


def fused() -> ModuleType | None:
    """The :mod:`._fused_jit` module (one call per Problem evaluation) when the kernels are on."""
    return _lazy("fused")


def sdf() -> ModuleType | None:
    """The :mod:`._sdf_jit` module (the scene's distances) when the kernels are on."""
    return _lazy("sdf")


def clearance() -> ModuleType | None:
    """The :mod:`._clearance_jit` module (the whole-body clearance penalty with its
    kinematics) when the kernels are on."""
    return _lazy("clearance")


def stamp_caches(dispatchers: Iterable, module_names: Iterable[str]) -> None:
    """Tie the on-disk numba caches of ``dispatchers`` to the sources of ``module_names``.

    numba invalidates a cached function only when its own file changes, not
    when a kernel it calls from another file does; mixing a digest of every
    named module of this package into the cache's source stamp makes an
    edit of any of them recompile.  Best effort: numba internals may change,
    and then caching simply behaves as numba's default.
    """
    here = Path(__file__).parent
    digest = hashlib.sha256()
    for name in module_names:
        digest.update((here / f"{name}.py").read_bytes())
    for disp in dispatchers:
        cache_file = getattr(getattr(disp, "_cache", None), "_cache_file", None)
        stamp = getattr(cache_file, "_source_stamp", None)
        if stamp is not None:
            cache_file._source_stamp = (stamp, digest.hexdigest())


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
