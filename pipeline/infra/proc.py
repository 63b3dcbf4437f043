"""What ``/proc`` says about processes: start times (pids are reused; the pair is not) and
the ``dvc`` command a stage runs under.  Linux only; elsewhere every answer is None."""

from __future__ import annotations

import os
from pathlib import Path


def start_time(pid: int) -> str | None:
    """The process's start time in clock ticks (``/proc/<pid>/stat`` field 22), or None."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def dvc_ancestor() -> tuple[int, str, list[str]] | None:
    """(pid, start time, argv) of the nearest ancestor process running ``dvc``, or None."""
    pid = os.getppid()
    for _ in range(8):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return None
        argv = [part.decode(errors="replace") for part in cmd if part]
        if any(Path(part).name == "dvc" for part in argv[:2]):
            return pid, stat[19], argv  # field 22 of stat: start time in clock ticks
        pid = int(stat[1])  # field 4: the parent pid
        if pid <= 1:
            return None
    return None
