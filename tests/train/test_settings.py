"""The training recipe record: what a resumed run must share with its checkpoint."""

from __future__ import annotations

import dataclasses

import pytest

from pipeline.config.errors import ConfigError
from pipeline.train.settings import from_json, resume_mismatch, to_json
from tests.train.support import recipe


def test_a_checkpoint_from_before_event_repeat_resumes_at_its_default():
    """Settings saved before ``event_repeat`` existed had every window once per epoch."""
    base = recipe(steps=10, batch_size=2, lr_peak=1e-3, lr_final=1e-4, warmup_steps=1)
    old = to_json(base)
    del old["event_repeat"]
    assert resume_mismatch(base, old) == {}
    repeated = dataclasses.replace(base, event_repeat=3)
    assert resume_mismatch(repeated, old) == {"event_repeat": (1, 3)}
    assert resume_mismatch(repeated, {**old, "batch_size": 4})["batch_size"] == (4, 2)


def test_a_stored_recipe_is_read_back_through_the_config_validation():
    base = recipe(steps=10, batch_size=2, lr_peak=1e-3, lr_final=1e-4, warmup_steps=1)
    assert from_json(to_json(base)) == base and to_json(base)["betas"] == [0.9, 0.95]
    with pytest.raises(ConfigError, match=r"^train\.lr_pek: unknown key \(did you mean 'lr_peak'"):
        from_json({**to_json(base), "lr_pek": 1.0})
    with pytest.raises(ConfigError, match=r"^train\.betas must be two numbers"):
        from_json({**to_json(base), "betas": [0.9, 1.5]})
