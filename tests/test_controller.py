"""The controller (Eq 7-16, 45-50): chain-rule feedforward, the reaching phase, its contract."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from agvsmc import ParameterError
from agvsmc.control import Gains, SMCController
from agvsmc.paths import Setpoint
from agvsmc.control.outer_loop import heading_jerk, heading_rates, speed_profile, travel_direction
from agvsmc.laws import DoublePowerLaw, ImprovedLaw, QuickPowerLaw
from agvsmc.sim import simulate
from agvsmc.paths import Trajectory, make_trajectory

#: The tests of the reaching laws (Eq 45-50) watch the sliding variables follow a law, which
#: they do only while the voltage is not clipped: with the paper's slow surfaces (s3(0) = 3,
#: s4(0) = 3 from rest) it is not; the rule's fast ones clip the start (docs/design-rule.md).
PAPER = Gains(preset="paper")


def test_heading_and_speed_derivatives_against_sympy():
    """theta_d = atan2(u2, u1) and |z| differentiated symbolically along a known z(t)."""
    t = sp.Symbol("t", real=True)
    u1 = 1 + 0.3 * t + 0.1 * t**2 - 0.02 * t**4
    u2 = 0.5 - 0.2 * t + 0.05 * t**3
    theta = sp.atan2(u2, u1)
    mag = sp.sqrt(u1**2 + u2**2)
    t0 = 0.7
    at = lambda e: float(e.subs(t, t0))  # noqa: E731
    z = [complex(at(sp.diff(u1, t, k)), at(sp.diff(u2, t, k))) for k in range(4)]
    w, dw = heading_rates(z[0], z[1], z[2])
    assert w.imag == pytest.approx(at(sp.diff(theta, t)), rel=1e-13)
    assert dw.imag == pytest.approx(at(sp.diff(theta, t, 2)), rel=1e-13)
    assert heading_jerk(z[0], z[2], z[3], w, dw) == pytest.approx(
        at(sp.diff(theta, t, 3)), rel=1e-12
    )
    v, dv, ddv = speed_profile(1.0, z[0], w, dw)
    assert (v, dv, ddv) == pytest.approx(
        (at(mag), at(sp.diff(mag, t)), at(sp.diff(mag, t, 2))), rel=1e-13
    )
    assert speed_profile(-1.0, z[0], w, dw) == pytest.approx((-v, -dv, -ddv))


@pytest.mark.parametrize(
    "e,sign",
    [
        (0.0, 1.0),
        (1.5, 1.0),
        (-1.5, 1.0),
        (math.pi / 2, 0.0),
        (-math.pi / 2, 0.0),
        (2.0, -1.0),
        (math.pi, -1.0),
    ],
)
def test_travel_direction(e, sign):
    assert travel_direction(e) == sign


@pytest.mark.parametrize(
    "reference",
    [make_trajectory("sine"), make_trajectory("function"), Setpoint(v_d=1.0, theta_d=1.0)],
    ids=["sine", "function", "setpoint"],
)
@pytest.mark.parametrize(
    "law", [ImprovedLaw(), QuickPowerLaw(), DoublePowerLaw()], ids=lambda x: x.name
)
def test_sliding_variables_follow_the_reaching_law(reference, law):
    """End-to-end proof of Eq 45-50: at 10 kHz with feedforward, s3(t), s4(t) follow the
    law's own solution from their initial values within 3 % of |s(0)|."""
    r = simulate(
        reference, law=law, gains=PAPER, rate_hz=10_000.0, duration=8.0, controller="continuous"
    )
    for s in (r.s3, r.s4):
        big_t = law.reaching_time(s[0])
        phase = r.t <= big_t
        assert r.t[-1] > big_t
        expected = law.solve(s[0], r.t[phase]).s
        assert np.max(np.abs(s[phase] - expected)) <= 0.03 * abs(s[0])
        assert abs(s[0]) > 1.0  # a real reaching phase, not a trivial one


def test_feedforward_off_breaks_the_reaching_law_on_a_curve():
    """Without feedforward s4 does not follow the law: the omitted terms act as a disturbance."""
    law = ImprovedLaw()
    r = simulate(
        make_trajectory("sine"),
        law=law,
        rate_hz=10_000.0,
        duration=6.5,
        feedforward=False,
        controller="continuous",
    )
    expected = law.solve(r.s4[0], r.t).s
    assert np.max(np.abs(r.s4 - expected)) > 0.1 * abs(r.s4[0])


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_step_loop_reproduces_the_simulator(mode):
    ref = make_trajectory("function")
    r = simulate(ref, rate_hz=500.0, duration=2.0, controller=mode)
    assert r.config["controller"]["name"] == mode
    from agvsmc.plant import DiscretePlant, VehicleParams

    ctrl = SMCController(ref, rate_hz=500.0, mode=mode)
    plant = DiscretePlant.from_params(VehicleParams(), ctrl.dt)
    state = (0.0,) * 7
    for k in range(len(r.t)):
        u_l, u_r = ctrl.step(k * ctrl.dt, state)
        assert (u_l, u_r) == (r.u_left[k], r.u_right[k])
        state = plant.step(state, u_l, u_r)


def test_held_heading_when_the_reference_stands_still():
    ref = Trajectory.from_expressions("1", "2")
    ctrl = SMCController(ref)
    d = ctrl.step_detail(0.0, (1.0, 2.0, 0.4, 0.0, 0.0, 0.0, 0.0))
    assert d.theta_d == 0.4 and d.v_d == 0.0 and d.e_theta == 0.0
    assert (d.s3, d.s4, d.u_left, d.u_right) == (0.0, 0.0, 0.0, 0.0)


def test_time_must_be_a_real_number():
    ctrl = SMCController(make_trajectory("sine"))
    with pytest.raises(ParameterError) as exc:
        ctrl.step("0", (0.0,) * 7)
    assert str(exc.value) == "t must be a real number, got '0'"
    with pytest.raises(ParameterError) as exc:
        ctrl.step(float("nan"), (0.0,) * 7)
    assert str(exc.value) == "t must be finite, got nan"
    first = ctrl.step(np.float64(0.0), np.zeros(7))
    ctrl.reset()
    assert first == ctrl.step(0, [0] * 7)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"vehicle": []}, "vehicle must be a VehicleParams, got []"),
        ({"gains": 5}, "controller.options: gains must be a Gains, got 5"),
        ({"x0": None}, "x0 must be X,Y,THETA (3 numbers), got None"),
        ({"feedforward": "no"}, "controller.options: feedforward must be True or False, got 'no'"),
        (
            {"controller": 3},
            "controller must be a registered controller's name, a {name, "
            "options} table or a controller, got 3",
        ),
        ({"plant": "heavy"}, "plant must be a VehicleParams, got 'heavy'"),
        ({"noise": 0.1}, "noise must be a Noise, got 0.1"),
        ({"seed": 1.5}, "seed must be an integer, got 1.5"),
    ],
)
def test_simulate_refuses_wrong_types_by_name(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        simulate(make_trajectory("sine"), duration=0.1, **kwargs)
    assert str(exc.value) == message


def test_voltages_are_clipped():
    ctrl = SMCController(Setpoint(v_d=5.0, theta_d=0.0), law=QuickPowerLaw(k1=1e5))
    u = ctrl.step(0.0, (0.0,) * 7)
    assert u == (24.0, 24.0)


@pytest.mark.parametrize(
    "state,message",
    [
        ((0.0,) * 6, "state must have 7 entries (X, Y, theta, v, dv_dt, omega, domega_dt), got 6"),
        ((0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0), "state entry theta must be finite, got nan"),
        ((0.0, 0.0, 0.0, "fast", 0.0, 0.0, 0.0), "state entry v must be a number, got 'fast'"),
        (
            None,
            "state must be a sequence of 7 numbers (X, Y, theta, v, dv_dt, omega, domega_dt), "
            "got None",
        ),
        (
            "1234567",
            "state must be a sequence of 7 numbers (X, Y, theta, v, dv_dt, omega, "
            "domega_dt), got '1234567'",
        ),
        (
            dict.fromkeys("abcdefg", 0.0),
            "state must be a sequence of 7 numbers (X, Y, theta, v, "
            "dv_dt, omega, domega_dt), got {'a': 0.0, 'b': 0.0, 'c': "
            "0.0, 'd': 0.0, 'e': 0.0, 'f': 0.0, 'g': 0.0}",
        ),
        (
            True,
            "state must be a sequence of 7 numbers (X, Y, theta, v, dv_dt, omega, domega_dt), "
            "got True",
        ),
        ((0.0, 0.0, 1j, 0.0, 0.0, 0.0, 0.0), "state entry theta must be a number, got 1j"),
        ((0.0, True, 0.0, 0.0, 0.0, 0.0, 0.0), "state entry Y must be a number, got True"),
    ],
)
def test_bad_state_is_named(state, message):
    with pytest.raises(ParameterError) as exc:
        SMCController(make_trajectory("sine")).step(0.0, state)
    assert str(exc.value) == message


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"rate_hz": 5.0}, "rate_hz must be in [10, 100000], got 5"),
        ({"rate_hz": 2e5}, "rate_hz must be in [10, 100000], got 200000"),
        ({"law": "improved"}, "law must be a ReachingLaw, got 'improved'"),
        ({"mode": "digital"}, "unknown SMC mode 'digital'; choose from discrete, continuous"),
        ({"gains": 5}, "gains must be a Gains, got 5"),
        ({"vehicle": []}, "vehicle must be a VehicleParams, got []"),
        ({"feedforward": "no"}, "feedforward must be True or False, got 'no'"),
    ],
)
def test_bad_controller_arguments(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        SMCController(make_trajectory("sine"), **kwargs)
    assert str(exc.value) == message


def test_gains_validated():
    with pytest.raises(ValueError) as exc:
        Gains(c1=-1.0)
    assert str(exc.value) == "gains: c1 must be > 0, got -1"


# --- discrete-time design -------------------------------------------------------------


def _discrete_law_sequence(law, s0, T, n):
    out = [s0]
    for _ in range(n):
        s = out[-1]
        nxt = s + T * law.rate(s)
        out.append(0.0 if nxt * s <= 0.0 else nxt)
    return np.array(out)


@pytest.mark.parametrize("rate", [100.0, 1000.0])
@pytest.mark.parametrize(
    "law", [ImprovedLaw(), QuickPowerLaw(), DoublePowerLaw()], ids=lambda x: x.name
)
def test_discrete_speed_channel_follows_the_discrete_law(rate, law):
    """Speed channel alone (heading on target): s3_{k+1} = s3_k + T R(s3_k) to 1e-9."""
    r = simulate(
        Setpoint(v_d=1.0, theta_d=0.0),
        law=law,
        gains=PAPER,
        rate_hz=rate,
        duration=8.0,
        controller="discrete",
    )
    assert r.metrics["peak_voltage"] < 24.0 and not np.any(r.s4)
    expected = _discrete_law_sequence(law, r.s3[0], 1.0 / rate, len(r.t) - 1)
    assert np.max(np.abs(r.s3 - expected)) <= 1e-9
    assert abs(r.s3[0]) == 3.0 and abs(r.s3[-1]) < 1e-3  # a real reaching phase


def test_discrete_attitude_channel_follows_the_discrete_law():
    law = ImprovedLaw()
    r = simulate(
        Setpoint(v_d=0.0, theta_d=1.0),
        law=law,
        gains=PAPER,
        rate_hz=200.0,
        duration=8.0,
        controller="discrete",
    )
    assert r.metrics["peak_voltage"] < 24.0 and not np.any(r.s3)
    expected = _discrete_law_sequence(law, r.s4[0], 1.0 / 200.0, len(r.t) - 1)
    assert np.max(np.abs(r.s4 - expected)) <= 1e-9


def test_discrete_law_lands_on_the_surface_without_chattering():
    """The constant law would chatter by +-T k around 0; the clamp lands it exactly."""
    from agvsmc.laws import ConstantLaw

    r = simulate(
        Setpoint(v_d=1.0, theta_d=0.0),
        law=ConstantLaw(k=2.0),
        gains=PAPER,
        rate_hz=100.0,
        duration=3.0,
        controller="discrete",
    )
    # |s3(0)| = 3 falls by T k = 0.02 per sample and lands after 150 samples; from then on
    # |s3| is rounding (the state is measured, not the target), not a +-0.02 chatter
    assert r.s3[149] == pytest.approx(-0.02, abs=1e-12)
    assert np.max(np.abs(r.s3[150:])) < 1e-12


@pytest.mark.parametrize("name", ["sine", "function"])
@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_discrete_beats_continuous_on_the_curved_references(name, rate):
    ref = make_trajectory(name)
    disc = simulate(ref, rate_hz=rate, controller="discrete").metrics
    cont = simulate(ref, rate_hz=rate, controller="continuous").metrics
    assert disc["position_error_late_max"] < cont["position_error_late_max"]


def test_on_the_line_both_designs_are_exact_once_the_start_has_decayed():
    """With the paper's gains (the sampling study's), the line's only error is the transient of the start from rest (e^-t, outer loop):
    the late window of a 20 s run measures that transient, in which the continuous design
    happens to be ahead at 1 kHz (6.3e-5 m against 1.8e-4 m from the origin, 4.0e-5 m
    against 9.9e-5 m from rest on the reference; reported by the sampling study). After 40 s
    both are at rounding level; at 100 Hz the discrete design is ahead from either start."""
    ref = make_trajectory("line")
    on_ref = (1.0, 0.0, math.pi / 4)
    for x0 in ((0.0, 0.0, 0.0), on_ref):
        d = simulate(ref, gains=PAPER, rate_hz=100.0, controller="discrete", x0=x0).metrics
        c = simulate(ref, gains=PAPER, rate_hz=100.0, controller="continuous", x0=x0).metrics
        assert d["position_error_late_max"] < 1e-3 < 0.1 < c["position_error_late_max"]
    for mode in ("discrete", "continuous"):
        m = simulate(ref, gains=PAPER, rate_hz=1000.0, controller=mode, duration=40.0).metrics
        assert m["position_error_final"] < 1e-10


@pytest.mark.parametrize("rate,target", [(1000.0, 2e-4), (100.0, 1.5e-3)])
def test_discrete_meets_the_digital_targets_on_the_sine(rate, target):
    """The digital targets (DIGITAL_TARGETS) of the paper's gains: sine, 20 s, improved law,
    24 V, from rest at the origin (the rule's are tests/test_design_rule.py's)."""
    m = simulate(make_trajectory("sine"), gains=PAPER, rate_hz=rate, controller="discrete").metrics
    assert m["position_error_late_max"] <= target
    assert m["peak_voltage"] < 24.0
    assert m["saturation_time_left"] == m["saturation_time_right"] == 0.0


def test_the_discrete_design_follows_the_discrete_law_on_a_moving_reference():
    """On the circle at 1 kHz (outer loop active, references moving, heading turning) s3
    follows s3[k+1] = s3[k] + T R(s3[k]) to 1e-4 (measured 8.9e-6: what is left is the
    O(T^2) error of the one-sample-ahead prediction of v_d)."""
    law = ImprovedLaw()
    r = simulate(make_trajectory("circle"), gains=PAPER, rate_hz=1000.0, duration=10.0)
    T = 1e-3
    predicted = np.array([s + T * law.rate(float(s)) for s in r.s3[:-1]])
    clamp = predicted * r.s3[:-1] <= 0.0
    predicted[clamp] = 0.0
    gap = np.max(np.abs(r.s3[1:] - predicted))
    assert gap <= 1e-4
    assert abs(r.s3[0]) > 1.0 and r.metrics["peak_voltage"] < 24.0  # a real reaching phase


def test_numbers_beyond_the_float_range_are_refused_by_name():
    ctrl = SMCController(make_trajectory("sine"))
    with pytest.raises(ParameterError) as exc:
        ctrl.step(10**400, (0.0,) * 7)
    assert str(exc.value) == ("t must be finite, got " + "1" + "0" * 79 + "... (401 characters)")
    with pytest.raises(ParameterError) as exc:
        ctrl.step(0.0, (0.0, 10**400, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert str(exc.value) == (
        "state entry Y must be finite, got " + "1" + "0" * 79 + "... (401 characters)"
    )


class _ShortPath:
    def derivatives(self, t):
        return (0.0,) * 4, (0.0,) * 5


class _InfinitePath:
    def derivatives(self, t):
        return (0.0,) * 5, (0.0, math.inf, 0.0, 0.0, 0.0) if t > 0.5 else (0.0,) * 5


def test_the_controller_object_checks_what_the_path_returns():
    with pytest.raises(ParameterError) as exc:
        SMCController(_ShortPath()).step(0.0, (0.0,) * 7)
    assert str(exc.value) == (
        "reference _ShortPath: derivatives(0) must return two sequences "
        "of 5 numbers (the position and its derivatives up to order 4)"
    )
    ctrl = SMCController(_InfinitePath())
    ctrl.step(0.0, (0.0,) * 7)
    memory = ctrl.memory
    with pytest.raises(ParameterError) as exc:
        ctrl.step(0.75, (0.0,) * 7)
    assert str(exc.value) == (
        "trajectory _InfinitePath: not finite at t = 0.75 s (derivatives up to order 4 must be)"
    )
    assert ctrl.memory == memory  # a refused step changes nothing


def test_numpy_booleans_are_flags():
    r = simulate(make_trajectory("sine"), duration=0.01, feedforward=np.False_)
    assert r.config["controller"]["options"]["feedforward"] is False
