"""``PolicyInference``: the tiny untrained ``compact`` policy behind the observation interface.

The helpers :func:`tiny_inference` and :func:`observation` are shared with the server
tests (one policy per process, as in ``tests/policy/compact_support.py``), and
:func:`assert_reply` with the stock-policy tests.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.policy.processor import ChunkProcessor
from pipeline.runtime.serving import inference as I
from pipeline.runtime.serving.inference import PolicyInference
from tests.policy.compact_support import (  # noqa: F401 (single_thread is a fixture)
    TASKS,
    shared_policy,
    single_thread,
)

pytestmark = pytest.mark.usefixtures("single_thread")

SIZE = (64, 64)


def tiny_processor() -> ChunkProcessor:
    lo = np.linspace(-1.0, 0.0, 8)
    return ChunkProcessor(lo, lo + 2.0, lo - 0.5, lo + 0.5, SIZE)


@functools.cache
def tiny_inference() -> PolicyInference:
    """The process's tiny policy (``shared_policy``) wrapped for inference, seed 3."""
    return PolicyInference(shared_policy(), tiny_processor(), seed=3)


def observation(data_seed: int = 0, /, **extra) -> dict:
    """A valid observation for the tiny policy (64 x 64 images), plus ``extra`` keys."""
    rng = np.random.default_rng(data_seed)
    obs = {
        I.OBS_IMAGE_BASE: rng.integers(0, 256, (*SIZE, 3), dtype=np.uint8),
        I.OBS_IMAGE_WRIST: rng.integers(0, 256, (*SIZE, 3), dtype=np.uint8),
        I.OBS_STATE: (0.1 * rng.standard_normal(C.STATE_DIM)).astype(np.float32),
        I.OBS_ANCHOR: np.array([1.0, -2.0, 1.2, 0.3]),
        I.OBS_PROMPT: TASKS[0],
    }
    obs.update(extra)
    return obs


def _equal(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in (I.ACTIONS, I.ACTIONS_TRAINED))


def assert_reply(out: dict) -> None:
    """A reply's keys, its two (10, 8) chunks' dtypes, finite actions and a positive time."""
    assert set(out) == {I.ACTIONS, I.ACTIONS_TRAINED, I.POLICY_TIMING}
    assert out[I.ACTIONS].shape == (10, 8) and out[I.ACTIONS].dtype == np.float64
    assert out[I.ACTIONS_TRAINED].shape == (10, 8) and out[I.ACTIONS_TRAINED].dtype == np.float32
    assert np.all(np.isfinite(out[I.ACTIONS])) and out[I.POLICY_TIMING]["infer_ms"] > 0


def test_result_shapes_dtypes_and_metadata():
    inf = tiny_inference()
    assert_reply(inf.infer(observation()))
    meta = inf.metadata
    assert meta["policy_type"] == "compact" and meta["image_size"] == [64, 64]
    assert (meta["chunk_len"], meta["action_dim"], meta["chunk_dt"]) == (10, 8, 0.25)
    assert meta["action_names"] == list(C.WORLD_ACTION_NAMES)
    assert meta["state_names"] == list(C.STATE_NAMES)
    spec = meta["observation_spec"]
    assert set(spec) == set(I.OBS_KEYS) and meta["max_prompt_chars"] == I.MAX_PROMPT_CHARS
    required = sorted(k for k, v in spec.items() if v["required"])
    expected = [C.OBS_IMAGE_BASE, C.OBS_IMAGE_WRIST, C.OBS_STATE, C.ANCHOR_POSE, I.OBS_PROMPT]
    assert required == sorted(expected)
    assert spec[C.ANCHOR_POSE]["shape"] == [4] and spec[C.OBS_IMAGE_BASE]["shape"] == [64, 64, 3]
    assert len(spec[C.OBS_STATE]["low"]) == C.STATE_DIM
    assert spec[I.RTC_PREFIX]["required"] is False and spec[I.RTC_PREFIX]["shape"] == [10, 8]


def test_actions_decode_the_trained_form_against_the_anchor():
    from pipeline.data.encoding import decode_chunk

    obs = observation(1)
    out = tiny_inference().infer(obs)
    theta = obs[I.OBS_STATE][:3].astype(np.float64)
    decoded = decode_chunk(out[I.ACTIONS_TRAINED], obs[I.OBS_ANCHOR], theta)
    np.testing.assert_allclose(out[I.ACTIONS], decoded, atol=1e-5)


def test_seed_and_call_counter_determinism():
    inf = tiny_inference()
    a, b = inf.infer(observation(7)), inf.infer(observation(7))
    assert not _equal(a, b)  # unseeded calls draw fresh noise
    seeded = [inf.infer(observation(7) | {I.OBS_SEED: 11}) for _ in range(2)]
    assert _equal(*seeded)
    assert not _equal(seeded[0], inf.infer(observation(7) | {I.OBS_SEED: 12}))
    # A fresh wrapper with the same seed repeats the same unseeded sequence bit for bit.
    runs = []
    for _ in range(2):
        fresh = PolicyInference(shared_policy(), tiny_processor(), seed=5)
        runs.append([fresh.infer(observation(k)) for k in range(2)])
    assert all(_equal(x, y) for x, y in zip(*runs, strict=True))
    assert fresh.calls == 2


def test_task_alias_gives_the_same_chunk():
    inf = tiny_inference()
    obs = observation(2, seed=4)
    alias = dict(obs)
    alias[I.OBS_TASK] = alias.pop(I.OBS_PROMPT)
    assert _equal(inf.infer(obs), inf.infer(alias))


def test_rtc_prefix_changes_the_chunk_and_is_deterministic():
    inf = tiny_inference()
    base = inf.infer(observation(3, seed=1))
    committed = base[I.ACTIONS] + 0.05  # the world targets a previous chunk committed
    rtc = {I.RTC_PREFIX: committed, I.RTC_PREFIX_LEN: 4, I.OBS_SEED: 2}
    guided = [inf.infer(observation(3, **rtc)) for _ in range(2)]
    free = inf.infer(observation(3, seed=2))
    assert _equal(*guided) and not _equal(guided[0], free)
    assert guided[0][I.ACTIONS].shape == (10, 8)
    # Not a guarantee for an untrained model, but deterministic here: guidance through the
    # encoded (anchor-relative, normalised) prefix pulls the committed entries towards it.
    err = lambda out: np.abs(out[I.ACTIONS][:4] - committed[:4]).max()  # noqa: E731
    assert err(guided[0]) < err(free)
    soft = inf.infer(observation(3, **rtc, **{I.RTC_SOFT_LEN: 0}))
    assert not _equal(soft, guided[0])
    zero = inf.infer(observation(3, **{**rtc, I.RTC_PREFIX_LEN: 0}))
    assert _equal(zero, free)  # nothing committed: the plain sample


def _bad(**changes) -> dict:
    obs = observation()
    for key, value in changes.items():
        key = key.replace("__", ".")
        if value is ...:
            obs.pop(key)
        else:
            obs[key] = value
    return obs


U8 = np.zeros((*SIZE, 3), np.uint8)
BAD = {
    "missing base": (_bad(observation__images__base=...), C.OBS_IMAGE_BASE),
    "missing state": (_bad(observation__state=...), C.OBS_STATE),
    "missing anchor": (_bad(anchor__base_pose=...), C.ANCHOR_POSE),
    "missing prompt": (_bad(prompt=...), "prompt"),
    "both prompt and task": (_bad(task="x"), "not both"),
    "empty prompt": (_bad(prompt="  "), "prompt"),
    "prompt not str": (_bad(prompt=3), "prompt"),
    "image float": (_bad(observation__images__base=U8.astype(np.float32)), "uint8"),
    "image chw": (_bad(observation__images__wrist=np.zeros((3, *SIZE), np.uint8)), "HWC"),
    "image size": (_bad(observation__images__base=np.zeros((32, 32, 3), np.uint8)), "(64, 64)"),
    "image gray": (_bad(observation__images__base=np.zeros(SIZE, np.uint8)), "base"),
    "image list": (_bad(observation__images__base=U8.tolist()), "base"),
    "state shape": (_bad(observation__state=np.zeros(7)), C.OBS_STATE),
    "state int": (_bad(observation__state=np.zeros(8, np.int64)), C.OBS_STATE),
    "state nan": (_bad(observation__state=np.full(8, np.nan)), "NaN"),
    "anchor inf": (_bad(anchor__base_pose=np.array([0, 0, np.inf, 0.0])), C.ANCHOR_POSE),
    "anchor list": (_bad(anchor__base_pose=[0.0, 0.0, 1.0, 0.0]), C.ANCHOR_POSE),
    "unknown key": (_bad(rtc__prefixlen=3), "unknown observation keys"),
    "prefix without len": (_bad(rtc__prefix=np.zeros((10, 8))), "rtc.prefix_len"),
    "len without prefix": (_bad(rtc__prefix_len=3), "rtc.prefix"),
    "soft without prefix": (_bad(rtc__soft_len=3), "rtc.soft_len"),
    "prefix shape": (_bad(rtc__prefix=np.zeros((9, 8)), rtc__prefix_len=2), "rtc.prefix"),
    "prefix nan": (_bad(rtc__prefix=np.full((10, 8), np.nan), rtc__prefix_len=2), "NaN"),
    "prefix len range": (_bad(rtc__prefix=np.zeros((10, 8)), rtc__prefix_len=11), "prefix_len"),
    "prefix len float": (_bad(rtc__prefix=np.zeros((10, 8)), rtc__prefix_len=2.0), "prefix_len"),
    "soft len negative": (
        _bad(rtc__prefix=np.zeros((10, 8)), rtc__prefix_len=2, rtc__soft_len=-1),
        "soft_len",
    ),
    "seed bool": (_bad(seed=True), "seed"),
    "seed negative": (_bad(seed=-1), "seed"),
    "seed huge": (_bad(seed=2**64), "seed"),
    "state 1e30": (
        _bad(observation__state=np.array([0, 0, 0, 1e30, 0, 0, 0, 0.0])),
        "observation.state[3]: 1e+30 is outside the physical bounds [-50, 50]",
    ),
    "joint beyond 2 pi": (
        _bad(observation__state=np.array([7.0, 0, 0, 0, 0, 0, 0, 0])),
        "observation.state[0]: 7 is outside the physical bounds [-6.28319, 6.28319]",
    ),
    "anchor 1.7e308": (
        _bad(anchor__base_pose=np.array([0, 1.7e308, 1.0, 0.0])),
        "anchor.base_pose[1]: 1.7e+308 is outside the physical bounds [-10000, 10000]",
    ),
    "prefix 1e30": (
        _bad(rtc__prefix=np.full((10, 8), 1e30), rtc__prefix_len=2),
        "rtc.prefix[0, 0]: 1e+30 is outside the physical bounds",
    ),
    "prompt too long": (_bad(prompt="x" * 2049), "prompt: 2049 characters, at most 2048"),
    "task too long": (_bad(prompt=..., task="y" * 16_000_000), "task: 16000000 characters"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_observations_raise_value_error_naming_the_key(name):
    obs, needle = BAD[name]
    with pytest.raises(ValueError) as info:
        tiny_inference().infer(obs)
    assert needle in str(info.value), str(info.value)


def test_not_a_dict_and_bad_constructor_arguments():
    with pytest.raises(ValueError, match="expected a dict"):
        tiny_inference().infer([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed"):
        PolicyInference(shared_policy(), tiny_processor(), seed=-1)
    with pytest.raises(ValueError, match="num_steps"):
        PolicyInference(shared_policy(), tiny_processor(), num_steps=0)


def test_from_checkpoint_serves_the_saved_policy(tmp_path):
    shared_policy().save_pretrained(tmp_path)
    tiny_processor().save(tmp_path)
    loaded = PolicyInference.from_checkpoint(tmp_path, seed=3, num_steps=4)
    assert loaded.metadata == tiny_inference().metadata and loaded.num_steps == 4
    reference = PolicyInference(shared_policy(), tiny_processor(), num_steps=4)
    obs = observation(4, seed=9)
    assert _equal(loaded.infer(obs), reference.infer(obs))
    with pytest.raises(FileNotFoundError, match="not a policy checkpoint"):
        PolicyInference.from_checkpoint(tmp_path / "missing")
