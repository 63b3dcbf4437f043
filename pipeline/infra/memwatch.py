"""Peak memory of this process and its descendants, sampled by a background thread.

On Linux the proportional set size (PSS, ``/proc/<pid>/smaps_rollup``) of every process
in the tree is summed: a page shared by a pool of workers is split among them, not
counted once per worker.  Where PSS cannot be read the resident set size stands in.
A sample every ``interval`` seconds, so the peak is a lower bound of the true one
between samples.  Without ``/proc`` nothing is measured and the peak is None.

The tree is walked through each process's ``/proc/<pid>/task/<tid>/children`` (Linux
3.5 and later), which reads only the tree's own entries; where the kernel has no such
file the parent of every process on the machine is read instead (about 5-50 ms a
sample, depending on how many processes run).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

PROC = Path("/proc")


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue  # the process ended meanwhile
        ppid = int(stat.rsplit(")", 1)[1].split()[1])  # the name may hold spaces
        kids.setdefault(ppid, []).append(int(entry.name))
    return kids


def _kids(pid: int) -> list[int] | None:
    """The children of ``pid`` from its threads' ``children`` files; None where the
    kernel has none ([] if the process is gone)."""
    try:
        tasks = list((PROC / str(pid) / "task").iterdir())
    except OSError:
        return []
    out: list[int] = []
    for task in tasks:
        try:
            out.extend(int(c) for c in (task / "children").read_text().split())
        except FileNotFoundError:
            if (task / "stat").exists():  # the thread is there, its children file is not
                return None
        except OSError:
            continue  # the thread ended meanwhile
    return out


def _kib(pid: int) -> int:
    """PSS (else RSS) of one process in KiB; 0 if it is gone or unreadable."""
    for name, key in (("smaps_rollup", "Pss:"), ("status", "VmRSS:")):
        try:
            for line in (PROC / str(pid) / name).read_text().splitlines():
                if line.startswith(key):
                    return int(line.split()[1])
        except OSError:
            continue
    return 0


def tree_kib(root: int | None = None) -> int:
    """The summed PSS of ``root`` (default this process) and all its descendants, KiB."""
    root = os.getpid() if root is None else root
    scanned: dict[int, list[int]] | None = None  # made once, where a children file is missing
    todo, total = [root], 0
    while todo:
        pid = todo.pop()
        total += _kib(pid)
        kids = _kids(pid) if scanned is None else scanned.get(pid, [])
        if kids is None:
            scanned = _children()
            kids = scanned.get(pid, [])
        todo.extend(kids)
    return total


class PeakMemory:
    """``with PeakMemory() as mem: ...`` then ``mem.peak_mb`` (module doc)."""

    def __init__(self, interval: float = 1.0) -> None:
        self.interval, self.peak_kib = float(interval), 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.available = PROC.is_dir()

    def sample(self) -> None:
        if self.available:
            self.peak_kib = max(self.peak_kib, tree_kib())

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.sample()

    def __enter__(self) -> PeakMemory:
        self.sample()
        self._thread = threading.Thread(target=self._run, name="peak-memory", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self.sample()

    @property
    def peak_mb(self) -> float | None:
        return round(self.peak_kib / 1024, 1) if self.available else None
