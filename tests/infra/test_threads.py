"""One torch and one BLAS thread inside the block; the process's counts after it."""

from __future__ import annotations

import pytest
import torch
from threadpoolctl import threadpool_info

from pipeline.infra.threads import one_thread


def _blas() -> set[int]:
    return {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}


@pytest.fixture
def two_torch_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_inside_one_thread_of_each_and_the_counts_come_back(two_torch_threads):
    blas_before = _blas()
    with one_thread():
        assert torch.get_num_threads() == 1 and _blas() <= {1}
    assert torch.get_num_threads() == 2 and _blas() == blas_before


def test_the_counts_come_back_when_the_block_raises(two_torch_threads):
    with pytest.raises(ValueError, match="inside"), one_thread():
        raise ValueError("inside")
    assert torch.get_num_threads() == 2
