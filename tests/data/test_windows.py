"""Training windows of a rollout (paper Sec. IV): pipeline/data/windows.py."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.data.encoding import chunk_from_stock, encode_chunk, wrap_angle
from pipeline.data.windows import RECORD_FIELDS, build_windows
from pipeline.robot.state import rot_to_quat

K = C.CHUNK_LEN


def _rot(roll, pitch, yaw):
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


# A smooth analytic rollout; its yaw crosses the +-pi seam at t ~ 1.07 s.
def _pos(t):
    return np.stack([np.cos(0.7 * t), 0.5 * np.sin(0.9 * t), 1.0 + 0.1 * t], -1)


def _yaw(t):
    return 2.5 + 0.6 * t


def _ref_pos(t):
    return _pos(t + 0.1) + np.array([0.02, -0.01, 0.0])


def _ref_theta(t):
    return np.stack([0.3 * np.sin(t), 0.2 * t, -0.1 * np.cos(t)], -1)


def _record(duration: float = 3.1, step: float = 0.05) -> dict[str, np.ndarray]:
    t = np.arange(round(duration / step) + 1) * step
    quat = np.array([rot_to_quat(_rot(0.05 * np.sin(x), 0.04 * np.cos(x), _yaw(x))) for x in t])
    return {
        "t": t,
        "base_pos": _pos(t),
        "base_quat": quat,
        "base_vel": np.stack([-0.7 * np.sin(0.7 * t), 0.45 * np.cos(0.9 * t), 0.1 + 0 * t], -1),
        "theta": _ref_theta(t - 0.05),
        "ref_pos": _ref_pos(t),
        "ref_yaw": _yaw(t) + 0.05,  # unwrapped on purpose
        "ref_theta": _ref_theta(t),
        "ref_grip": (t > 1.6).astype(float),
    }


def test_shapes_dtypes_times():
    w = build_windows(_record(), name="grasp_bottle/3")
    n = 12  # floor(3.1 / 0.25)
    assert len(w) == n
    np.testing.assert_array_equal(w.times, np.arange(n) * 0.25)
    np.testing.assert_array_equal(w.record_index, np.arange(n) * 5)
    assert w.times.dtype == np.float64 and w.record_index.dtype == np.int64
    for arr, shape in [
        (w.state, (n, 8)),
        (w.base_pose, (n, 4)),
        (w.action, (n, 8)),
        (w.chunk, (n, K, 8)),
    ]:
        assert arr.shape == shape and arr.dtype == np.float32
    assert w.chunk_is_pad.shape == (n, K) and w.chunk_is_pad.dtype == bool
    assert np.all(w.base_pose[:, 3] >= np.float32(-np.pi)) and np.all(w.base_pose[:, 3] < np.pi)


def test_anchor_relative_semantics():
    rec, w = _record(), build_windows(_record())
    for i, ti in enumerate(w.times):
        p, psi = _pos(ti), _yaw(ti)
        c, s = np.cos(psi), np.sin(psi)
        np.testing.assert_allclose(w.base_pose[i], [*p, wrap_angle(psi)], atol=1e-6)
        np.testing.assert_allclose(w.action[i, 4:7], _ref_pos(ti + 0.25), atol=1e-6)
        for k in range(K):
            if w.chunk_is_pad[i, k]:
                continue
            tk = ti + (k + 1) * 0.25
            d = _ref_pos(tk) - p
            dpb = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
            np.testing.assert_allclose(w.chunk[i, k, 4:7], dpb, atol=1e-5)
            want_dpsi = wrap_angle(_yaw(tk) + 0.05 - psi)
            np.testing.assert_allclose(w.chunk[i, k, 7], want_dpsi, atol=1e-5)
            dtheta = _ref_theta(tk) - rec["theta"][w.record_index[i]]
            np.testing.assert_allclose(w.chunk[i, k, 0:3], dtheta, atol=1e-5)
            assert w.chunk[i, k, 3] == float(tk > 1.6)


def test_padding_holds_the_last_action():
    w = build_windows(_record())
    n = len(w)
    want_pad = np.arange(n)[:, None] + np.arange(K)[None, :] > n - 1
    np.testing.assert_array_equal(w.chunk_is_pad, want_pad)
    assert not w.chunk_is_pad[: n - K + 1].any() and w.chunk_is_pad[-1, 1:].all()
    for i in range(n):
        last = encode_chunk(w.action[n - 1][None], w.base_pose[i], w.state[i, :3])[0]
        for k in np.flatnonzero(w.chunk_is_pad[i]):
            assert np.array_equal(w.chunk[i, k], last)


def test_stock_lerobot_gather_is_bit_identical():
    """A stock LeRobotDataset clamps delta_timestamps to the episode and pads (module doc)."""
    w = build_windows(_record())
    n = len(w)

    def read_back(a):  # float32 bytes as they come out of parquet
        return np.frombuffer(a.astype(np.float32).tobytes(), np.float32).reshape(a.shape)

    action, anchor, state = read_back(w.action), read_back(w.base_pose), read_back(w.state)
    gather = np.clip(np.arange(n)[:, None] + np.arange(K)[None, :], 0, n - 1)
    assert np.array_equal(chunk_from_stock(action[gather], anchor, state), w.chunk)
    for i in range(n):  # one sample at a time, as a DataLoader worker does
        assert np.array_equal(chunk_from_stock(action[gather[i]], anchor[i], state[i]), w.chunk[i])


def _broken(field: str, change) -> dict[str, np.ndarray]:
    rec = _record()
    rec[field] = change(rec[field])
    return rec


def _poison(value: float):
    def change(a: np.ndarray) -> np.ndarray:
        a = a.copy()
        a.reshape(-1)[7] = value
        return a

    return change


@pytest.mark.parametrize(
    ("record", "field"),
    [
        ({k: v for k, v in _record().items() if k != "ref_grip"}, "ref_grip"),
        (_broken("base_vel", _poison(np.nan)), "base_vel"),
        (_broken("ref_yaw", _poison(np.inf)), "ref_yaw"),
        (_broken("base_quat", lambda a: a[:, :3]), "base_quat"),
        (_broken("ref_pos", lambda a: a[:-1]), "ref_pos"),
        (_broken("t", lambda a: a + 0.01), "'t'"),
        (_record(duration=3.1, step=0.03), "'t'"),
        (_record(duration=0.2), "'t'"),
    ],
)
def test_validation_names_episode_and_field(record, field):
    with pytest.raises(ValueError, match="grasp_bottle/3") as info:
        build_windows(record, name="grasp_bottle/3")
    assert field in str(info.value)


def test_record_fields_contract():
    assert set(RECORD_FIELDS) == set(_record())
