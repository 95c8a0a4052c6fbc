"""The robust designs (docs/robust.md): the disturbance estimate, the switching gains sized
from the bound, the observer; one implementation in every path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agvsmc import (
    Disturbance,
    Noise,
    ParameterError,
    Setpoint,
    SMCController,
    Uncertainty,
    VehicleParams,
    make_trajectory,
    run_batch,
    run_montecarlo,
    simulate,
)
from agvsmc.control import Envelope, Gains, RobustTuning, disturbance_bounds
from agvsmc.control.robust import SLOPE_WEIGHT, delay_prediction, eso_gains
from agvsmc.laws import ImprovedLaw
from agvsmc.sim import COLUMNS, METRIC_NAMES

ROBUST = ("discrete", "continuous-switching", "continuous-boundary", "continuous-eso")


def _follows(s, law, T):
    """``max |s[k+1] - target(s[k])|`` with the clamped discrete law as target."""
    nxt = np.array([x + T * law.rate(float(x)) for x in s[:-1]])
    nxt[nxt * s[:-1] <= 0.0] = 0.0
    return np.abs(s[1:] - nxt)


# --- the disturbance estimate on a linear channel ----------------------------------------


def test_a_constant_load_is_estimated_exactly_from_the_second_sample():
    """Speed channel alone (setpoint, nominal vehicle), a constant 0.1 N m load: a constant
    matched disturbance of an exact linear model. The estimate is the last sample's
    disturbance, exact from the second sample on (and its slope zero), so from there s3
    follows s3[k+1] = s3[k] + T R(s3[k]) again, to rounding (measured 1.8e-15); the first
    step misses by T times the load's 55 m/s^3 in s3 (0.055)."""
    law, T = ImprovedLaw(), 1e-3
    load = Disturbance("constant", 0.1)
    robust = simulate(Setpoint(1.0, 0.0), duration=3.0, disturbance=load)
    gap = _follows(robust.s3, law, T)
    assert np.max(gap[1:]) <= 1e-9 and gap[0] > 0.05  # the first sample does not know it
    plain = simulate(
        Setpoint(1.0, 0.0), duration=3.0, disturbance=load, controller="discrete-nominal"
    )
    assert np.min(_follows(plain.s3, law, T)[3:]) > 0.05  # 87 m/s^3 * T, unopposed


def test_a_sine_load_is_followed_to_the_second_order_of_the_period():
    """A 0.1 N m load at 2 Hz: the two-sample slope predicts it to O((omega T)^2) of its
    size in s (T * 87 m/s^3 = 0.087 at 1 kHz): measured 1.3e-5 after the first second."""
    law, T = ImprovedLaw(), 1e-3
    r = simulate(Setpoint(1.0, 0.0), duration=3.0, disturbance=Disturbance("sine", 0.1, 2.0))
    assert np.max(_follows(r.s3, law, T)[1000:]) <= 5e-5


def test_the_two_sample_slope_is_stable_for_every_input_gain_error_below_one():
    """The estimate feeds back through an input-gain error eps: delta[k+1] = -eps p[k]
    (docs/robust.md). Iterated with the library's own predictor, the loop decays for
    |eps| < 1; the linear extrapolation 2 delta[k] - delta[k-1] grows for eps > 1/3."""

    def run(eps, predict, n=400):
        d1 = d2 = 0.0
        n_est, delta, peak = 0, 1.0, 0.0
        for _ in range(n):
            p, f = predict(delta, d1, d2, n_est)
            d1, d2, n_est = f, d1, n_est + 1
            delta = -eps * p
            peak = abs(delta)
        return peak

    ours = lambda delta, f1, f2, n: delay_prediction(delta, f1, f2, n, 1.0)  # noqa: E731

    def linear(delta, f1, f2, n):
        return (2.0 * delta - f1 if n >= 1 else delta), delta

    for eps in (-0.95, -0.5, 0.3, 0.5, 0.8, 0.95):
        assert run(eps, ours) < 1e-3, eps
    assert run(0.5, linear) > 1e3 and run(0.3, linear) < 1e-3
    assert SLOPE_WEIGHT == 0.5


# --- parameter errors, the designs side by side -------------------------------------------


def test_a_fixed_uncertain_vehicle_is_held_at_the_nominal_accuracy():
    """+-20 % on every parameter (fixed, mixed signs) and 0.1 N m: with the paper's gains
    the robust design's late error is within a factor 2 of the nominal vehicle's, and the
    plain design loses the path; with the rule's (the default) it is within the issue's
    1e-5 m at 1 kHz."""
    p = VehicleParams()
    plant = VehicleParams(
        r=0.12, l=0.64, J=0.006, M=16.0, m=1.2, J_z=7.68, k_T=0.0016, k_R=2.4, k_e=0.4
    )
    assert all(abs(a / b - 1) == pytest.approx(0.2) for a, b in zip(plant.physical, p.physical))
    ref, load = make_trajectory("sine"), Disturbance("constant", 0.1)
    paper = Gains(preset="paper")
    nominal = simulate(ref, gains=paper).metrics["position_error_late_max"]
    robust = simulate(ref, plant=plant, disturbance=load, gains=paper).metrics
    plain = simulate(
        ref, plant=plant, disturbance=load, gains=paper, controller="discrete-nominal"
    ).metrics
    assert robust["position_error_late_max"] <= 2.0 * nominal
    assert robust["saturation_time_after_1s"] == 0.0
    assert plain["position_error_late_max"] > 0.1
    rule = simulate(ref, plant=plant, disturbance=load).metrics
    assert rule["position_error_late_max"] <= 1e-5
    assert rule["saturation_time_after_1s"] == 0.0


def test_the_default_design_on_the_nominal_vehicle_is_no_worse_than_the_plain_one():
    ref = make_trajectory("sine")
    for rate in (1000.0, 100.0):
        robust = simulate(ref, rate_hz=rate).metrics
        plain = simulate(ref, rate_hz=rate, controller="discrete-nominal").metrics
        assert robust["position_error_late_max"] <= plain["position_error_late_max"]
        chat = lambda m: 0.5 * (m["chattering_left"] + m["chattering_right"])  # noqa: E731
        assert chat(robust) <= 1.5 * chat(plain)


def test_the_default_switching_gains_are_the_documented_bound():
    """K = 1.1 x the bound of |D| for the paper's vehicle, +-20 %, 0.1 N m, the sine's
    envelope (nominal continuous run with the paper's gains), rounded up to 10."""
    run = simulate(make_trajectory("sine"), controller="continuous", gains=Gains(preset="paper"))
    d3, d4 = disturbance_bounds(VehicleParams(), 0.2, 0.1, Envelope.of(run))
    tune = RobustTuning()
    assert tune.K_speed == 10 * math.ceil(1.1 * d3 / 10)
    assert tune.K_attitude == 10 * math.ceil(1.1 * d4 / 10)
    # the bound grows with the error and the load, and is 0 without either
    assert disturbance_bounds(VehicleParams(), 0.0, 0.0, Envelope.of(run)) == (0.0, 0.0)
    assert disturbance_bounds(VehicleParams(), 0.3, 0.1, Envelope.of(run))[0] > d3


def test_the_observer_has_its_poles_where_asked():
    T, w = 1e-3, 800.0
    l1, l2 = eso_gains(w, T)
    # error dynamics of the current observer: (I - L C) A, A = [[1, T], [0, 1]]
    M = np.array([[1 - l1, (1 - l1) * T], [-l2, 1 - l2 * T]])
    np.testing.assert_allclose(
        sorted(np.abs(np.linalg.eigvals(M))), [math.exp(-w * T)] * 2, rtol=1e-6
    )
    assert eso_gains(0.0, T) == eso_gains(0.5 * math.pi / T, T)  # the default bandwidth


def _load_in_s3(vehicle: VehicleParams, torque: float) -> float:
    """What a load ``torque`` on each wheel puts into ds3/dt, m/s^3: ``2 k_R T_load /
    (k_T S_v)``, ``S_v = 2 J / r + 2 m r + r M`` (docs/robust.md; 87 m/s^3 for 0.1 N m on
    the paper's vehicle), written here from the vehicle's data."""
    p = vehicle
    S_v = 2.0 * p.J / p.r + 2.0 * p.m * p.r + p.r * p.M
    return 2.0 * p.k_R * torque / (p.k_T * S_v)


@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_the_boundary_layer_holds_a_constant_load_where_its_slope_meets_it(rate):
    """Inside the layer the switching term is linear, -K s / phi with phi = K T: a
    constant load D3 then rests s3 where R(s3) - s3 / T = D3 (a root found here), not at
    the sign function's chattering. Speed channel alone, a heavier vehicle, 20 s."""
    from scipy.optimize import brentq

    vehicle = VehicleParams(M=26.0)
    D3, T = _load_in_s3(vehicle, 0.1), 1.0 / rate
    law, K = ImprovedLaw(), RobustTuning().K_speed
    expected = brentq(lambda s: law.rate(s) - K * s / (K * T) - D3, -1e3, 0.0, xtol=1e-15)
    r = simulate(
        Setpoint(1.0, 0.0),
        duration=20.0,
        rate_hz=rate,
        plant=vehicle,
        vehicle=vehicle,
        disturbance=Disturbance("constant", 0.1),
        controller="continuous-boundary",
    )
    late = r.s3[len(r.t) // 2 :]
    np.testing.assert_allclose(late, expected, rtol=1e-6)
    assert abs(expected) == pytest.approx(D3 * T, rel=0.02)  # the slope 1/T dominates R (1.4 %
    # of the root is R at 200 Hz)


@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_the_observer_takes_a_constant_load_out_of_the_sliding_variable(rate):
    """The extended state observer integrates what the model misses: a constant load
    leaves no offset in s3 (the design without it rests where the reaching law meets the
    load, tens of m/s^2 away), and its estimate of the disturbance is the load's."""
    vehicle = VehicleParams(M=26.0)
    load = Disturbance("constant", 0.1)
    spec = dict(duration=20.0, rate_hz=rate, plant=vehicle, vehicle=vehicle, disturbance=load)
    observed = simulate(Setpoint(1.0, 0.0), controller="continuous-eso", **spec)
    plain = simulate(Setpoint(1.0, 0.0), controller="continuous", **spec)
    half = len(observed.t) // 2
    assert np.max(np.abs(observed.s3[half:])) <= 1e-9
    assert np.min(np.abs(plain.s3[half:])) > 10.0


def test_the_observer_converges_to_a_constant_disturbance_at_its_poles():
    """eso_update on ds/dt = rate + D with D constant and the rate known: the estimation
    error (s - z, D - w) evolves by the current observer's error matrix, written here,
    and w reaches D."""
    from agvsmc.control.robust import eso_update

    T, D, bandwidth = 2e-3, -37.5, 600.0
    l1, l2 = eso_gains(bandwidth, T)
    M = np.array([[1 - l1, (1 - l1) * T], [-l2, 1 - l2 * T]])
    rng = np.random.default_rng(3)
    s, z, w, rate = 0.4, 0.0, 0.0, 0.0
    z, w = eso_update(False, z, w, rate, s, l1, l2, T)
    assert (z, w) == (s, 0.0)
    error = np.array([0.0, D])
    for k in range(60):
        rate = float(rng.normal(0.0, 50.0))
        s = s + T * (rate + D)
        z, w = eso_update(True, z, w, rate, s, l1, l2, T)
        error = M @ error
        np.testing.assert_allclose([s - z, D - w], error, rtol=1e-9, atol=1e-9, err_msg=k)
    assert w == pytest.approx(D, rel=1e-9)


# --- one implementation in every path ----------------------------------------------------


@pytest.mark.parametrize("name", ROBUST)
def test_each_design_is_the_same_in_simulate_the_object_and_the_batch(name):
    ref = make_trajectory("function")
    plant = VehicleParams(M=23.0, k_R=1.8)
    r = simulate(ref, duration=1.0, controller=name, x0=(0.1, -0.2, 0.3))
    b = run_batch(ref, [[0.1, -0.2, 0.3]], duration=1.0, controller=name)
    for j, col in enumerate(COLUMNS):
        np.testing.assert_allclose(
            b.data[0, :, j], getattr(r, col), rtol=0, atol=1e-12, equal_nan=True, err_msg=col
        )
    for jm, metric in enumerate(METRIC_NAMES):
        expected = r.metrics[metric]
        value = b.metric_table[0, jm]
        assert (
            np.isnan(value)
            if expected is None
            else value == pytest.approx(expected, rel=1e-12, abs=1e-12)
        ), metric
    # the controller object, stepped by hand on the true plant, is the simulation
    from agvsmc.control import make_controller
    from agvsmc.plant import DiscretePlant

    mismatch = simulate(ref, duration=0.5, controller=name, plant=plant)
    ctrl = make_controller(name, ref, rate_hz=1000.0)
    dp = DiscretePlant.from_params(plant, ctrl.dt)
    state = (0.0,) * 7
    for k in range(len(mismatch.t)):
        u = ctrl.step(k * ctrl.dt, state)
        assert u == (mismatch.u_left[k], mismatch.u_right[k]), k
        state = dp.step(state, *u)


@pytest.mark.parametrize("name", ROBUST)
def test_python_and_compiled_agree_with_noise_and_uncertainty(name):
    spec = dict(
        runs=3,
        seed=5,
        duration=0.4,
        uncertainty=Uncertainty(0.2),
        controller=name,
        disturbance=Disturbance("random", 0.1),
        noise=Noise(voltage=0.05, speed=1e-3, yaw_acceleration=1e-2),
    )
    a = run_montecarlo(make_trajectory("sine"), **spec, compiled=True)
    b = run_montecarlo(make_trajectory("sine"), **spec, compiled=False)
    np.testing.assert_allclose(a.metric_table, b.metric_table, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.final, b.final, rtol=0, atol=1e-12)


def test_failures_count_lost_paths_and_divergences_apart():
    r = run_montecarlo(
        make_trajectory("sine"),
        runs=4,
        seed=1,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
        controller="discrete-nominal",
        gains=Gains(preset="paper"),  # the plain design loses each of these with them
    )
    s = r.summary()
    assert s["failures"] == 4 and s["diverged"] == 0 and s["lost_tracking"] == 0.1
    assert r.failed.all() and not r.diverged.any()
    frame = r.runs_frame()
    assert frame["failed"].all() and not frame["diverged"].any()
    ok = run_montecarlo(
        make_trajectory("sine"),
        runs=4,
        seed=1,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
    ).summary()
    assert ok["failures"] == 0


# --- bad tuning -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (
            {
                "robust": RobustTuning(observer_bandwidth=5000.0),
                "mode": "continuous",
                "estimator": "eso",
            },
            "robust: observer_bandwidth must be below the Nyquist frequency pi * rate = 3141.59 "
            "rad/s, got 5000",
        ),
        (
            {"robust": RobustTuning(estimate_bandwidth=4000.0)},
            "robust: estimate_bandwidth must be below the Nyquist frequency pi * rate = 3141.59 "
            "rad/s, got 4000",
        ),
        (
            {"estimator": "eso"},
            "estimator 'eso' is the continuous design's observer; the discrete design uses 'delay'",
        ),
        (
            {"estimator": "delay", "mode": "continuous"},
            "estimator 'delay' needs the discrete "
            "design (it predicts with the exact zero-order-hold model)",
        ),
        ({"estimator": "kalman"}, "unknown estimator 'kalman'; choose from none, delay, eso"),
        ({"switching": "smooth"}, "unknown switching 'smooth'; choose from none, sign, boundary"),
        ({"robust": {"K_speed": 1.0}}, "robust must be a RobustTuning, got {'K_speed': 1.0}"),
    ],
)
def test_bad_design_options_are_named(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        SMCController(make_trajectory("sine"), **kwargs)
    assert str(exc.value) == message


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"estimate_bandwidth": -1.0}, "robust: estimate_bandwidth must be >= 0, got -1"),
        (
            {"observer_bandwidth": float("nan")},
            "robust: observer_bandwidth must be finite, got nan",
        ),
        ({"K_speed": float("inf")}, "robust: K_speed must be finite, got inf"),
        ({"K_attitude": -5.0}, "robust: K_attitude must be in [0, 1e+09], got -5"),
        ({"boundary_layer": "thin"}, "robust: boundary_layer must be a real number, got 'thin'"),
    ],
)
def test_bad_tuning_values_are_named(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        RobustTuning(**kwargs)
    assert str(exc.value) == message


def test_cli_robust_tuning(capsys, tmp_path):
    import json

    from agvsmc.cli import main

    code = main(
        [
            "simulate",
            "--trajectory",
            "sine",
            "--duration",
            "0.5",
            "--controller",
            "continuous-eso",
            "--robust",
            "observer_bandwidth=800",
            "--out",
            str(tmp_path / "o"),
            "--json",
        ]
    )
    out, err = capsys.readouterr()
    assert (
        code == 0
        and json.loads(out)["config"]["controller"]["options"]["robust"]["observer_bandwidth"]
        == 800.0
    )
    code = main(
        ["simulate", "--trajectory", "sine", "--robust", "omega=1", "--out", str(tmp_path / "p")]
    )
    out, err = capsys.readouterr()
    assert code == 2 and err == (
        "agvsmc: error: robust: unknown key 'omega'; its keys are "
        "K_speed, K_attitude, boundary_layer, estimate_bandwidth, "
        "input_gain_speed, input_gain_attitude, observer_bandwidth\n"
    )


def test_the_delayed_estimate_is_bounded_by_what_the_voltage_can_cancel():
    from agvsmc.control.robust import bounded_estimate, estimate_bound

    assert estimate_bound(-0.125, 24.0) == 6.0  # 2 x 24 V x |ds'/du'|
    assert [bounded_estimate(v, 6.0) for v in (-7.0, -6.0, 5.5, 6.0, 9.0)] == [
        -6.0,
        -6.0,
        5.5,
        6.0,
        6.0,
    ]
    assert bounded_estimate(1e300, math.inf) == 1e300  # the continuous designs: no bound
    # the continuous designs have no delayed estimate, so no bound; the discrete one has
    c = SMCController(make_trajectory("sine"), mode="continuous").design
    d = SMCController(make_trajectory("sine")).design
    assert c.bound3 == c.bound4 == math.inf and 0.0 < d.bound3 < math.inf


# --- input-gain errors beyond the estimate's range ----------------------------------------

#: +-30 % on every parameter, the signs that give the sine's 100 Hz design a next-sample
#: input gain 2.59 (s3) and 1.99 (s4) times nominal: beyond what the delayed estimate
#: holds with the nominal gain inverted (ratio below 2).
_STRONG = tuple(
    x * (1.0 + 0.3 * s)
    for x, s in zip(VehicleParams().physical, (-1, -1, -1, -1, -1, -1, 1, -1, 1))
)


def test_the_input_gain_ratios_are_those_of_the_exact_hold_models():
    """The ratios (the plant's exact ZOH input vectors, compiled, one vehicle after
    another) against scipy's expm of each channel's augmented matrix, written here from the
    model (``d2v/dt2 = -a_v v - b dv/dt + g_v u'_1``, ``d3theta/dt3 = -a_a omega - b
    domega/dt + g_a u'_2``), and ``ds3'/du'_1 = c0 g_v0 + g_v1``, ``ds4'/du'_2 = c1 g_a0 +
    c2 g_a1 + g_a2`` of it."""
    from scipy.linalg import expm

    from agvsmc.control.robust import input_gain_ratios
    from agvsmc.plant.vehicle import model_coefficients

    def gains(row, T, c0, c1, c2):
        a_v, b, g_v, a_a, g_a = model_coefficients(*row)
        speed = np.array([[0.0, 1.0, 0.0], [-a_v, -b, g_v], [0.0, 0.0, 0.0]])
        attitude = np.zeros((4, 4))
        attitude[0, 1] = attitude[1, 2] = 1.0
        attitude[2, 1:4] = (-a_a, -b, g_a)
        gv, ga = expm(speed * T)[:2, 2], expm(attitude * T)[:3, 3]
        return c0 * gv[0] + gv[1], c1 * ga[0] + c2 * ga[1] + ga[2]

    nominal = VehicleParams()
    params = np.array([_STRONG, nominal.physical, [1.1 * x for x in nominal.physical]])
    for rate, (c0, c1, c2) in ((50.0, (10.0, 100.0, 20.0)), (1000.0, (300.0, 9e4, 600.0))):
        T = 1.0 / rate
        r3, r4 = input_gain_ratios(nominal, params, T, c0, c1, c2)
        n3, n4 = gains(nominal.physical, T, c0, c1, c2)
        for i, row in enumerate(params):
            g3, g4 = gains(row, T, c0, c1, c2)
            assert r3[i] == pytest.approx(g3 / n3, rel=1e-12)
            assert r4[i] == pytest.approx(g4 / n4, rel=1e-12)
        assert r3[1] == pytest.approx(1.0, rel=1e-13) and r4[1] == pytest.approx(1.0, rel=1e-13)


@pytest.mark.parametrize(
    "reference, rate, duration",
    [("sine", 100.0, 20.0), ("lane-change", 100.0, None), ("sine", 50.0, 60.0)],
)
def test_a_vehicle_beyond_twice_the_input_gain_is_held_with_the_scaled_gain(
    reference, rate, duration
):
    """A vehicle whose input gains are beyond the delayed estimate's range with the
    nominal gain inverted loses the path (limit cycle at the 24 V limit); with each
    channel's gain scaled to its ratio over HELD_GAIN_RATIO it is held, with no time at
    the limit after the first second (docs/robust.md, "Input-gain errors")."""
    from agvsmc.control.robust import HELD_GAIN_RATIO, input_gain_ratios
    from agvsmc.paths.waypoints import ROUTES, make_route
    from agvsmc.plant import PHYSICAL

    ref = make_route(reference) if reference in ROUTES else make_trajectory(reference)
    plant = VehicleParams(**dict(zip(PHYSICAL, _STRONG)))
    g = Gains().resolved(rate)
    r3, r4 = input_gain_ratios(VehicleParams(), [_STRONG], 1.0 / rate, g.c0, g.c1, g.c2)
    assert max(r3[0], r4[0]) > 1.95
    run = dict(plant=plant, disturbance=Disturbance("constant", 0.1), rate_hz=rate)
    if duration:
        run["duration"] = duration
    error = "moving_error_max" if reference in ROUTES else "position_error_late_max"
    assert simulate(ref, **run).metrics[error] > 0.1
    scaled = RobustTuning(
        input_gain_speed=max(1.0, r3[0] / HELD_GAIN_RATIO),
        input_gain_attitude=max(1.0, r4[0] / HELD_GAIN_RATIO),
    )
    held = simulate(ref, robust=scaled, **run).metrics
    assert held[error] < 1e-3 and held["saturation_time_after_1s"] == 0.0


def test_the_scaled_input_gain_is_what_the_delayed_estimate_design_inverts():
    """Scale k: the discrete design with the estimate predicts and inverts k times the
    exact ZOH input vectors (its bound too); the one without the estimate keeps the
    nominal ones (nothing would make up what a larger gain withholds)."""
    from agvsmc.plant import DiscretePlant

    ref, tune = make_trajectory("sine"), RobustTuning(input_gain_speed=1.5, input_gain_attitude=2.0)
    n = DiscretePlant.from_params(VehicleParams(), 0.01)
    base = SMCController(ref, rate_hz=100.0).design
    d = SMCController(ref, rate_hz=100.0, robust=tune).design
    assert d.zoh.gam_v == pytest.approx(1.5 * np.asarray(n.gam_v), rel=1e-15)
    assert d.zoh.gam_a == pytest.approx(2.0 * np.asarray(n.gam_a), rel=1e-15)
    assert d.zoh.phi_v == base.zoh.phi_v and d.bound3 == pytest.approx(1.5 * base.bound3)
    assert d.bound4 == pytest.approx(2.0 * base.bound4)
    plain = SMCController(ref, rate_hz=100.0, robust=tune, estimator="none").design
    assert plain.zoh == SMCController(ref, rate_hz=100.0, estimator="none").design.zoh


def test_the_input_gains_are_sized_for_the_quantile_of_the_cases_uncertainty():
    """The recipe (compare): +-20 % keeps the nominal gain on both channels; +-40 % scales
    each channel so that GAIN_QUANTILE of the drawn vehicles stay below HELD_GAIN_RATIO
    times it, and no smaller scale (to its rounding of 0.01) would."""
    import dataclasses

    from agvsmc.control.robust import HELD_GAIN_RATIO, input_gain_ratios
    from agvsmc.sim import RunConfig
    from agvsmc.sim.simulate import draw_vehicles
    from agvsmc.studies import compare as cmp

    base = RunConfig.from_dict({"reference": {"name": "sine"}, "rate_hz": 100.0, "runs": 100})
    narrow = dataclasses.replace(base, uncertainty=Uncertainty(0.2))
    assert cmp.sized_input_gains(narrow) == RobustTuning()
    assert cmp.compare_case(narrow, ["discrete"], load=False)[1] == {}
    wide = dataclasses.replace(base, uncertainty=Uncertainty(0.4))
    tune = cmp.sized_input_gains(wide)
    g = Gains().resolved(100.0)
    drawn = draw_vehicles(dataclasses.replace(wide, runs=cmp.GAIN_DRAWS, seed=cmp.GAIN_SEED))
    ratios = input_gain_ratios(VehicleParams(), drawn.params, 0.01, g.c0, g.c1, g.c2)
    for scale, r in zip((tune.input_gain_speed, tune.input_gain_attitude), ratios):
        assert scale > 1.5
        assert np.mean(r > HELD_GAIN_RATIO * scale) <= 1.0 - cmp.GAIN_QUANTILE
        assert np.mean(r > HELD_GAIN_RATIO * (scale - 0.01)) > 1.0 - cmp.GAIN_QUANTILE
    assert cmp.compare_case(wide, ["discrete"], load=False)[1] == {"robust": tune}
    assert cmp.compare_case(wide, ["discrete-nominal", "kanayama"], load=False)[1] == {}


def test_no_vehicle_of_the_wide_monte_carlo_is_lost_with_the_sized_gains():
    """The compare case 'sine, +-40 %' at 100 Hz (1,000 vehicles, 0.1 N m): with the
    nominal gain inverted, vehicles are lost (measured 20); with the recipe's scales
    none, and the 95th percentile late error stays below 1e-3 m."""
    import dataclasses

    from agvsmc.control import ControllerChoice
    from agvsmc.sim.simulate import montecarlo
    from agvsmc.studies.compare import compare_cases, sized_input_gains

    case = dict(compare_cases(runs=1000))["sine, +-40 %"]
    assert case.disturbance == Disturbance("constant", 0.1) and case.rate_hz == 100.0
    assert montecarlo(case).runs_frame()["failed"].sum() > 5
    sized = dataclasses.replace(
        case, controller=ControllerChoice("discrete", {"robust": sized_input_gains(case)})
    )
    frame = montecarlo(sized).runs_frame()
    late = frame["position_error_late_max"]
    assert frame["failed"].sum() == 0 and late.quantile(0.95) < 1e-3
