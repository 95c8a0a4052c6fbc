"""Sensor timing faults and skipped samples: the estimator degrades instead of raising,
the link's losses and jitter against their closed forms, the run's counts."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from agvsmc import simulate
from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant import PlantEffects, State
from agvsmc.plant import VehicleParams
from agvsmc.sensing import Estimator, FixTiming, Measurements, Sensors, parse_fix_timing
from agvsmc.sensing.sensors import SensorSpec, fix_queue_reset, fix_slots, measure

ZERO = Measurements(0.0, 0.0, 0.0, math.nan, math.nan, False, 0, 0.0, 0.0, 0.0)
SENSORS = Sensors(exact=False, gyro=True, pose=True)


def _started(sensors=SENSORS, rate=1000.0):
    est = Estimator(sensors, rate_hz=rate)
    est.update(0.0, ZERO, (0.0, 0.0))
    return est


def _predicted(est, u_left, u_right):
    """The model's one-sample prediction of both channels (numpy, from the design)."""
    d = est.design
    st = est._memory.state[0]
    xv = np.array(d.phi_v) @ np.array(st.xv) + np.array(d.gam_v) * (u_left + u_right)
    xa = np.array(d.phi_a) @ np.array(st.xa) + np.array(d.gam_a) * (u_right - u_left)
    return xv, xa


@pytest.mark.parametrize("reading", ["phi_left", "gyro"])
def test_a_reading_that_is_not_finite_is_a_prediction_without_correction(reading):
    est = _started()
    for k in range(1, 50):  # moving: the channels have a state to predict from
        est.update(k * 1e-3, ZERO._replace(phi_left=1e-4 * k, phi_right=1.2e-4 * k), (5.0, 6.0))
    xv, xa = _predicted(est, 5.0, 6.0)
    out = est.update(50e-3, ZERO._replace(**{reading: math.nan}), (5.0, 6.0))
    assert out.v == pytest.approx(xv[1], rel=1e-12)
    assert out.omega == pytest.approx(xa[1], rel=1e-12, abs=1e-15)
    assert est.faults.samples_coasted == 1 and est.faults.fixes_dropped == 0


def test_a_late_update_propagates_over_the_samples_missed():
    est, clean = _started(), _started()
    p = VehicleParams()
    turning = ZERO._replace(gyro=p.r * 0.2 / p.l)  # the gyro reads the encoders' turn
    ramp = lambda k: turning._replace(phi_left=1e-3 * k, phi_right=1.2e-3 * k)  # noqa: E731
    for k in range(1, 200):  # a steady turn: the model predicts the missed samples well
        for e in (est, clean):
            e.update(k * 1e-3, ramp(k), (5.0, 6.0))
    for k in (200, 201):
        want = clean.update(k * 1e-3, ramp(k), (5.0, 6.0))
    got = est.update(201e-3, ramp(201), (5.0, 6.0))  # sample 200 skipped
    assert est.faults == (0, 1)
    assert est._k == clean._k == 201
    assert math.hypot(got.X - want.X, got.Y - want.Y) < 1e-5
    assert abs(got.theta - want.theta) < 1e-4


@pytest.mark.parametrize(
    "fix_k,why",
    [(-30, "older than the buffer"), (5, "out of order"), (61, "from the future")],
)
def test_a_fix_it_cannot_use_is_dropped_counted_and_changes_nothing(fix_k, why):
    est, clean = _started(), _started()
    for e in (est, clean):
        for k in range(1, 60):
            m = ZERO._replace(phi_left=1e-4 * k, phi_right=1.2e-4 * k)
            if k == 10:  # a fix fused at sample 10 (taken at 8)
                m = m._replace(fix=True, fix_k=8, fix_x=1e-4, fix_y=0.0, fix_theta=0.0)
            e.update(k * 1e-3, m, (5.0, 6.0))
    m = ZERO._replace(phi_left=60e-4, phi_right=72e-4)
    j = 60 + fix_k if fix_k < 0 else fix_k
    bad = m._replace(fix=True, fix_k=j, fix_x=0.01, fix_y=-0.01, fix_theta=0.01)
    got = est.update(60e-3, bad, (5.0, 6.0))
    assert got == clean.update(60e-3, m, (5.0, 6.0)), why
    assert est.faults.fixes_dropped == 1 and clean.faults.fixes_dropped == 0


def test_a_fix_with_values_it_cannot_read_is_dropped():
    est, clean = _started(), _started()
    m = ZERO._replace(phi_left=1e-4, phi_right=1.2e-4)
    bad = m._replace(fix=True, fix_k=1, fix_x=math.inf)
    assert est.update(1e-3, bad, (1.0, 1.0)) == clean.update(1e-3, m, (1.0, 1.0))
    assert est.faults == (1, 0)


def test_the_first_update_needs_readings_and_wrong_kinds_are_still_refused():
    est = Estimator(SENSORS)
    with pytest.raises(ParameterError) as exc:
        est.update(0.0, ZERO._replace(phi_left=math.nan), (0.0, 0.0))
    assert str(exc.value) == "estimator: measurements: phi_left must be finite, got nan"
    est.update(0.0, ZERO, (0.0, 0.0))
    with pytest.raises(ParameterError) as exc:
        est.update(1e-3, ZERO._replace(fix=True, fix_k=0.5), (0.0, 0.0))
    assert str(exc.value) == (
        "estimator: measurements: fix_k must be an integer sample index, got 0.5"
    )
    with pytest.raises(ParameterError) as exc:
        est.update(1e-3, ZERO, (math.inf, 0.0))
    assert str(exc.value) == "estimator: u_left must be finite, got inf"
    est.reset()
    assert est.faults == (0, 0)


def _link(timing: FixTiming, rate: float, fixes: int, latency: float = 0.0, every: int = 1):
    """Fixes taken (one every ``every`` samples) and delivered by the measurement model
    alone (the vehicle at rest)."""
    sensors = Sensors(
        exact=False,
        pose=True,
        pose_rate=rate / every,
        pose_latency=latency,
        pose_position_noise=0.0,
        pose_heading_noise=0.0,
        fix_timing=timing,
    )
    spec = SensorSpec.of(sensors, 1.0 / rate)
    slots = fix_slots(spec)
    pending = np.zeros((slots + 1, 5))
    fix_queue_reset(pending, slots)
    np.random.seed(3)
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    delivered = []
    for k in range(every * fixes):
        m = measure(spec, k, x, 0.0, 0.0, 0.1, 0.5, 1.0, 1.0, 0.0, 0.0, pending, slots, True)
        if m.fix:
            delivered.append((m.fix_k, k))
    return np.array(delivered)


def test_lost_fixes_follow_the_drop_probability_and_the_burst_length():
    d = _link(FixTiming(drop=0.3, burst=4.0), 1000.0, 40_000)
    taken = np.arange(40_000)
    arrived = np.isin(taken, d[:, 0])
    lost = 1.0 - arrived.mean()
    assert lost == pytest.approx(0.3, abs=5 * math.sqrt(0.3 * 0.7 * 4 / 40_000) * 2)
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, ~arrived, 0].astype(int))))[::2]
    assert runs.mean() == pytest.approx(4.0, rel=0.05)  # mean run of lost fixes
    assert np.all(d[:, 1] == d[:, 0])  # no latency: each arrives when taken


def test_independent_losses_have_the_geometric_run_length():
    d = _link(FixTiming(drop=0.5), 1000.0, 40_000)
    arrived = np.isin(np.arange(40_000), d[:, 0])
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, ~arrived, 0].astype(int))))[::2]
    assert runs.mean() == pytest.approx(2.0, rel=0.05)  # 1 / (1 - p)


def test_the_jitter_is_exponential_on_top_of_the_latency():
    # 1 kHz, fixes every 10 samples, latency 5 samples, mean jitter 3 samples
    d = _link(FixTiming(jitter=0.003), 1000.0, 20_000, latency=0.005, every=10)
    extra = d[:, 1] - d[:, 0] - 5
    assert extra.min() == 0
    # round(3 E): P(extra >= j) = exp(-(j - 0.5) / 3) for j >= 1
    for j in (1, 3, 6, 12):
        expected = math.exp(-(j - 0.5) / 3.0)
        assert np.mean(extra >= j) == pytest.approx(expected, abs=0.01)
    assert extra.max() <= 30  # beyond 10 mean jitters a fix is lost on the link
    assert len(d) == pytest.approx(20_000, rel=1e-3)


def test_a_run_with_timing_faults_holds_the_path_and_counts_them():
    ref = make_trajectory("sine")
    sensors = Sensors.default()
    base = simulate(ref, rate_hz=100.0, duration=20.0, sensors=sensors, seed=1)
    faulty = simulate(
        ref,
        rate_hz=100.0,
        duration=20.0,
        sensors=dataclasses.replace(
            sensors, fix_timing=FixTiming(jitter=0.02, drop=0.2, burst=3.0)
        ),
        effects=PlantEffects(overrun=0.05),
        seed=1,
    )
    m0, m = base.metrics, faulty.metrics
    assert m0["samples_skipped"] == 0 and m0["fixes_dropped"] == 0
    # 2000 samples at 5 %: 100 +- 10
    assert 60 <= m["samples_skipped"] <= 140
    assert m["fixes_dropped"] > 0
    assert m["position_error_late_max"] < 3 * m0["position_error_late_max"] + 5e-3
    assert any("skipped" in w for w in faulty.warnings())


def test_the_command_line_form_of_the_fix_timing():
    assert parse_fix_timing("jitter=0.01, drop=0.1,burst=2") == FixTiming(
        jitter=0.01, drop=0.1, burst=2.0
    )
    assert parse_fix_timing("none") == FixTiming()
    for text, message in [
        ("drop=2", "fix_timing: drop must be in [0, 0.95], got 2"),
        (
            "late=1",
            "fix_timing: expected none or a list of jitter=..., drop=..., burst=...; got 'late=1'",
        ),
        ("drop=0.1,drop=0.2", "fix_timing: drop given twice"),
        ("burst=2", "fix_timing: burst needs a drop probability above 0"),
        (
            "drop=0.9,burst=5",
            "fix_timing: burst must be 0 or at least 9 fixes with drop 0.9, got 5",
        ),
    ]:
        with pytest.raises(ParameterError) as exc:
            parse_fix_timing(text)
        assert str(exc.value) == message
    with pytest.raises(ParameterError) as exc:
        Sensors(exact=False, fix_timing=FixTiming(drop=0.1))
    assert str(exc.value) == (
        "sensors: fix_timing: timing faults of the pose fixes need sensors with pose "
        "fixes (pose=...)"
    )
