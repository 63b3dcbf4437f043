"""The Ray backend of :mod:`pipeline.infra.executor` (``ray`` is imported only here).

Connects to the cluster at ``address`` (``"auto"``, ``host:port`` or ``ray://...``; with
``"auto"`` Ray reads ``$RAY_ADDRESS`` first, then the cluster started on this machine) or
starts a local instance of its own with ``workers`` CPUs (never joining a cluster it finds),
and shuts down only what it started.

**The same bytes on every node.**  A worker on a node that someone else started with
``ray start`` does not inherit this process's environment, so the variables that decide
a result's last bits (:data:`FORWARDED_ENV`: the BLAS kernel and thread count that
:func:`pipeline.infra.blas.pin_blas` set, MuJoCo's GL backend) travel with every task in
its ``runtime_env``.

**A dead worker or node costs a retry, not the stage.**  A task whose worker process or
node dies is run again on a live node, up to :data:`RETRIES` times (Ray's own
``max_retries``; an error inside the task is a failed result, never retried).  That is
safe because a task builds one shard in a temporary folder and renames it into place
(:func:`pipeline.infra.shards.build_shard`); the retry removes what the dead one left.

Every node must see the same paths: a task runs in the driver's working folder (the
repository, whose relative data paths the stages use), so the repository must sit at the
same absolute path on every node, on a shared filesystem (NFS, or one machine), with the
same code and virtual environment.  Ray writes its session files
under ``/tmp/ray`` and a token under ``~/.ray``.  :attr:`RayExecutor.nodes` counts the
tasks each node ran (each ``map`` logs its own count).
"""

from __future__ import annotations

import logging
import os
from collections import Counter

from pipeline.infra import blas
from pipeline.infra.executor import GRACE_S, Executor, call_task, failed

log = logging.getLogger(__name__)

RETRIES = 3  # runs of a task whose worker or node died, beyond the first
FORWARDED_ENV = (  # what decides a result's bytes and must be the driver's on every node
    blas.ENV,
    blas.THREADS_ENV,
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "MUJOCO_GL",
    "PYOPENGL_PLATFORM",
)


def forwarded_env(environ=os.environ) -> dict[str, str]:
    """The :data:`FORWARDED_ENV` variables set in ``environ``."""
    return {k: environ[k] for k in FORWARDED_ENV if k in environ}


def call_on_node(fn, task, timeout_s, cwd: str):
    """:func:`~pipeline.infra.executor.call_task` on a Ray worker, in the driver's working
    folder ``cwd`` (the stages' relative data paths), with the node's id."""
    import ray  # lazy: ray, only on this path

    os.chdir(cwd)
    return call_task(fn, task, timeout_s), ray.get_runtime_context().get_node_id()


class RayExecutor(Executor):
    """One Ray task (one CPU) per :class:`~pipeline.infra.executor.Task`."""

    def __init__(self, workers: int = 2, task_timeout_s: float | None = None, address=None):
        super().__init__(workers, task_timeout_s)
        self.address = address
        self.nodes: Counter[str] = Counter()  # node id -> tasks it finished
        self._started = False
        self._remote = None

    def __enter__(self) -> RayExecutor:
        self._init()
        return self

    def _init(self) -> None:
        import ray  # lazy: ray, only on this path

        if not ray.is_initialized():
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            # "local": a new instance even where a cluster of this machine is known
            local = {"address": "local", "num_cpus": self.workers}
            kwargs = {"address": self.address} if self.address else local
            ray.init(
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": forwarded_env()},
                **kwargs,
            )
            self._started = True
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=RETRIES)(call_on_node)

    def _map(self, fn, tasks, bar):
        import ray  # lazy: ray, only on this path

        self._init()
        cwd, timeout = os.getcwd(), self.task_timeout_s
        refs = {self._remote.remote(fn, t, timeout, cwd): i for i, t in enumerate(tasks)}
        results = [None] * len(tasks)
        nodes: Counter[str] = Counter()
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
                    results[i], node = ray.get(ref)
                    nodes[node] += 1
                except Exception as e:  # retries spent, or the task could not be shipped
                    results[i] = failed(tasks[i].id, f"{type(e).__name__}: {e}")
                bar.update(1)
        self.nodes.update(nodes)
        log.info("ray: %d tasks ran on %d nodes", sum(nodes.values()), len(nodes))
        return results

    def close(self) -> None:
        if self._started:
            import ray  # lazy: ray, only on this path

            ray.shutdown()
            self._started = False
        self._remote = None
