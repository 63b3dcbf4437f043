"""The training recipe record: what a resumed run must share with its checkpoint."""

from __future__ import annotations

from pipeline.train.settings import TrainSettings


def test_a_checkpoint_from_before_event_repeat_resumes_at_its_default():
    """Settings saved before ``event_repeat`` existed had every window once per epoch."""
    base = TrainSettings(steps=10, batch_size=2, lr_peak=1e-3, lr_final=1e-4, warmup_steps=1)
    old = base.to_json()
    del old["event_repeat"]
    assert base.resume_mismatch(old) == {}
    repeated = TrainSettings(**{**base.to_json(), "event_repeat": 3})
    assert repeated.resume_mismatch(old) == {"event_repeat": (1, 3)}
    assert repeated.resume_mismatch({**old, "batch_size": 4})["batch_size"] == (4, 2)
