"""The Ray backend of :mod:`pipeline.infra.executor` (``ray`` is imported only here).

Connects to the cluster at ``address`` (``"auto"`` or ``ray://...``) or starts
a local instance with ``workers`` CPUs, and shuts down only what it started.
Ray writes its session files under ``/tmp/ray`` and a token under ``~/.ray``.
"""

from __future__ import annotations

import os

from pipeline.infra.executor import GRACE_S, Executor, call_task, failed


class RayExecutor(Executor):
    """One Ray task (one CPU) per :class:`~pipeline.infra.executor.Task`."""

    def __init__(self, workers: int = 2, task_timeout_s: float | None = None, address=None):
        super().__init__(workers, task_timeout_s)
        self.address = address
        self._started = False
        self._remote = None

    def __enter__(self) -> RayExecutor:
        self._init()
        return self

    def _init(self) -> None:
        import ray

        if not ray.is_initialized():
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            kwargs = {"address": self.address} if self.address else {"num_cpus": self.workers}
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
            self._started = True
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=0)(call_task)

    def _map(self, fn, tasks, bar):
        import ray

        self._init()
        refs = {self._remote.remote(fn, t, self.task_timeout_s): i for i, t in enumerate(tasks)}
        results = [None] * len(tasks)
        pending = list(refs)
        patience = self.task_timeout_s + GRACE_S if self.task_timeout_s else None
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=patience)
            if not done:  # nothing finished within timeout + grace: hung workers
                for ref in pending:
                    ray.cancel(ref, force=True)
                    results[refs[ref]] = failed(tasks[refs[ref]].id, "Ray task hung; cancelled")
                break
            for ref in done:
                i = refs[ref]
                try:
                    results[i] = ray.get(ref)
                except Exception as e:  # the worker died or the task could not be shipped
                    results[i] = failed(tasks[i].id, f"{type(e).__name__}: {e}")
                bar.update(1)
        return results

    def close(self) -> None:
        if self._started:
            import ray

            ray.shutdown()
            self._started = False
        self._remote = None
