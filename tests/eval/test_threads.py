"""A trial's build runs with one torch thread and one BLAS thread."""

from __future__ import annotations

import torch
from threadpoolctl import threadpool_info

from pipeline.eval.threads import single_threaded


def test_the_build_gets_its_arguments_and_one_thread_of_each(tmp_path):
    def build(folder, inputs):
        blas = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
        return {"folder": folder, "torch": torch.get_num_threads(), "blas": blas, **inputs}

    out = single_threaded(build, tmp_path, {"seed": 3})
    assert out["folder"] == tmp_path and out["seed"] == 3
    assert out["torch"] == 1 and out["blas"] <= {1}
