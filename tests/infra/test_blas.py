"""OpenBLAS's kernel pinned for the stages: set on AVX2 x86-64, kept when the user chose."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from pipeline.infra import blas
from pipeline.infra.shards import REPO_ROOT


def _cpuinfo(tmp_path, flags: str):
    path = tmp_path / "cpuinfo"
    path.write_text(f"processor\t: 0\nflags\t\t: {flags}\n\nprocessor\t: 1\nflags\t: sse2\n")
    return str(path)


@pytest.fixture
def fresh(monkeypatch):
    """No OPENBLAS_CORETYPE, numpy not yet loaded, an x86-64 machine."""
    monkeypatch.delenv(blas.ENV, raising=False)
    monkeypatch.delenv(blas.THREADS_ENV, raising=False)
    monkeypatch.delitem(sys.modules, "numpy", raising=False)
    monkeypatch.setattr(blas.platform, "machine", lambda: "x86_64")
    return monkeypatch


def test_set_where_the_kernels_run(fresh, tmp_path):
    assert blas.pin_blas_kernel(_cpuinfo(tmp_path, "sse2 avx avx2 fma avx512f")) == "Haswell"
    assert os.environ[blas.ENV] == "Haswell"


@pytest.mark.parametrize("flags", ["sse2 avx", "sse2 avx2", "sse2 fma"])
def test_not_set_without_avx2_and_fma(fresh, tmp_path, flags):
    assert blas.pin_blas_kernel(_cpuinfo(tmp_path, flags)) is None
    assert blas.ENV not in os.environ


def test_not_set_on_another_architecture_or_after_numpy(fresh, tmp_path):
    info = _cpuinfo(tmp_path, "avx2 fma")
    fresh.setattr(blas.platform, "machine", lambda: "aarch64")
    assert blas.pin_blas_kernel(info) is None
    fresh.setattr(blas.platform, "machine", lambda: "x86_64")
    fresh.setitem(sys.modules, "numpy", object())  # OpenBLAS has already chosen
    assert blas.pin_blas_kernel(info) is None and blas.ENV not in os.environ


def test_one_blas_thread_unless_the_user_chose(fresh, tmp_path):
    info = _cpuinfo(tmp_path, "avx2 fma")
    assert blas.pin_blas(info) == "Haswell" and os.environ[blas.THREADS_ENV] == "1"
    fresh.setenv(blas.THREADS_ENV, "4")
    blas.pin_blas(info)
    assert os.environ[blas.THREADS_ENV] == "4"


def test_the_workers_variables_are_what_a_stage_sets_and_nothing_is_set(fresh, tmp_path):
    fresh.setitem(sys.modules, "numpy", object())  # loaded: pin_blas would set nothing here
    info = _cpuinfo(tmp_path, "avx2 fma")
    assert blas.worker_variables(info) == {blas.THREADS_ENV: "1", blas.ENV: "Haswell"}
    assert blas.worker_variables(_cpuinfo(tmp_path, "avx2")) == {blas.THREADS_ENV: "1"}
    fresh.setenv(blas.THREADS_ENV, "4")
    fresh.setenv(blas.ENV, "SkylakeX")
    assert blas.worker_variables(info) == {blas.THREADS_ENV: "4", blas.ENV: "SkylakeX"}
    fresh.delenv(blas.THREADS_ENV)
    fresh.delenv(blas.ENV)
    blas.worker_variables(info)
    assert blas.THREADS_ENV not in os.environ and blas.ENV not in os.environ


def test_the_users_choice_is_kept(fresh, tmp_path):
    fresh.setenv(blas.ENV, "SkylakeX")
    assert blas.pin_blas_kernel(_cpuinfo(tmp_path, "avx2 fma")) == "SkylakeX"
    assert blas.cpu_flags(str(tmp_path / "none")) == frozenset()


@pytest.mark.skipif(not blas.NEEDS <= blas.cpu_flags(), reason="this CPU has no AVX2 and FMA")
def test_a_stage_process_runs_numpy_and_scipy_on_the_pinned_kernels():
    code = (
        "import os, stages, numpy, scipy.linalg, json, threadpoolctl;"
        "libs = [i for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'openblas'];"
        "print(json.dumps([os.environ.get('OPENBLAS_CORETYPE'),"
        " [i.get('architecture') for i in libs], [i['num_threads'] for i in libs]]))"
    )
    env = {k: v for k, v in os.environ.items() if k not in (blas.ENV, blas.THREADS_ENV)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO_ROOT, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    pinned, kernels, threads = json.loads(out.stdout)
    assert pinned == "Haswell" and kernels and set(kernels) == {"Haswell"}, (pinned, kernels)
    assert set(threads) == {1}, threads  # numpy's and scipy's OpenBLAS alike
