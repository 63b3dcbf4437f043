"""Fan per-episode work out: in-process, a local process pool, or Ray.

    with make_executor(cfg.executor) as ex:
        results = ex.map(build_one, [Task("grasp_bottle/7", (args,)), ...], desc="scenes")

Every backend runs ``fn(*task.args)`` through :func:`call_task`, which times
the call, enforces the per-task timeout (``SIGALRM`` in the worker's main
thread) and turns an exception into a failed :class:`TaskResult` carrying the
task id and the reason, so nothing is dropped silently.  ``map`` returns the
results in input order; ``run`` returns the values and raises
:class:`TaskFailures` (naming every failed id) once all tasks have finished.
A worker that hangs in C code past the timeout plus a grace period, or dies,
fails the tasks still in flight.  Task functions must be importable
module-level functions (they are pickled by reference).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import signal
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from pipeline.infra.progress import progress_bar

GRACE_S = 30.0  # past the task timeout, a silent worker is considered hung


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args)``, reported under ``id``."""

    id: str
    args: tuple = ()


@dataclass(frozen=True)
class TaskResult:
    """The outcome of one task: a value, or an error (``"Type: message"`` plus traceback)."""

    id: str
    value: Any = None
    error: str | None = None
    seconds: float = 0.0
    detail: str = field(default="", repr=False)

    @property
    def ok(self) -> bool:
        return self.error is None


class TaskTimeout(Exception):
    """A task ran past the executor's per-task timeout."""


class TaskFailures(RuntimeError):
    """Some tasks failed; ``failures`` holds their results (ids and reasons)."""

    def __init__(self, failures: Sequence[TaskResult], total: int):
        self.failures = list(failures)
        lines = [f"  {r.id}: {r.error}" for r in self.failures[:20]]
        more = len(self.failures) - len(lines)
        tail = [f"  ... and {more} more"] if more > 0 else []
        super().__init__(
            f"{len(self.failures)} of {total} tasks failed:\n" + "\n".join(lines + tail)
        )


def _on_alarm(signum, frame):
    raise TaskTimeout


def call_task(fn: Callable, task: Task, timeout_s: float | None) -> TaskResult:
    """Run ``fn(*task.args)``, timed and guarded; never raises an ``Exception``."""
    use_alarm = bool(timeout_s) and threading.current_thread() is threading.main_thread()
    t0 = time.perf_counter()
    if use_alarm:
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        value = fn(*task.args)
    except TaskTimeout:
        return failed(task.id, f"TaskTimeout: ran past the {timeout_s:g} s timeout", t0)
    except Exception as e:
        return failed(task.id, f"{type(e).__name__}: {e}", t0, traceback.format_exc(limit=-4))
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    return TaskResult(task.id, value=value, seconds=time.perf_counter() - t0)


def failed(task_id: str, reason: str, t0: float | None = None, detail: str = "") -> TaskResult:
    """A failed result for ``task_id``."""
    seconds = time.perf_counter() - t0 if t0 is not None else 0.0
    return TaskResult(task_id, error=reason, seconds=seconds, detail=detail)


class Executor:
    """The interface: ``map``/``run`` over tasks; a context manager owning its workers."""

    def __init__(self, workers: int = 1, task_timeout_s: float | None = None):
        self.workers = workers
        self.task_timeout_s = task_timeout_s

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Release the workers (a no-op for the serial executor)."""

    def map(self, fn: Callable, tasks: Sequence[Task], desc: str = "tasks") -> list[TaskResult]:
        """One :class:`TaskResult` per task, in input order."""
        _check_ids(tasks)
        if not tasks:
            return []
        with progress_bar(len(tasks), desc, unit="task") as bar:
            return self._map(fn, list(tasks), bar)

    def run(self, fn: Callable, tasks: Sequence[Task], desc: str = "tasks") -> list[Any]:
        """The values in input order; :class:`TaskFailures` if any task failed."""
        results = self.map(fn, tasks, desc)
        bad = [r for r in results if not r.ok]
        if bad:
            raise TaskFailures(bad, len(results))
        return [r.value for r in results]

    def _map(self, fn, tasks, bar) -> list[TaskResult]:
        raise NotImplementedError


def _check_ids(tasks: Sequence[Task]) -> None:
    seen: set[str] = set()
    for t in tasks:
        if t.id in seen:
            raise ValueError(f"executor: duplicate task id {t.id!r}")
        seen.add(t.id)


class SerialExecutor(Executor):
    """In-process, in order: for tests and debugging (breakpoints work)."""

    def _map(self, fn, tasks, bar):
        out = []
        for task in tasks:
            out.append(call_task(fn, task, self.task_timeout_s))
            bar.update(1)
        return out


class ProcessExecutor(Executor):
    """A local pool of ``workers`` spawned processes, started on first use."""

    def __init__(self, workers: int = 2, task_timeout_s: float | None = None):
        super().__init__(workers, task_timeout_s)
        self._pool: cf.ProcessPoolExecutor | None = None

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context("spawn")
            self._pool = cf.ProcessPoolExecutor(self.workers, mp_context=ctx)
        return self._pool

    def _map(self, fn, tasks, bar):
        pool = self._get_pool()
        futures = {
            pool.submit(call_task, fn, t, self.task_timeout_s): i for i, t in enumerate(tasks)
        }
        results: list[TaskResult | None] = [None] * len(tasks)
        pending, broken = set(futures), False
        while pending:
            done, pending = cf.wait(pending, self._patience(), return_when=cf.FIRST_COMPLETED)
            if not done:  # every worker silent past timeout + grace: hung in C code
                self._terminate()
                for f in pending:
                    results[futures[f]] = failed(tasks[futures[f]].id, "worker hung; terminated")
                break
            for f in done:
                i = futures[f]
                try:
                    results[i] = f.result()
                except Exception as e:  # the worker died (BrokenProcessPool) or pickling failed
                    broken |= isinstance(e, BrokenProcessPool)
                    results[i] = failed(tasks[i].id, f"{type(e).__name__}: {e}")
                bar.update(1)
        if broken:  # a dead pool cannot take more work: start afresh next time
            self._terminate()
        return results

    def _patience(self) -> float | None:
        return self.task_timeout_s + GRACE_S if self.task_timeout_s else None

    def _terminate(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.kill()
        pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def make_executor(cfg) -> Executor:
    """The executor an :class:`~pipeline.config.schema.ExecutorConfig` asks for."""
    timeout = float(cfg.task_timeout_s)
    if cfg.kind == "serial":
        return SerialExecutor(1, timeout)
    if cfg.kind == "process":
        return ProcessExecutor(cfg.workers, timeout)
    if cfg.kind == "ray":
        from pipeline.infra.executor_ray import RayExecutor  # lazy: loads ray

        return RayExecutor(cfg.workers, timeout, address=cfg.ray_address)
    raise ValueError(f"executor.kind: unknown {cfg.kind!r} (serial, process, ray)")
