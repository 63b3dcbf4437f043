"""Exact quantile statistics and their meta/stats.json schema (as LeRobot writes and reads it)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.data.stats import STAT_KEYS, exact_stats, stats_to_json, write_stats


def _data(shape, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.standard_t(3, size=shape) * [1.0, 10.0, 0.01, 5.0][: shape[-1]]).astype(np.float32)


def test_exact_stats_equal_numpy():
    x = _data((1000, 4))
    s = exact_stats(x, "f")
    x64 = x.astype(np.float64)
    assert set(s) == set(STAT_KEYS)
    for key, q in {"q01": 0.01, "q10": 0.1, "q50": 0.5, "q90": 0.9, "q99": 0.99}.items():
        assert np.array_equal(s[key], np.quantile(x64, q, axis=0)), key
    assert np.array_equal(s["min"], x64.min(0)) and np.array_equal(s["max"], x64.max(0))
    assert np.array_equal(s["mean"], x64.mean(0)) and np.array_equal(s["std"], x64.std(0))
    assert s["count"].shape == (1,) and int(s["count"][0]) == 1000
    assert all(s[k].shape == (4,) for k in STAT_KEYS if k != "count")
    # the linear method differs from e.g. "lower" on this data, so the method is pinned
    assert not np.array_equal(s["q01"], np.quantile(x64, 0.01, axis=0, method="lower"))


def test_leading_axes_are_flattened_and_1d_is_one_column():
    x = _data((30, 10, 3), seed=1)
    s = exact_stats(x, "chunk")
    flat = exact_stats(x.reshape(-1, 3), "chunk")
    assert all(np.array_equal(s[k], flat[k]) for k in STAT_KEYS)
    assert int(s["count"][0]) == 300 and s["q99"].shape == (3,)
    assert exact_stats(np.arange(5.0), "t")["q50"].tolist() == [2.0]


@pytest.mark.parametrize(
    ("values", "match"),
    [
        (np.zeros((0, 8)), "empty"),
        (np.array([[1.0, np.nan]]), "NaN or inf"),
        (np.array([[1.0, np.inf]]), "NaN or inf"),
        (np.float32(1.0), "scalar"),
    ],
)
def test_bad_input_is_refused_naming_the_feature(values, match):
    with pytest.raises(ValueError, match=rf"'observation.state'.*{match}"):
        exact_stats(values, "observation.state")


def test_json_form():
    s = exact_stats(_data((50, 2)), "f")
    js = stats_to_json(s)
    assert js["count"] == [50] and isinstance(js["count"][0], int)
    assert all(isinstance(v, float) for k in STAT_KEYS if k != "count" for v in js[k])
    assert json.loads(json.dumps(js)) == js


def test_schema_matches_lerobot_and_write_merges(tmp_path):
    from lerobot.datasets.compute_stats import compute_episode_stats
    from lerobot.datasets.io_utils import load_stats
    from lerobot.datasets.io_utils import write_stats as lerobot_write_stats

    n = 40
    data = {"observation.state": _data((n, 4)), "target.action_chunk": _data((n, 10, 3))}
    features = {k: {"dtype": "float32", "shape": v.shape[1:]} for k, v in data.items()}
    theirs = compute_episode_stats(data, features)
    theirs["observation.images.base"] = {"mean": np.full((3, 1, 1), 0.5), "count": np.array([n])}
    lerobot_write_stats(theirs, tmp_path)
    ours = {k: exact_stats(v, k) for k, v in data.items()}
    for k in data:  # same keys, same shapes: a (n, 10, 3) feature gets (3,) stats
        assert set(ours[k]) == set(theirs[k])
        assert {s: ours[k][s].shape for s in ours[k]} == {s: theirs[k][s].shape for s in theirs[k]}
    write_stats(tmp_path, {"target.action_chunk": ours["target.action_chunk"]})
    back = load_stats(tmp_path)  # LeRobot's own reader
    assert np.array_equal(back["observation.images.base"]["mean"], np.full((3, 1, 1), 0.5))
    assert np.array_equal(back["observation.state"]["q99"], theirs["observation.state"]["q99"])
    for key in STAT_KEYS:
        assert np.array_equal(back["target.action_chunk"][key], ours["target.action_chunk"][key])
    assert not list((tmp_path / "meta").glob(".*"))  # no temporary left behind


def test_lerobot_quantile_normalisation_reads_our_stats(tmp_path):
    import torch
    from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
    from lerobot.datasets.io_utils import load_stats
    from lerobot.processor import NormalizerProcessorStep
    from lerobot.processor.converters import create_transition

    x = _data((500, 4), seed=3)
    write_stats(tmp_path, {"observation.state": exact_stats(x, "observation.state")})
    step = NormalizerProcessorStep(
        features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(4,))},
        norm_map={FeatureType.STATE: NormalizationMode.QUANTILES},
        stats=load_stats(tmp_path),
    )
    q = np.quantile(x.astype(np.float64), [0.01, 0.99], axis=0)
    obs = torch.tensor(q, dtype=torch.float32)
    out = step(create_transition(observation={"observation.state": obs}))
    got = out[next(k for k in out if getattr(k, "name", "") == "OBSERVATION")]["observation.state"]
    assert torch.allclose(got, torch.tensor([[-1.0] * 4, [1.0] * 4]), atol=1e-5)
