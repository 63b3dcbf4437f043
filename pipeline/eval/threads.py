"""The evaluation's trials run one to a core: one torch and one BLAS thread in each.

The executor already runs one trial per core, and oversubscribed threads made the
realization several times slower.  The thread count does not change a trial's result,
so this module is not part of the trials' code fingerprints.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from threadpoolctl import threadpool_limits


def single_threaded(build: Callable[[Path, Mapping], dict], folder: Path, inputs: Mapping) -> dict:
    """``build(folder, inputs)`` with one torch thread and one BLAS thread."""
    import torch  # lazy: only the trials need torch

    torch.set_num_threads(1)
    with threadpool_limits(1):
        return build(folder, inputs)
