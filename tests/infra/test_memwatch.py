"""The peak-memory sampler counts this process and its children."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from pipeline.infra import memwatch

pytestmark = pytest.mark.skipif(not memwatch.PROC.is_dir(), reason="needs Linux /proc")


def test_the_peak_counts_a_child_that_holds_memory_and_the_tree_sum_sees_it():
    # the child says when its 300 MB are written and holds them until its stdin closes,
    # so no sleep guesses how long a loaded machine takes to start it
    hold = "import sys; x = b'\\x01' * (300 << 20); print('ready', flush=True); sys.stdin.read()"
    with memwatch.PeakMemory(interval=0.2) as mem:
        child = subprocess.Popen(
            [sys.executable, "-c", hold], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        assert child.stdout.readline().strip() == "ready"
        held = memwatch.tree_kib(child.pid)
        during = memwatch.tree_kib()
        mem.sample()
        child.stdin.close()
        child.wait()
    assert held > 250 * 1024  # the child's 300 MB
    assert during > held  # this process's tree holds the child and more
    assert mem.peak_mb * 1024 > held  # a sample fell while the child held it
    assert memwatch.tree_kib(child.pid) == 0  # gone: nothing to count


def test_a_block_shorter_than_the_interval_is_still_sampled_on_entry_and_exit():
    with memwatch.PeakMemory(interval=10.0) as mem:  # no background sample in time
        pass
    assert mem.peak_mb > 10  # this Python process, pytest and numpy loaded


def test_the_children_files_and_the_machine_wide_scan_find_the_same_tree():
    hold = "import sys; print('ready', flush=True); sys.stdin.read()"
    child = subprocess.Popen(
        [sys.executable, "-c", hold], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == "ready"
        kids = memwatch._kids(os.getpid())
        if kids is None:
            pytest.skip("this kernel has no /proc/<pid>/task/<tid>/children")
        assert child.pid in kids  # (other children may come and go meanwhile)
        assert child.pid in memwatch._children().get(os.getpid(), [])
    finally:
        child.stdin.close()
        child.wait()
    assert memwatch._kids(child.pid) == []  # gone: no children, no error


def test_without_children_files_the_walk_falls_back_to_the_scan(monkeypatch):
    # the same sum either way: where the kernel lacks the files, every parent is read
    walked = memwatch.tree_kib()
    monkeypatch.setattr(memwatch, "_kids", lambda pid: None)
    scanned = memwatch.tree_kib()
    assert scanned == pytest.approx(walked, rel=0.2)  # this process's PSS moves a little
