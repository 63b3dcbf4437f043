"""The 8-D state/action encoding of the paper (Sec. IV): pipeline/data/encoding.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.data import encoding as E
from pipeline.robot.state import WholeBodyState, rot_to_quat, rot_z


def _random_quat(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _random_chunk_inputs(rng: np.random.Generator, n: int = 7, k: int = C.CHUNK_LEN):
    world = rng.uniform(-3.0, 3.0, size=(n, k, 8))
    world[..., 3] = rng.uniform(0.0, 1.0, size=(n, k))
    world[..., 7] = rng.uniform(-np.pi, np.pi, size=(n, k))
    anchor = rng.uniform(-3.0, 3.0, size=(n, 4))
    anchor[:, 3] = rng.uniform(-np.pi, np.pi, size=n)
    return world, anchor, rng.uniform(-1.5, 1.5, size=(n, 3))


def test_proprio_matches_wholebody_state():
    rng = np.random.default_rng(0)
    quat, vel, theta = _random_quat(rng, 50), rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    z = E.proprio(quat, vel, theta)
    assert z.shape == (50, C.STATE_DIM)
    for i in range(50):
        s = WholeBodyState(np.zeros(3), quat[i], vel[i], np.zeros(3), theta[i], np.zeros(3))
        np.testing.assert_allclose(z[i], s.proprio(), rtol=0, atol=1e-12)
        assert abs(E.wrap_angle(E.yaw_of(quat[i]) - s.yaw)) < 1e-12


def test_proprio_velocity_is_yaw_aligned():
    quat = rot_to_quat(rot_z(np.pi / 2))  # facing world +y
    z = E.proprio(quat, [0.0, 2.0, 0.5], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(z, [0.1, 0.2, 0.3, 2.0, 0.0, 0.5, 0.0, 0.0], atol=1e-12)


def test_yaw_of_is_wrapped():
    psi = E.yaw_of(rot_to_quat(rot_z(np.pi)))
    assert -np.pi <= psi < np.pi and abs(abs(psi) - np.pi) < 1e-12


def test_round_trip_float32_and_float64():
    world, anchor, theta = _random_chunk_inputs(np.random.default_rng(1))
    chunk = E.encode_chunk(world, anchor, theta)
    assert chunk.dtype == np.float32 and chunk.shape == world.shape
    back = E.decode_chunk(chunk, anchor, theta)
    assert back.dtype == np.float64
    diff = back - world
    diff[..., 7] = E.wrap_angle(diff[..., 7])
    assert np.max(np.abs(diff)) < 1e-6
    exact = E.decode_chunk(E.encode_chunk64(world, anchor, theta), anchor, theta)
    np.testing.assert_allclose(exact, world, rtol=0, atol=1e-12)


def test_yaw_wrap_around():
    anchor = np.array([1.0, 2.0, 1.5, np.pi - 0.05])
    world = np.zeros((C.CHUNK_LEN, 8))
    world[:, 7] = -np.pi + 0.05  # just across the +-pi seam: 0.1 rad to the left
    chunk = E.encode_chunk(world, anchor, np.zeros(3))
    np.testing.assert_allclose(chunk[:, 7], 0.1, atol=1e-6)
    back = E.decode_chunk(chunk, anchor, np.zeros(3))
    assert np.all(back[:, 7] >= -np.pi) and np.all(back[:, 7] < np.pi)
    np.testing.assert_allclose(back[:, 7], -np.pi + 0.05, atol=1e-6)


def test_straight_ahead_is_plus_x_in_a_yawed_frame():
    psi = 2.3
    anchor = np.array([0.5, -1.0, 1.2, psi])
    world = np.zeros((1, 8))
    world[0, 4:7] = anchor[:3] + np.array([math.cos(psi), math.sin(psi), 0.25]) * [2, 2, 1]
    world[0, 7] = psi
    chunk = E.encode_chunk(world, anchor, np.zeros(3))
    np.testing.assert_allclose(chunk[0, 4:8], [2.0, 0.0, 0.25, 0.0], atol=1e-6)


def test_joint_deltas_and_gripper():
    theta = np.array([0.1, -0.2, 0.3])
    world = np.tile([0.5, 0.5, 0.5, 1.0, 0, 0, 0, 0], (3, 1)).astype(float)
    chunk = E.encode_chunk(world, np.zeros(4), theta)
    np.testing.assert_allclose(chunk[:, 0:4], [[0.4, 0.7, 0.2, 1.0]] * 3, atol=1e-7)
    wc = E.decode_to_world(chunk, np.zeros(4), theta)
    assert wc.joints.shape == (3, 3) and wc.pos.shape == (3, 3) and wc.yaw.shape == (3,)
    np.testing.assert_allclose(wc.joints, world[:, 0:3], atol=1e-7)
    assert wc.close.dtype == bool and wc.close.all()
    open_chunk = chunk.copy()
    open_chunk[:, 3] = [0.0, C.GRIPPER_CLOSE_THRESHOLD, 0.9]
    assert E.decode_to_world(open_chunk, np.zeros(4), theta).close.tolist() == [
        False,
        False,
        True,
    ]


def test_encode_depends_only_on_values():
    """float32 in, float64 in, batched, per sample, strided: the same bits."""
    world, anchor, theta = _random_chunk_inputs(np.random.default_rng(2))
    w32, a32, t32 = (x.astype(np.float32) for x in (world, anchor, theta))
    ref = E.encode_chunk(w32, a32, t32)
    assert np.array_equal(ref, E.encode_chunk(w32.astype(float), a32.astype(float), t32))
    for i in range(len(world)):
        assert np.array_equal(ref[i], E.encode_chunk(w32[i], a32[i], t32[i]))
    strided = np.zeros((len(world), 8), np.float32)[:, ::2]
    strided[:] = a32
    assert np.array_equal(ref, E.encode_chunk(w32, strided, t32))
    state = np.concatenate([t32, np.ones((len(world), 5), np.float32)], axis=1)
    assert np.array_equal(ref, E.chunk_from_stock(w32, a32, state))


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ((np.zeros((10, 7)), np.zeros(4), np.zeros(3)), "world_targets"),
        ((np.zeros(8), np.zeros(4), np.zeros(3)), "world_targets"),
        ((np.zeros((10, 8)), np.zeros(3), np.zeros(3)), "anchor_pose"),
        ((np.zeros((10, 8)), np.zeros(4), np.full(3, np.nan)), "theta"),
        ((np.full((10, 8), np.inf), np.zeros(4), np.zeros(3)), "world_targets"),
        ((np.zeros((2, 10, 8)), np.zeros((3, 4)), np.zeros(3)), "anchor_pose"),
    ],
)
def test_encode_validation(args, needle):
    with pytest.raises(ValueError, match=needle):
        E.encode_chunk(*args)


def test_other_validation():
    with pytest.raises(ValueError, match="chunk"):
        E.decode_chunk(np.zeros((10, 9)), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="state"):
        E.chunk_from_stock(np.zeros((10, 8)), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="base_vel"):
        E.proprio(np.array([1.0, 0, 0, 0]), [0.0, np.nan, 0.0], np.zeros(3))
    with pytest.raises(ValueError, match="base_quat"):
        E.yaw_of(np.zeros(4))
