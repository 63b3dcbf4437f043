"""The evaluation's trials run one to a core: one torch and one BLAS thread in each
(:func:`pipeline.infra.threads.one_thread`).

The thread count does not change a trial's result, so this module is not part of the
trials' code fingerprints.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from pipeline.infra.threads import one_thread


def single_threaded(build: Callable[[Path, Mapping], dict], folder: Path, inputs: Mapping) -> dict:
    """``build(folder, inputs)`` with one torch thread and one BLAS thread."""
    with one_thread():
        return build(folder, inputs)
