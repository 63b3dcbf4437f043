"""The executor interface: order, failures with ids and reasons, timeouts; serial and pool
(Ray: tests/infra/test_executor_ray.py)."""

from __future__ import annotations

import os
import time

import pytest

from pipeline.config import load_config
from pipeline.infra.executor import (
    ProcessExecutor,
    SerialExecutor,
    Task,
    TaskFailures,
    make_executor,
)

# Module-level task functions: they are pickled by reference into the workers.


def square_or_fail(x: int) -> int:
    """x squared; raises for 3, sleeps past any short timeout for 4."""
    if x == 3:
        raise ValueError(f"three is refused (x={x})")
    if x == 4:
        time.sleep(30)
    time.sleep(0.01 * (5 - x))  # finish out of order
    return x * x


def worker_pid(_: int) -> int:
    return os.getpid()


def die_on_two(x: int) -> int:
    if x == 2:
        os._exit(3)  # the worker process dies without a Python exception
    time.sleep(0.5)
    return x


TASKS = [Task(f"t{i}", (i,)) for i in range(6)]


def check_outcomes(results) -> None:
    assert [r.id for r in results] == [t.id for t in TASKS]  # input order
    assert [r.value for r in results if r.ok] == [0, 1, 4, 25]
    by_id = {r.id: r for r in results}
    assert by_id["t3"].error == "ValueError: three is refused (x=3)"
    assert "square_or_fail" in by_id["t3"].detail  # the traceback is kept
    assert by_id["t4"].error.startswith("TaskTimeout: ran past the 1 s timeout")
    assert 0.9 < by_id["t4"].seconds < 5


def test_the_serial_executor_keeps_order_and_reports_failures_and_timeouts():
    with SerialExecutor(1, task_timeout_s=1.0) as ex:
        check_outcomes(ex.map(square_or_fail, TASKS))


def test_the_process_pool_does_the_same_in_two_worker_processes():
    with ProcessExecutor(2, task_timeout_s=1.0) as ex:
        check_outcomes(ex.map(square_or_fail, TASKS))
        pids = set(ex.run(worker_pid, [Task(str(i), (i,)) for i in range(8)]))
    assert os.getpid() not in pids and 1 <= len(pids) <= 2


def test_a_dying_worker_fails_its_task_by_id_and_the_pool_recovers():
    with ProcessExecutor(2, task_timeout_s=5.0) as ex:
        results = ex.map(die_on_two, [Task(f"d{i}", (i,)) for i in range(4)])
        assert "BrokenProcessPool" in {r.id: r for r in results}["d2"].error
        assert all(r.id == f"d{i}" for i, r in enumerate(results))
        assert ex.run(square_or_fail, [Task("again", (2,))]) == [4]


def test_run_raises_naming_every_failed_task_after_all_have_finished():
    with SerialExecutor(1, task_timeout_s=1.0) as ex, pytest.raises(TaskFailures) as info:
        ex.run(square_or_fail, TASKS)
    assert "2 of 6 tasks failed" in str(info.value)
    assert "t3: ValueError" in str(info.value) and "t4: TaskTimeout" in str(info.value)
    assert {r.id for r in info.value.failures} == {"t3", "t4"}


def test_duplicate_task_ids_are_refused():
    with pytest.raises(ValueError, match="duplicate task id 'a'"):
        SerialExecutor().map(worker_pid, [Task("a", (1,)), Task("a", (2,))])


def test_the_config_chooses_the_backend():
    assert isinstance(make_executor(load_config(["executor=serial"]).executor), SerialExecutor)
    ex = make_executor(load_config().executor)
    assert isinstance(ex, ProcessExecutor) and ex.workers == 2
