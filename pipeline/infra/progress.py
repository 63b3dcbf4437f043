"""Progress bars that are quiet under CI and when stderr is not a terminal."""

from __future__ import annotations

import os
import sys

from tqdm import tqdm


def quiet() -> bool:
    """True under CI (``CI`` set) or when stderr is not an interactive terminal."""
    return bool(os.environ.get("CI")) or not sys.stderr.isatty()


def progress_bar(total: float, desc: str, unit: str = "it", **kwargs) -> tqdm:
    """A tqdm bar for long work; disabled where :func:`quiet` says so."""
    return tqdm(total=total, desc=desc, unit=unit, disable=quiet(), dynamic_ncols=True, **kwargs)
