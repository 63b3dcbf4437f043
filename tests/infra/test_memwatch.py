"""The peak-memory sampler counts this process and its children."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from pipeline.infra import memwatch

pytestmark = pytest.mark.skipif(not memwatch.PROC.is_dir(), reason="needs Linux /proc")


def test_the_peak_counts_a_child_that_holds_memory_and_the_tree_sum_sees_it():
    before = memwatch.tree_kib()
    hold = "import time; x = b'\\x01' * (300 << 20); time.sleep(3)"
    with memwatch.PeakMemory(interval=0.2) as mem:
        child = subprocess.Popen([sys.executable, "-c", hold])
        time.sleep(2.0)
        during = memwatch.tree_kib()
        child.wait()
    assert during - before > 250 * 1024  # the child's 300 MB, in this process's tree
    assert mem.peak_mb > before / 1024 + 250
    assert memwatch.tree_kib(child.pid) == 0  # gone: nothing to count


def test_a_block_shorter_than_the_interval_is_still_sampled_on_entry_and_exit():
    with memwatch.PeakMemory(interval=10.0) as mem:  # no background sample in time
        pass
    assert mem.peak_mb > 10  # this Python process, pytest and numpy loaded
