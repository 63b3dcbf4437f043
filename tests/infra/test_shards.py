"""The shard index (``collect_shards``): records in the index, wall-clock timing only returned."""

from __future__ import annotations

import json

from pipeline.infra.executor import SerialExecutor
from pipeline.infra.shards import MARKER, TIMING, ShardJob, collect_shards, shard_hash


def _build(folder, inputs):
    (folder / "out.txt").write_text(str(inputs["n"]))
    return {"n": inputs["n"], TIMING: {"seconds": 0.5 + inputs["n"]}}


def _crashed(job, reason):
    return {"n": job.inputs["n"], "crashed": reason}


def test_timings_come_back_for_built_shards_and_never_reach_the_files(tmp_path):
    jobs = [
        ShardJob(str(tmp_path), f"s{n}", shard_hash({"n": n}, "code"), {"n": n}, _build)
        for n in (1, 2)
    ]
    ex = SerialExecutor()
    index, built, cached, timings = collect_shards(
        jobs, tmp_path, ex, _crashed, desc="t", key="shards"
    )
    assert (built, cached) == (2, 0) and [e["n"] for e in index] == [1, 2]
    assert timings == {"s1": {"seconds": 1.5}, "s2": {"seconds": 2.5}}
    files = [*tmp_path.rglob(MARKER), tmp_path / "index.json"]
    assert files and not any("seconds" in p.read_text() for p in files)
    assert json.loads((tmp_path / "index.json").read_text())["shards"] == index
    index, built, cached, timings = collect_shards(
        jobs, tmp_path, ex, _crashed, desc="t", key="shards"
    )
    assert (built, cached, timings) == (0, 2, {})  # reused shards were not timed
