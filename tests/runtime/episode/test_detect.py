"""The failure detectors on scripted onboard-signal sequences: when each fires, and when not."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import constants as C
from pipeline.robot.params import DEFAULT_PARAMS as P
from pipeline.runtime.episode import detect as D
from pipeline.runtime.episode import detectors as K
from pipeline.scene.randomiser import layout_for_seed
from pipeline.sim.onboard import OnboardSignals
from pipeline.tasks import geometry as G
from pipeline.tasks.goals import interaction_goal

DT = 0.01  # s between scripted samples (the detectors work on any step)
WIDTH = 0.05  # m, the scripted object's width across the pads
OPEN = P.finger_travel
ON_OBJECT = (WIDTH - 2 * P.pad_gap) / 2  # each finger's position squeezing the object
TH = D.DetectionThresholds()


def sig(t, grip=0.0, q=OPEN, force=(0.0, 0.0), tcp=(0.0, 0.0, 0.0)):
    q = (q, q) if np.isscalar(q) else q
    z = np.zeros(3)
    return OnboardSignals(t, grip, q, force, z, z, z, tcp)


def expect(**kw):
    base = {"t0": 0.0, "budget": 30.0, "width": WIDTH, "goal": None, "holding": False}
    return D.SkillExpectation(**{**base, **kw})


def feed(detector, signals):
    """(time, detection) of every detection ``detector`` returns over ``signals``."""
    return [(s.t, d) for s in signals if (d := detector.update(s)) is not None]


def grasp(t_close, t_end, *, q_of, force_of, t0=0.0):
    """Open until ``t_close``, then closed; finger position and pad forces by time."""
    out = []
    for k in range(round((t_end - t0) / DT) + 1):
        t = t0 + k * DT
        closed = t >= t_close - 1e-9
        out.append(
            sig(t, float(closed), q_of(t) if closed else OPEN, force_of(t) if closed else (0, 0))
        )
    return out


def squeeze(t):
    return (2.0, 2.0)


def nothing(t):
    return (0.0, 0.0)


def test_a_closure_on_nothing_is_a_missed_grasp_after_settling_and_confirming():
    seq = grasp(1.0, 3.0, q_of=lambda t: 0.0, force_of=nothing)
    found = feed(K.MissedGrasp(expect()), seq)
    assert len(found) == 1
    t, det = found[0]
    assert t == pytest.approx(1.0 + TH.close_settle + TH.confirm)
    assert det.kind == D.MISSED_GRASP and det.t == t
    assert det.signal["opening"] == pytest.approx(2 * P.pad_gap)
    assert det.signal["closed_for"] == pytest.approx(TH.close_settle + TH.confirm)
    assert "past the expected width 50.0 mm" in det.message


def test_a_closure_that_squeezes_the_object_is_no_missed_grasp():
    seq = grasp(1.0, 3.0, q_of=lambda t: ON_OBJECT, force_of=squeeze)
    assert feed(K.MissedGrasp(expect()), seq) == []


def test_one_pad_alone_is_a_missed_grasp_even_at_the_object_width():
    seq = grasp(1.0, 3.0, q_of=lambda t: ON_OBJECT, force_of=lambda t: (2.0, 0.0))
    (t, det), *_ = feed(K.MissedGrasp(expect()), seq)
    assert t == pytest.approx(1.6) and "right 0.000 N" in det.message


def test_a_missed_grasp_without_a_known_width_reads_the_pads_only():
    seq = grasp(1.0, 3.0, q_of=lambda t: 0.0, force_of=nothing)
    (_, det), *_ = feed(K.MissedGrasp(expect(width=None)), seq)
    assert "pad forces" in det.message


def test_a_late_good_grasp_within_the_confirmation_is_not_missed():
    """Bad for less than ``confirm`` after settling, then holding: no detection."""
    late = 1.0 + TH.close_settle + 0.5 * TH.confirm
    seq = grasp(
        1.0, 3.0, q_of=lambda t: ON_OBJECT, force_of=lambda t: squeeze(t) if t >= late else (0, 0)
    )
    assert feed(K.MissedGrasp(expect()), seq) == []


def test_the_closure_a_held_skill_starts_with_is_no_grasp_but_a_new_one_is():
    held = [sig(k * DT, 1.0, 0.0) for k in range(200)]  # closed on nothing from t0
    assert feed(K.MissedGrasp(expect(holding=True)), held) == []
    again = held + [sig(2.0 + k * DT, 0.0) for k in range(50)]  # opens at 2.0 ...
    again += [sig(2.5 + k * DT, 1.0, 0.0) for k in range(100)]  # ... and closes on nothing
    (t, _), *_ = feed(K.MissedGrasp(expect(holding=True)), again)
    assert t == pytest.approx(2.5 + TH.close_settle + TH.confirm)


def held_then(t_loss, *, q_after=ON_OBJECT, force_after=nothing, t_end=4.0, t_close=0.5):
    return grasp(
        t_close,
        t_end,
        q_of=lambda t: ON_OBJECT if t < t_loss else q_after,
        force_of=lambda t: squeeze(t) if t < t_loss else force_after(t),
    )


def test_pads_that_go_quiet_while_holding_are_a_drop_after_the_window():
    found = feed(K.DroppedPayload(expect()), held_then(2.0))
    assert len(found) == 1
    t, det = found[0]
    assert t == pytest.approx(2.0 + TH.drop_window) and det.kind == D.DROPPED_PAYLOAD
    assert det.signal["pad_left"] == 0.0 and "both pads below 0.05 N" in det.message


def test_fingers_closing_past_the_width_after_holding_are_a_drop():
    found = feed(K.DroppedPayload(expect()), held_then(2.0, q_after=0.0, force_after=squeeze))
    (t, det), *_ = found
    assert t == pytest.approx(2.0 + TH.confirm) and "past 50.0 mm" in det.message


def test_a_short_dip_in_the_pad_forces_is_no_drop():
    def dip(t):
        return (0.0, 0.0) if 2.0 <= t < 2.0 + 0.5 * TH.drop_window else (2.0, 2.0)

    seq = grasp(0.5, 4.0, q_of=lambda t: ON_OBJECT, force_of=dip)
    assert feed(K.DroppedPayload(expect()), seq) == []


def test_a_release_is_no_drop_and_a_grasp_never_held_drops_nothing():
    release = held_then(9.0, t_end=2.0) + [sig(2.0 + k * DT, 0.0) for k in range(1, 100)]
    assert feed(K.DroppedPayload(expect()), release) == []
    missed = grasp(0.5, 3.0, q_of=lambda t: 0.0, force_of=nothing)
    assert feed(K.DroppedPayload(expect()), missed) == []


def test_a_held_skill_whose_fingers_close_on_nothing_from_the_start_drops_its_payload():
    seq = [sig(k * DT, 1.0, 0.0) for k in range(100)]
    (t, det), *_ = feed(K.DroppedPayload(expect(holding=True)), seq)
    assert t == pytest.approx(TH.confirm) and "past 50.0 mm" in det.message
    quiet = [sig(k * DT, 1.0, ON_OBJECT) for k in range(100)]  # at the width, pads silent
    (t, det), *_ = feed(K.DroppedPayload(expect(holding=True)), quiet)
    assert t == pytest.approx(TH.drop_window) and "both pads below" in det.message


def approach(stop_at=None, t_end=8.0, speed=0.2, start=1.5):
    """The TCP flying at ``speed`` towards the origin from ``start`` m, halting at
    distance ``stop_at`` (None: arrives)."""
    out = []
    for k in range(round(t_end / DT) + 1):
        d = max(start - speed * k * DT, stop_at or 0.0)
        out.append(sig(k * DT, tcp=(d, 0.0, 0.0)))
    return out


def test_a_tcp_that_stops_short_of_its_goal_is_stalled_after_the_window():
    speed, stop = 0.23, 0.6  # 2.3 mm per sample: no sample ties with a 5 cm step
    found = feed(K.Stalled(expect(goal=(0.0, 0.0, 0.0))), approach(stop, speed=speed))
    assert len(found) == 1
    t, det = found[0]
    t_stop = (1.5 - stop) / speed  # its last progress is at most one 5 cm step before this
    last = t - TH.stall_window
    assert t_stop - TH.stall_progress / speed - DT <= last <= t_stop + DT
    assert det.signal["distance"] == pytest.approx(stop) and "stalled" in det.message
    assert det.signal["no_progress_for"] == pytest.approx(TH.stall_window, abs=DT)


def test_arriving_and_working_at_the_goal_is_no_stall():
    assert feed(K.Stalled(expect(goal=(0.0, 0.0, 0.0))), approach(t_end=14.0)) == []
    # within the arrival radius for good: hovering there is the skill's work
    assert feed(K.Stalled(expect(goal=None)), approach(stop_at=0.6)) == []


def test_a_slow_but_steady_approach_is_no_stall():
    slow = TH.stall_progress / TH.stall_window * 1.5  # 1.5 times the least progress rate
    seq = approach(speed=slow, t_end=12.0)
    assert feed(K.Stalled(expect(goal=(0.0, 0.0, 0.0))), seq) == []


def test_the_local_timeout_fires_on_the_step_that_reaches_the_budget():
    det = K.LocalTimeout(expect(t0=2.0, budget=1.0 + 1e-4))  # off the step grid
    found = feed(det, [sig(2.0 + k * C.PHYSICS_TIMESTEP) for k in range(1000)])
    assert [t for t, _ in found] == [pytest.approx(3.0)]
    assert found[0][1].signal == {"elapsed": pytest.approx(1.0), "budget": 1.0001}


def test_the_monitor_returns_new_detections_and_keeps_the_first_of_each_kind():
    mon = K.failure_monitor(expect(budget=2.5))
    seq = grasp(1.0, 3.0, q_of=lambda t: 0.0, force_of=nothing)
    news = [(s.t, mon.update(s)) for s in seq]
    fired = [(t, [d.kind for d in n]) for t, n in news if n]
    assert fired == [
        (pytest.approx(1.6), [D.MISSED_GRASP]),
        (pytest.approx(2.5), [D.LOCAL_TIMEOUT]),
    ]
    assert [d.kind for d in mon.detections] == [D.MISSED_GRASP, D.LOCAL_TIMEOUT]
    assert mon.first(D.MISSED_GRASP).t == pytest.approx(1.6) and mon.first(D.STALLED) is None
    mon.reset()
    assert mon.detections == [] and all(not d.fired for d in mon.detectors)
    with pytest.raises(ValueError, match="unknown detection kind 'slip'"):
        mon.first("slip")
    with pytest.raises(ValueError, match="kinds repeat"):
        D.FailureMonitor([K.Stalled(expect()), K.Stalled(expect())])


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("drop_window", -0.2, r"DetectionThresholds\.drop_window must be a positive finite"),
        ("width_margin", float("nan"), r"DetectionThresholds\.width_margin must be"),
        ("confirm", "0.1", r"DetectionThresholds\.confirm must be"),
        ("vanish_force", 0.3, r"vanish_force \(0\.3 N\) must be below min_pad_force"),
    ],
)
def test_thresholds_name_the_field_they_refuse(field, value, message):
    with pytest.raises(ValueError, match=message):
        D.DetectionThresholds(**{field: value})


def test_an_expectation_refuses_what_makes_no_sense():
    with pytest.raises(ValueError, match="budget"):
        expect(budget=0.0)
    with pytest.raises(ValueError, match=r"SkillExpectation\.width"):
        expect(width=-0.01)
    with pytest.raises(ValueError, match=r"SkillExpectation\.goal must be a finite"):
        expect(goal=(0.0, 1.0))


def test_signals_refuse_a_wrong_shape_by_name():
    z = np.zeros(3)
    with pytest.raises(ValueError, match=r"OnboardSignals.pad_force must have shape \(2,\)"):
        OnboardSignals(0.0, 0.0, (0, 0), (0, 0, 0), z, z, z, z)


def test_a_detection_round_trips_through_json_and_refuses_bad_records():
    det = D.Detection(D.DROPPED_PAYLOAD, 1.25, {"pad_left": np.float64(0.01)}, "dropped")
    back = D.Detection.from_json(json.loads(json.dumps(det.to_json())))
    assert back == det and type(det.signal["pad_left"]) is float
    with pytest.raises(ValueError, match=r"Detection\.kind must be one of"):
        D.Detection("slip", 1.0, {}, "")
    with pytest.raises(ValueError, match=r"signal \['x'\] not finite"):
        D.Detection(D.STALLED, 1.0, {"x": float("inf")}, "")
    with pytest.raises(ValueError, match=r"here\[1\]: a detection needs exactly the keys"):
        D.detections_from_json([det.to_json(), {"kind": D.STALLED}], "here")
    assert D.detections_from_json(None) == []


def test_the_expectation_of_a_layout_is_its_objects_width_and_goal():
    grasp_layout = layout_for_seed("grasp_rect_block", 0)
    e = D.expectation_of(grasp_layout, 1.5, 12.0)
    block = grasp_layout.asset(grasp_layout.target_id)
    assert e.width == pytest.approx(2 * G.extent(block).grip_half_width) and not e.holding
    np.testing.assert_array_equal(e.goal, interaction_goal(grasp_layout).tcp_pos)
    assert (e.t0, e.budget) == (1.5, 12.0)
    store = layout_for_seed("store_block", 0)
    held = D.expectation_of(store, 0.0, 10.0)
    assert held.holding and held.width == pytest.approx(
        2 * G.extent(store.asset(store.held_id)).grip_half_width
    )
