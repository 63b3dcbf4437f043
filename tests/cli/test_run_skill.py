"""``uam-run-skill`` from a bundle: the bundle's policy in process, the oracle, a stock LeRobot
checkpoint in process, and the refusals of bad input."""

from __future__ import annotations

import json

import pytest

from pipeline.cli import run_skill
from tests.policy.compact_support import single_thread  # noqa: F401 (a fixture)
from tests.runtime.bundle_support import smoke_bundle
from tests.runtime.lerobot_support import save_tiny_act

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    return smoke_bundle(tmp_path_factory.mktemp("run_skill"))


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return save_tiny_act(tmp_path_factory.mktemp("act") / "pretrained_model")


def _run(bundle, out, *args: str) -> tuple[int, dict]:
    """``uam-run-skill`` of grasp_rect_block from ``bundle`` into ``out``: (exit code, record)."""
    argv = ["--bundle", str(bundle), "--task", "grasp_rect_block", *args, "--out", str(out)]
    code = run_skill.main(argv)
    return code, json.loads((out / "result.json").read_text())


def test_policy_episode_renders_infers_and_writes_its_record(bundle, tmp_path):
    out = tmp_path / "out"
    code, rec = _run(bundle, out, "--seed", "0", "--condition", "C1", "--timeout", "1.5")
    assert code == 1  # an untrained policy does not grasp in 1.5 s
    assert rec["method"] == "mpar" and rec["condition"] == "C1" and not rec["success"]
    assert rec["metrics"]["chunks"] >= 2 and len(rec["chunks"]) == rec["metrics"]["chunks"]
    assert (out / "trajectory.png").stat().st_size > 1000


def test_oracle_episode_from_the_bundle_succeeds(bundle, tmp_path):
    code, rec = _run(bundle, tmp_path / "oracle", "--source", "oracle", "--condition", "C2")
    assert code == 0 and rec["success"] and rec["metrics"]["handoffs"] > 3
    assert rec["detections"] == []  # the failure monitor ran and raised nothing


def test_bad_bundle_is_a_clear_error(tmp_path, capsys):
    assert run_skill.main(["--bundle", str(tmp_path / "none"), "--task", "grasp_rect_block"]) == 2
    assert "uam-run-skill: error" in capsys.readouterr().err


def test_an_episode_runs_with_the_stock_policy(bundle, ckpt, tmp_path):
    code, rec = _run(bundle, tmp_path / "out", "--lerobot-policy", str(ckpt), "--timeout", "1.0")
    assert code == 1  # an untrained policy does not grasp in 1 s
    assert rec["method"] == "mpar" and not rec["success"]
    assert rec["metrics"]["chunks"] >= 2 and len(rec["chunks"]) == rec["metrics"]["chunks"]


def test_a_bad_stock_checkpoint_or_a_conflict_is_refused(bundle, tmp_path, capsys):
    argv = ["--bundle", str(bundle), "--task", "grasp_rect_block", "--out", str(tmp_path)]
    assert run_skill.main([*argv, "--lerobot-policy", str(tmp_path / "none")]) == 2
    assert "uam-run-skill: error:" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        run_skill.main([*argv, "--lerobot-policy", str(tmp_path), "--source", "oracle"])
    assert exc.value.code == 2 and "--lerobot-policy" in capsys.readouterr().err
