"""``uam-run-mission`` from a bundle with the policy in process (the oracle: eval tests)."""

from __future__ import annotations

import json

from pipeline.scenegraph import run_mission
from tests.runtime.bundle_support import smoke_bundle


def test_a_policy_mission_runs_from_the_bundle_and_writes_its_record(tmp_path):
    bundle = smoke_bundle(tmp_path)
    out = tmp_path / "out"
    code = run_mission.main(["--mission", "store_rect_block", "--source", "policy", "--bundle",
                             str(bundle), "--timeout", "0.5", "--out", str(out)])  # fmt: skip
    assert code == 1  # an untrained policy does not finish a skill in 0.5 s
    assert any(out.iterdir())
    records = [json.loads(p.read_text()) for p in out.glob("*.json")]
    assert records, "no JSON record written"
