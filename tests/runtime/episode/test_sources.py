"""The oracle chunk source: the expert's future reference, encoded as the dataset encodes it."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.config.runtime_schema import OracleConfig
from pipeline.data.encoding import encode_chunk64
from pipeline.runtime.episode.sources import (
    ChunkReply,
    ChunkRequest,
    OracleSource,
    ShadowedSource,
    inpaint,
    world_targets,
)
from tests.expert.plans import planned, state_at


@pytest.fixture(scope="module")
def plan():
    return planned("grasp_rect_block", 0)[2]


def test_the_oracle_chunk_is_the_plan_ahead_of_the_matched_progress(plan):
    src = OracleSource(plan)
    t = 2.0
    reply = src.infer(ChunkRequest(t, state_at(plan, t)))
    assert src.tau == pytest.approx(t, abs=0.011)
    tab = plan.sample_times(src.tau + (np.arange(C.CHUNK_LEN) + 1) * C.CHUNK_DT)
    np.testing.assert_allclose(reply.chunk.pos, tab["pos"], atol=1e-9)
    np.testing.assert_allclose(reply.chunk.joints, tab["theta"], atol=1e-9)
    np.testing.assert_allclose(reply.chunk.grip, tab["grip"])
    assert reply.infer_s >= 0


def test_progress_follows_the_robot_not_the_clock(plan):
    src = OracleSource(plan)
    src.infer(ChunkRequest(0.0, state_at(plan, 0.0)))
    src.infer(ChunkRequest(1.5, state_at(plan, 0.6)))  # the robot lags the clock
    assert src.tau == pytest.approx(0.6, abs=0.011)


NOISE = OracleConfig(noise_pos=0.01, noise_yaw=0.0, noise_joint=0.0)


def test_noise_is_seeded_and_needs_a_generator(plan):
    with pytest.raises(ValueError, match="Generator"):
        OracleSource(plan, noise=NOISE)
    out = []
    for _ in range(2):
        src = OracleSource(plan, noise=NOISE, rng=np.random.default_rng(1))
        out.append(src.infer(ChunkRequest(1.0, state_at(plan, 1.0))).chunk.pos)
    np.testing.assert_array_equal(out[0], out[1])
    clean = OracleSource(plan).infer(ChunkRequest(1.0, state_at(plan, 1.0))).chunk.pos
    assert 0.002 < np.abs(out[0] - clean).max() < 0.05


def test_rtc_inpainting_freezes_the_prefix_and_ramps_after(plan):
    state = state_at(plan, 1.0)
    src = OracleSource(plan)
    prefix = world_targets(src.infer(ChunkRequest(1.0, state)).chunk) + np.array(
        [0, 0, 0, 0, 0.1, 0, 0, 0]
    )
    out = OracleSource(plan).infer(
        ChunkRequest(1.0, state, prefix=prefix, prefix_len=3, soft_len=3)
    )
    got = world_targets(out.chunk)
    np.testing.assert_allclose(got[:3], prefix[:3], atol=1e-9)  # frozen
    shift = got[:, 4] - (prefix[:, 4] - 0.1)
    assert np.all(np.diff(shift[2:7]) <= 1e-12) and shift[6] < 0.1 and abs(shift[-1]) < 1e-9
    anchor = np.concatenate([state.pos, [state.yaw]])
    a = encode_chunk64(prefix, anchor, state.theta)
    np.testing.assert_allclose(inpaint(a * 0, a, 10, 0), a)


def test_a_shadowed_source_answers_with_its_source_and_records_the_experts_chunk(plan):
    class Fixed:  # a "policy" that always asks for the same chunk
        def __init__(self, chunk):
            self.chunk, self.requests = chunk, []

        def infer(self, request):
            self.requests.append(request)
            return ChunkReply(self.chunk, 0.01)

    fixed = OracleSource(plan).infer(ChunkRequest(0.0, state_at(plan, 0.0))).chunk
    policy = Fixed(fixed)
    src = ShadowedSource(policy, OracleSource(plan))
    state = state_at(plan, 2.0)
    prefix = world_targets(fixed)
    reply = src.infer(ChunkRequest(2.0, state, "grasp", prefix=prefix, prefix_len=3))
    assert reply.chunk is fixed and policy.requests[0].prefix_len == 3  # untouched
    [rec] = src.records
    assert rec.t_obs == 2.0 and np.array_equal(rec.chunk, world_targets(fixed))
    # the expert answered the same state without the prefix: the plan 2 s on
    alone = OracleSource(plan).infer(ChunkRequest(2.0, state)).chunk
    np.testing.assert_array_equal(rec.expert, world_targets(alone))
