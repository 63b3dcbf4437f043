"""The local-skill trials: the closest-approach record (the failure analysis' distances),
the stock LeRobot source's checkpoint check and shard keys."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import ConfigError, load_config
from pipeline.eval.local_skills import (
    approach,
    lerobot_checkpoint,
    shadow_bins,
    shadow_errors,
    summary,
    trial_jobs,
)
from pipeline.runtime.episode.metrics import ChunkRecord
from pipeline.runtime.episode.sources import ShadowRecord


def _trajectory(tcp, grip):
    return {"t": 0.5 * np.arange(len(tcp)), "tcp": np.asarray(tcp, float), "grip": grip}


def test_closest_final_and_the_first_close():
    goal = np.array([1.0, 0.0, 0.5])
    tcp = [[0.0, 0.0, 0.5], [0.7, 0.0, 0.5], [0.96, 0.0, 0.5], [0.9, 0.0, 0.5], [0.9, 0.0, 0.8]]
    a = approach(goal, _trajectory(tcp, [0.0, 0.0, 0.0, 1.0, 1.0]))
    assert a["closest"] == pytest.approx(0.04) and a["t_closest"] == pytest.approx(1.0)
    assert a["final"] == pytest.approx(np.hypot(0.1, 0.3), abs=1e-4)
    assert a["t_close"] == pytest.approx(1.5) and a["close_dist"] == pytest.approx(0.1)
    assert a["close_chunks"] == 0 and a["last_reach"] is None  # no chunks given


def test_the_chunks_close_count_and_last_reach():
    chunks = [
        ChunkRecord(0.0, 0.5, True, "", 1.0, grip=(0.0,) * 10, reach=0.8),
        ChunkRecord(1.0, 1.5, False, "", 1.0, grip=(0.0,) * 9 + (0.9,), reach=0.3),
        ChunkRecord(2.0, 2.5, True, "", 1.0, grip=(1.0,) * 10, reach=0.0123),
    ]
    a = approach([0, 0, 0], _trajectory([[0.1, 0.0, 0.0]], [0.0]), chunks)
    assert a["close_chunks"] == 2 and a["last_reach"] == pytest.approx(0.0123)


def test_a_gripper_never_closed_has_no_close_time():
    a = approach([0.0, 0.0, 0.0], _trajectory([[0.3, 0.0, 0.0], [0.2, 0.0, 0.0]], [0.2, 0.4]))
    assert a["t_close"] is None and a["close_dist"] is None and a["closest"] == pytest.approx(0.2)


def test_mismatched_records_are_refused():
    with pytest.raises(ValueError, match="2 times but 1 TCP"):
        approach([0, 0, 0], {"t": [0.0, 0.5], "tcp": [[0.0, 0.0, 0.0]], "grip": [0.0, 0.0]})


def test_the_index_entry_carries_the_approach():
    record = {
        "task": "grasp_rect_block",
        "seed": 1,
        "success": False,
        "metrics": {},
        "approach": {"closest": 0.2},
        "chunks": [1, 2],
    }
    entry = summary(record)
    assert entry["approach"] == {"closest": 0.2} and "chunks" not in entry


def _chunk(x: float, close_from: int | None) -> np.ndarray:
    c = np.zeros((10, 8))
    c[:, 4] = x  # base x of every entry
    if close_from is not None:
        c[close_from:, 3] = 1.0
    return c


def test_the_shadow_errors_compare_both_chunks_at_the_tcps_distance():
    traj = {"t": [0.0, 1.0, 2.0], "tcp": [[0.5, 0, 1], [0.15, 0, 1], [0.02, 0, 1]]}
    records = [
        ShadowRecord(0.0, _chunk(0.0, None), _chunk(0.1, None)),
        ShadowRecord(2.0, _chunk(0.0, None), _chunk(0.0, 4)),
    ]
    first, second = shadow_errors(records, traj, goal_tcp=[0, 0, 1])
    assert first["dist"] == pytest.approx(0.5) and first["pos"] == pytest.approx(0.1)
    assert first["grip"] == 1.0 and first["close"] is None and first["expert_close"] is None
    assert second["dist"] == pytest.approx(0.02) and second["pos"] == 0.0
    assert second["grip"] == pytest.approx(0.4) and second["expert_close"] == 4
    bins = shadow_bins([first, second])
    assert [b["n"] for b in bins] == [1, 0, 0, 0, 1] and bins[-1]["hi"] is None
    assert bins[0]["expert_closes"] == 1 and bins[0]["both_close"] == 0
    assert bins[-1]["pos_sum"] == pytest.approx(0.1)
    assert sum(b["n"] for b in shadow_bins([])) == 0


def _fake_checkpoint(folder, weights: bytes = b"w"):
    folder.mkdir(parents=True)
    (folder / "config.json").write_text('{"type": "act"}')
    (folder / "model.safetensors").write_bytes(weights)
    for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
        (folder / name).write_text("{}")
    return folder


def test_the_stock_source_checks_its_checkpoint_and_keys_trials_by_its_digest(tmp_path):
    ev = load_config(["eval.source=lerobot", f"eval.lerobot_policy={tmp_path / 'none'}"]).eval
    with pytest.raises(ConfigError, match=r"eval\.lerobot_policy: .*no such folder"):
        lerobot_checkpoint(ev)
    (tmp_path / "empty").mkdir()
    ev = load_config(["eval.source=lerobot", f"eval.lerobot_policy={tmp_path / 'empty'}"]).eval
    with pytest.raises(ConfigError, match=r"not a LeRobot checkpoint.*config\.json"):
        lerobot_checkpoint(ev)
    assert lerobot_checkpoint(load_config().eval) == (None, None)

    def jobs(folder):
        ev = load_config(["eval.source=lerobot", f"eval.lerobot_policy={folder}"]).eval
        path, sha = lerobot_checkpoint(ev)
        return trial_jobs(
            ["grasp_bottle"],
            [7000],
            ["C0"],
            ["mpar"],
            tmp_path / "eval",
            source="lerobot",
            runtime={},
            bundle=None,
            bundle_sha=None,
            timeout=1.0,
            lerobot=path,
            lerobot_sha=sha,
        )

    (a,) = jobs(_fake_checkpoint(tmp_path / "a"))
    assert a.inputs["lerobot_policy"] == str(tmp_path / "a") and len(a.inputs["lerobot_sha"]) == 64
    (moved,) = jobs(_fake_checkpoint(tmp_path / "b"))  # the same files elsewhere: the same key
    (other,) = jobs(_fake_checkpoint(tmp_path / "c", b"other weights"))
    assert moved.hash == a.hash != other.hash
    with pytest.raises(ValueError, match="needs the checkpoint"):
        trial_jobs(
            ["grasp_bottle"],
            [7000],
            ["C0"],
            ["mpar"],
            tmp_path,
            source="lerobot",
            runtime={},
            bundle=None,
            bundle_sha=None,
            timeout=1.0,
        )


def test_a_rejected_handoffs_failure_says_so_before_the_tasks_own_reason():
    from pipeline.eval.local_skills import failure_reason

    said = failure_reason("rejected_handoffs", "gripper not commanded closed (g=0.00)", 7)
    assert said == (
        "every one of the 7 chunks was rejected at its handoff; "
        "then gripper not commanded closed (g=0.00)"
    )
    assert failure_reason("collision", "collision ('pad', 'table')", 3) == (
        "collision ('pad', 'table')"
    )
    assert failure_reason(None, "success", 3) == "success"
