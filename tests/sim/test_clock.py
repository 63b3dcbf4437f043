import pytest

from pipeline.sim.clock import SimClock


def test_time_is_step_count_times_dt_without_drift():
    clock = SimClock(0.002)
    for _ in range(500_000):
        clock.tick()
    assert clock.t == pytest.approx(1000.0, abs=1e-9)


def test_events_fire_at_their_time_in_order():
    clock = SimClock(0.01)
    fired = []
    clock.schedule(0.05, lambda now: fired.append(("b", round(now, 6))))
    clock.schedule(0.02, lambda now: fired.append(("a", round(now, 6))))
    clock.schedule(0.05, lambda now: fired.append(("c", round(now, 6))))
    for _ in range(10):
        clock.tick()
    assert fired == [("a", 0.02), ("b", 0.05), ("c", 0.05)]
    assert clock.pending == 0


def test_schedule_in_is_relative_and_events_can_schedule_more():
    clock = SimClock(0.1)
    fired = []

    def again(now):
        fired.append(round(now, 6))
        if len(fired) < 3:
            clock.schedule_in(0.2, again)

    clock.schedule_in(0.1, again)
    for _ in range(10):
        clock.tick()
    assert fired == [0.1, 0.3, 0.5]


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_bad_dt_is_refused(bad):
    with pytest.raises(ValueError, match="dt must be positive"):
        SimClock(bad)


def test_nan_and_negative_delays_are_refused():
    clock = SimClock(0.1)
    with pytest.raises(ValueError, match="NaN"):
        clock.schedule(float("nan"), print)
    with pytest.raises(ValueError, match="negative delay"):
        clock.schedule_in(-0.5, print)
