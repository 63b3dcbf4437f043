"""The rollout recorder's bookkeeping: which windows survive an end event, seeded conditions."""

from __future__ import annotations

import numpy as np

from pipeline import constants as C
from pipeline.aggregate.rollouts import CUT_S, WindowRecorder, condition_of


def _recorder(n: int, t0: float = 0.0) -> WindowRecorder:
    rec = WindowRecorder.__new__(WindowRecorder)  # the bookkeeping only, no episode
    row = {
        "state": np.zeros(8, np.float32),
        "base_pose": np.zeros(4, np.float32),
        "action": np.zeros(8, np.float32),
        "chunk": np.zeros((C.CHUNK_LEN, 8), np.float32),
        "chunk_is_pad": np.zeros(C.CHUNK_LEN, bool),
    }
    rec.t0, rec.rows, rec.stop_t = t0, [dict(row) for _ in range(n)], None
    return rec


def test_windows_within_cut_s_of_a_collision_or_an_unrecoverable_state_are_dropped():
    rec = _recorder(20, t0=3.0)
    assert rec.kept(None) == 20  # a success or a timeout keeps every window
    # collided at 3.0 + 2.1 s: windows at 0, 0.25, .., 1.5 s (<= 2.1 - CUT_S) are kept
    assert rec.kept(3.0 + 2.1) == int(np.floor((2.1 - CUT_S) / C.CHUNK_DT)) + 1 == 7
    rec.stop_t = 3.0 + 1.0  # an unrecoverable state at 1 s wins over a later collision
    assert rec.kept(3.0 + 2.1) == 3
    rec.stop_t = 3.0 + 0.2
    assert rec.kept(None) == 0
    w = _recorder(5).windows(4)
    assert len(w) == 4 and w.chunk.shape == (4, C.CHUNK_LEN, 8)
    np.testing.assert_allclose(w.times, np.arange(4) * C.CHUNK_DT)
    np.testing.assert_array_equal(w.record_index, np.arange(4))


def test_the_condition_is_drawn_from_the_seed():
    conds = ("C0", "C1", "C2", "C3")
    draws = [condition_of(s, conds) for s in range(20000, 20040)]
    assert draws == [condition_of(s, conds) for s in range(20000, 20040)]
    assert set(draws) == set(conds)  # 40 rollouts see every condition
    assert condition_of(5, ("C2",)) == "C2"
