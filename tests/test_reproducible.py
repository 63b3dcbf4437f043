"""The smoke DAG run twice, in two folders, gives the same bytes (slow: two full runs).

Every DVC output is compared by the hash ``dvc.lock`` records, except the metrics files
(``cache: false``: their wall-clock seconds are their point).  The evaluation's trial
records and report hold no wall-clock time either: the realization times per chunk are
the evaluate stage's metrics only.
"""

from __future__ import annotations

import pytest
import yaml

from tests import smoke_dag


def _outs(repo) -> dict[str, str]:
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    outs = {}
    for stage in lock["stages"].values():
        for out in stage.get("outs", []):
            outs[out["path"]] = out["md5"]
    return outs


@pytest.mark.slow
def test_the_smoke_dag_twice_gives_the_same_outputs(tmp_path):
    first = smoke_dag.build(tmp_path / "a")
    second = smoke_dag.build(tmp_path / "b")
    assert first.commit == second.commit  # the same tree at the same (fixed) date
    a, b = _outs(first.root), _outs(second.root)
    assert set(a) == set(b)
    metrics = {p for p in a if p.startswith("metrics/")}
    compared = sorted(set(a) - metrics)
    assert {
        "data/scenes",
        "data/eval",
        "reports/evaluate",
        "data/rollouts",
        "data/frames",
        "data/dataset",
        "models/policy",
        "models/bundle.tar",
    } <= set(compared)
    assert [p for p in compared if a[p] != b[p]] == []
