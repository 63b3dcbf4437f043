"""One torch thread and one BLAS thread for a block of work, and the counts restored after.

Trials and rollouts run one to a core (the executor spreads them over processes), and
oversubscribed threads made the realization several times slower.  The counts the process
had come back when the block ends: with the serial executor the work runs in the stage's
own process, which goes on with other work (the aggregate stage retrains its policy
there), and that work must run with the threads it has when the block ran in a worker:
a torch thread count left at one changed the retrained policy's last bits.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """One torch intra-op thread and one BLAS thread inside the block."""
    import torch  # lazy: only the trials and rollouts need torch
    from threadpoolctl import threadpool_limits  # lazy: beside torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with threadpool_limits(1):
            yield
    finally:
        torch.set_num_threads(before)
