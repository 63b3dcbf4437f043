"""``uam-run-mission``: a policy mission from a bundle, and bad input refused (the oracle: eval
tests)."""

from __future__ import annotations

import json

from pipeline.cli import run_mission
from tests.runtime.bundle_support import smoke_bundle


def test_a_policy_mission_runs_from_the_bundle_and_writes_its_record(tmp_path):
    bundle = smoke_bundle(tmp_path)
    out = tmp_path / "out"
    code = run_mission.main(
        [
            "--mission",
            "store_rect_block",
            "--source",
            "policy",
            "--bundle",
            str(bundle),
            "--timeout",
            "0.5",
            "--out",
            str(out),
        ]
    )
    assert code == 1  # an untrained policy does not finish a skill in 0.5 s
    assert any(out.iterdir())
    records = [json.loads(p.read_text()) for p in out.glob("*.json")]
    assert records, "no JSON record written"


def test_bad_input_exits_2_saying_why(tmp_path, capsys):
    out = tmp_path / "out"
    assert run_mission.main(["--mission", "store_rect_block", "--source", "policy"]) == 2
    assert "uam-run-mission: error: --source policy needs --bundle" in capsys.readouterr().err
    argv = ["--mission", "store_rect_block", "--bundle", str(tmp_path / "none"), "--out", str(out)]
    assert run_mission.main(argv) == 2
    assert "uam-run-mission: error:" in capsys.readouterr().err and not out.exists()


def test_an_instruction_that_cannot_be_composed_exits_2_naming_it(tmp_path, capsys):
    argv = ["--mission", "store_rect_block", "--instruction", "juggle the plant"]
    assert run_mission.main([*argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uam-run-mission: error: cannot compose 'juggle the plant': ")
    assert not (tmp_path / "out" / "result.json").exists()
