"""Reaching laws (Eq 34-44): reference values, independent solutions, properties, errors."""

from __future__ import annotations

import dataclasses
import math

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from agvsmc import ParameterError
from agvsmc.laws import timing
from agvsmc.report.sections import SECTIONS
from agvsmc.studies import run_experiment
from agvsmc.laws import (
    LAWS,
    ConstantLaw,
    DoublePowerLaw,
    ExponentialLaw,
    ImprovedLaw,
    PowerLaw,
    QuickPowerLaw,
    make_law,
)

PAPER = dict(k1=1.5, k2=1.2, alpha=1.02, beta=0.9, c1=1.2, c2=1.4)


# --- independent statements of the paper's formulas (mpmath, not our kernels) ----------


def _mp_magnitude(name, p, a):
    """|ds/dt| at |s| = a, written straight from Eq 34-36 and the classic forms."""
    a = mpmath.mpf(a)
    if name == "constant":
        return mpmath.mpf(p["k"])
    if name == "exponential":
        return p["epsilon"] + p["k"] * a
    if name == "power":
        return p["k"] * a ** p["beta"]
    if name == "quick-power":
        return p["k1"] * a ** p["beta"] + p["k2"] * a
    if name == "double-power":
        return p["k1"] * a ** p["alpha"] + p["k2"] * a ** p["beta"]
    if name == "improved":
        x1, x2 = p["c1"] * (a - 1), p["c2"] * (a - 1)
        return (
            2 * p["k1"] / (1 + mpmath.exp(-x1)) * a ** p["alpha"]
            + 2 * p["k2"] * mpmath.exp(-x2) / (1 + mpmath.exp(-x2)) * a ** p["beta"]
        )
    raise AssertionError(name)


def _mp_time(law, a_hi, a_lo=0.0):
    """integral_{a_lo}^{a_hi} da / |R(a)| with 30 digits (tanh-sinh).

    Below |s| = 1 the substitution a = v^20 (whatever the law) smooths the
    integrable a^-beta singularity at 0; above 1 the integral is taken in a directly.
    """
    p = law.as_dict()
    with mpmath.workdps(30):
        total = mpmath.mpf(0)
        if a_lo < 1.0:
            m = 20
            total += mpmath.quad(
                lambda v: m * v ** (m - 1) / _mp_magnitude(law.name, p, v**m),
                [
                    mpmath.mpf(a_lo) ** (mpmath.mpf(1) / m),
                    mpmath.mpf(min(a_hi, 1.0)) ** (mpmath.mpf(1) / m),
                ],
            )
        if a_hi > 1.0:
            total += mpmath.quad(
                lambda a: 1 / _mp_magnitude(law.name, p, a), [max(a_lo, 1.0), a_hi]
            )
        return float(total)


def _ivp_time_to(law, s0, level):
    """Time until |s| = level by integrating ds/dt = R(s) with an event (solve_ivp)."""

    def event(_t, y):
        return abs(y[0]) - level

    event.terminal = True
    sol = solve_ivp(
        lambda _t, y: [law.rate(y[0])],
        (0.0, 1e4),
        [s0],
        method="DOP853",
        events=event,
        rtol=1e-12,
        atol=1e-14,
    )
    assert sol.status == 1
    return float(sol.t_events[0][0])


ALL_DEFAULT = [cls() for cls in LAWS.values()]
IDS = list(LAWS)


# --- reference values -------------------------------------------------------------------


@pytest.mark.parametrize("law", ALL_DEFAULT, ids=IDS)
@pytest.mark.parametrize("s", [-1e12, -37.5, -1.0, -0.3, 1e-7, 0.5, 1.0, 2.0, 1e6, 1e12])
def test_rate_matches_paper_formula(law, s):
    expected = -math.copysign(1.0, s) * float(_mp_magnitude(law.name, law.as_dict(), abs(s)))
    assert law.rate(s) == pytest.approx(expected, rel=1e-13)


@pytest.mark.parametrize("law", ALL_DEFAULT, ids=IDS)
@pytest.mark.parametrize("s0", [1e-6, 0.3, 1.0, 10.0, 250.0])
def test_reaching_time_against_30_digit_quadrature(law, s0):
    assert law.reaching_time(s0) == pytest.approx(_mp_time(law, s0), rel=1e-9)
    assert law.reaching_time(-s0) == law.reaching_time(s0)


def test_improved_reaching_time_for_huge_s0():
    law = ImprovedLaw()
    assert law.reaching_time(1e12) == pytest.approx(_mp_time(law, 1e12), rel=1e-9)


@pytest.mark.parametrize(
    "cls", [ConstantLaw, ExponentialLaw, PowerLaw, QuickPowerLaw], ids=lambda c: c.name
)
@pytest.mark.parametrize("a_hi,a_lo", [(10.0, 0.0), (10.0, 0.1), (0.7, 0.2), (3e4, 2.0)])
def test_closed_forms_against_quadrature(cls, a_hi, a_lo):
    law = cls()
    assert law._travel_time(a_hi, a_lo) == pytest.approx(
        timing.quadrature_time(law, a_hi, a_lo), rel=1e-11
    )


def test_closed_forms_by_hand():
    k1, k2, beta = 1.5, 1.2, 0.9
    expected = math.log((k1 + k2 * 10 ** (1 - beta)) / k1) / (k2 * (1 - beta))
    assert QuickPowerLaw().reaching_time(10.0) == pytest.approx(expected, rel=1e-14)
    assert ConstantLaw(k=2.0).reaching_time(-7.0) == 3.5
    assert ExponentialLaw(epsilon=1.0, k=2.0).time_to(4.0, 1.0) == pytest.approx(
        math.log(9.0 / 3.0) / 2.0, rel=1e-14
    )
    assert PowerLaw(k=2.0, beta=0.5).reaching_time(9.0) == pytest.approx(3.0, rel=1e-14)


@pytest.mark.parametrize("law", ALL_DEFAULT, ids=IDS)
@pytest.mark.parametrize("s0,frac", [(10.0, 0.01), (-10.0, 0.3), (0.8, 0.05), (300.0, 0.5)])
def test_time_to_against_solve_ivp_event(law, s0, frac):
    level = frac * abs(s0)
    assert law.time_to(s0, level) == pytest.approx(_ivp_time_to(law, s0, level), rel=1e-8)


def test_time_to_endpoints():
    law = ImprovedLaw()
    assert law.time_to(10.0, 10.0) == 0.0
    assert law.time_to(-10.0, 0.0) == law.reaching_time(10.0)


def test_bounds_by_hand():
    p = PAPER
    eq44_far = (1 - 10 ** (1 - p["alpha"])) / (p["k1"] * (p["alpha"] - 1))
    near = 1 / (p["k2"] * (1 - p["beta"]))
    assert ImprovedLaw().reaching_time_bound(10.0) == pytest.approx(eq44_far + near, rel=1e-14)
    assert ImprovedLaw().reaching_time_bound(-0.5) == pytest.approx(near, rel=1e-14)
    assert DoublePowerLaw().reaching_time_bound(0.1) == pytest.approx(
        1 / (p["k1"] * (p["alpha"] - 1)) + near, rel=1e-14
    )
    for law in (ConstantLaw(), ExponentialLaw(), PowerLaw(), QuickPowerLaw()):
        assert law.reaching_time_bound(3.0) == law.reaching_time(3.0)


def test_batch_inputs_keep_shape():
    law = ImprovedLaw()
    s = np.array([[-2.0, 0.0, 0.5], [1e12, -1e12, 3.0]])
    r = law.rate(s)
    assert r.shape == (2, 3) and r.dtype == float
    assert r[0, 1] == 0.0 and r[1, 0] == law.rate(1e12)
    times = law.reaching_time(s)
    assert times.shape == (2, 3) and times[0, 0] == law.reaching_time(2.0)
    assert isinstance(law.rate(0.5), float)
    assert law.reaching_time_bound([0.5, 10.0]).tolist() == [
        law.reaching_time_bound(0.5),
        law.reaching_time_bound(10.0),
    ]


# --- solve ------------------------------------------------------------------------------


@pytest.mark.parametrize("law", ALL_DEFAULT, ids=IDS)
@pytest.mark.parametrize("s0", [10.0, -3.0, 0.4])
def test_solve_against_solve_ivp(law, s0):
    big_t = law.reaching_time(s0)
    t = np.linspace(0.0, 1.3 * big_t, 400)
    tr = law.solve(s0, t)
    before = t < 0.98 * big_t  # solve_ivp in s is unreliable right at the non-Lipschitz point
    ref = solve_ivp(
        lambda _t, y: [law.rate(y[0])],
        (0.0, t[before][-1]),
        [s0],
        method="DOP853",
        t_eval=t[before],
        rtol=1e-13,
        atol=1e-15,
    )
    np.testing.assert_allclose(tr.s[before], ref.y[0], rtol=0, atol=1e-8)
    assert np.all(tr.s[t >= big_t] == 0.0) and np.all(tr.ds_dt[t >= big_t] == 0.0)
    assert np.all(np.sign(tr.s[t < big_t]) == np.sign(s0))
    assert np.all(np.diff(np.abs(tr.s)) <= 0.0)
    np.testing.assert_array_equal(tr.ds_dt, law.rate(tr.s))
    assert tr.reaching_time == big_t


@pytest.mark.parametrize(
    "cls", [ConstantLaw, ExponentialLaw, PowerLaw, QuickPowerLaw], ids=lambda c: c.name
)
def test_closed_form_inverse_against_generic_ode(cls):
    law = cls()
    t = np.linspace(0.0, 0.999 * law.reaching_time(10.0), 300)
    np.testing.assert_allclose(
        law._magnitude_at(10.0, t), timing.ode_magnitude(law, 10.0, t), rtol=0, atol=1e-10
    )


@pytest.mark.parametrize("law", [DoublePowerLaw(), ImprovedLaw()], ids=lambda x: x.name)
def test_solve_passes_through_time_to_levels(law):
    levels = [5.0, 1.0, 0.1, 1e-3]
    times = [law.time_to(10.0, lv) for lv in levels]
    tr = law.solve(10.0, times)
    np.testing.assert_allclose(tr.s, levels, rtol=1e-9, atol=1e-12)


def test_solve_is_odd_and_handles_zero():
    law = ImprovedLaw()
    t = np.linspace(0, 8, 50)
    np.testing.assert_array_equal(law.solve(-4.0, t).s, -law.solve(4.0, t).s)
    zero = law.solve(0.0, t)
    assert zero.reaching_time == 0.0 and not np.any(zero.s) and not np.any(zero.ds_dt)


def test_solve_result_frame():
    tr = QuickPowerLaw().solve(2.0, np.linspace(0, 1, 11))
    df = tr.to_frame()
    assert list(df.columns) == ["t", "s", "ds_dt"] and len(df) == 11
    assert df["s"].iloc[0] == 2.0


@pytest.mark.parametrize(
    "t,msg",
    [
        ([], "t must be a non-empty 1-D array, got shape (0,)"),
        ([-1.0, 0.0], "t must start at >= 0, got t[0]=-1"),
        ([0.0, 1.0, 1.0], "t must be strictly increasing"),
        ([0.0, float("nan")], "t must be finite"),
    ],
)
def test_solve_rejects_bad_grids(t, msg):
    with pytest.raises(ParameterError, match=None) as exc:
        ImprovedLaw().solve(1.0, t)
    assert str(exc.value).startswith(msg)


# --- properties over random valid parameters --------------------------------------------

gain = st.floats(0.05, 50.0)
alpha = st.floats(1.001, 3.0)
beta = st.floats(0.05, 0.95)
steep = st.floats(0.01, 20.0)

law_strategy = st.one_of(
    st.builds(ConstantLaw, k=gain),
    st.builds(ExponentialLaw, epsilon=gain, k=gain),
    st.builds(PowerLaw, k=gain, beta=beta),
    st.builds(QuickPowerLaw, k1=gain, k2=gain, beta=beta),
    st.builds(DoublePowerLaw, k1=gain, k2=gain, alpha=alpha, beta=beta),
    st.builds(ImprovedLaw, k1=gain, k2=gain, alpha=alpha, beta=beta, c1=steep, c2=steep),
)
magnitude = st.floats(1e-60, 1e12)


@settings(max_examples=200, deadline=None)
@given(law=law_strategy, a=magnitude)
def test_property_sign_and_oddness(law, a):
    r = law.rate(a)
    assert math.isfinite(r) and r < 0.0
    assert law.rate(-a) == -r
    assert law.rate(0.0) == 0.0


@settings(max_examples=60, deadline=None)
@given(
    law=law_strategy,
    s0=st.floats(1e-3, 1e4),
    fracs=st.lists(st.floats(0, 1), min_size=2, max_size=4),
)
def test_property_bound_and_monotone_time_to(law, s0, fracs):
    exact = law.reaching_time(s0)
    assert law.reaching_time_bound(s0) >= exact * (1 - 1e-9)
    levels = sorted(f * s0 for f in fracs)
    times = [law.time_to(s0, lv) for lv in levels]
    assert all(t1 >= t2 for t1, t2 in zip(times, times[1:]))
    assert times[0] <= exact * (1 + 1e-9)


# --- invalid input ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "cls,kwargs,msg",
    [
        (ImprovedLaw, {"alpha": 1.0}, "improved: alpha must be in (1, 100], got 1"),
        (DoublePowerLaw, {"alpha": 0.5}, "double-power: alpha must be in (1, 100], got 0.5"),
        (DoublePowerLaw, {"alpha": 500.0}, "double-power: alpha must be in (1, 100], got 500"),
        (QuickPowerLaw, {"beta": 1.0}, "quick-power: beta must be in (0, 1), got 1"),
        (PowerLaw, {"beta": 0.0}, "power: beta must be in (0, 1), got 0"),
        (ImprovedLaw, {"k2": 0.0}, "improved: k2 must be in [1e-100, 1e+300], got 0"),
        (ImprovedLaw, {"k1": 1e-308}, "improved: k1 must be in [1e-100, 1e+300], got 1e-308"),
        (ImprovedLaw, {"c1": -1.0}, "improved: c1 must be in (0, 1e+06], got -1"),
        (ConstantLaw, {"k": float("inf")}, "constant: k must be finite, got inf"),
        (ExponentialLaw, {"epsilon": float("nan")}, "exponential: epsilon must be finite, got nan"),
        (ExponentialLaw, {"k": "2"}, "exponential: k must be a real number, got '2'"),
        (ImprovedLaw, {"k1": True}, "improved: k1 must be a real number, got True"),
    ],
)
def test_invalid_parameters(cls, kwargs, msg):
    with pytest.raises(ValueError) as exc:
        cls(**kwargs)
    assert str(exc.value) == msg
    assert isinstance(exc.value, ParameterError)


def test_make_law_errors_and_aliases():
    with pytest.raises(ParameterError) as exc:
        make_law("sliding")
    assert str(exc.value) == (
        "unknown reaching law 'sliding'; choose from constant, "
        "exponential, power, quick-power, double-power, improved"
    )
    with pytest.raises(ParameterError) as exc:
        make_law("improved", gamma=1.0)
    assert str(exc.value) == (
        "improved: unknown parameter 'gamma'; its parameters are k1, k2, alpha, beta, c1, c2"
    )
    assert make_law("Quick_Power", k1=2) == QuickPowerLaw(k1=2.0)


def test_law_objects_are_frozen_keyword_only_and_typed():
    law = ImprovedLaw(k1=3)
    assert law.k1 == 3.0 and type(law.k1) is float
    with pytest.raises(dataclasses.FrozenInstanceError):
        law.k1 = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        ImprovedLaw(1.5)  # type: ignore[misc]
    assert ImprovedLaw() == ImprovedLaw(**PAPER)


@pytest.mark.parametrize(
    "call,msg",
    [
        (lambda law: law.time_to(10.0, 11.0), "level must be in [0, |s0|] = [0, 10], got 11"),
        (lambda law: law.time_to(-10.0, -1.0), "level must be in [0, |s0|] = [0, 10], got -1"),
        (lambda law: law.reaching_time(float("nan")), "s0 must be finite, got nan"),
        (lambda law: law.rate([1.0, float("inf")]), "s must be finite, got [1.0, inf]"),
        (lambda law: law.rate("x"), "s must be real numbers, got 'x'"),
    ],
)
def test_invalid_arguments(call, msg):
    with pytest.raises(ParameterError) as exc:
        call(ImprovedLaw())
    assert str(exc.value) == msg


# --- the Fig 4 numbers that go into report.md --------------------------------------------


def test_fig4_metrics_are_the_verified_values():
    res = run_experiment("fig4", s0=10.0, band=0.01)
    section = SECTIONS["fig4"](res)
    for name, m in res.metrics["laws"].items():
        law = make_law(name)
        assert m["params"] == law.as_dict()
        assert m["reaching_time"] == pytest.approx(_mp_time(law, 10.0), rel=1e-9)
        assert m["time_to_level"] == pytest.approx(_ivp_time_to(law, 10.0, 0.1), rel=1e-8)
        assert m["bound"] >= m["reaching_time"]
        assert f"| {name} | {m['reaching_time']:.6g} |" in section.text
    assert set(section.figures) == {"fig4_reaching.png"}
