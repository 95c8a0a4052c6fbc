"""Accuracy of reaching times over wide parameter ranges, against high-precision references.

References are written from the paper's formulas in mpmath (30 digits): the
hypergeometric closed form of the double power integral, exact closed forms for the
classic laws, and tanh-sinh quadrature in ``y = (1-beta) ln|s|`` for the improved law.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from agvsmc.laws import (
    DoublePowerLaw,
    ExponentialLaw,
    ImprovedLaw,
    PowerLaw,
    QuickPowerLaw,
)

mp = mpmath.mp


def _mpf(x):
    return mpmath.mpf(x)


def ref_time(law, a_hi, a_lo=0.0):
    """integral_{a_lo}^{a_hi} da / |R(a)| in 30 digits."""
    with mpmath.workdps(30):
        p = {k: _mpf(v) for k, v in law.as_dict().items()}
        a_hi, a_lo = _mpf(a_hi), _mpf(a_lo)
        if law.name == "power":
            q = 1 - p["beta"]
            return float((a_hi**q - a_lo**q) / (p["k"] * q))
        if law.name == "quick-power":
            q = 1 - p["beta"]
            return float(
                mpmath.log((p["k1"] + p["k2"] * a_hi**q) / (p["k1"] + p["k2"] * a_lo**q))
                / (p["k2"] * q)
            )
        if law.name == "exponential":
            return float(
                mpmath.log((p["epsilon"] + p["k"] * a_hi) / (p["epsilon"] + p["k"] * a_lo)) / p["k"]
            )
        if law.name == "double-power":
            # integral_0^A = W 2F1(1, 1/m; 1 + 1/m; -(k1/k2) W^m) / ((1-beta) k2), W = A^(1-beta)
            q = 1 - p["beta"]
            m = (p["alpha"] - p["beta"]) / q

            def from_zero(a):
                if a == 0:
                    return _mpf(0)
                w = a**q
                return (
                    w
                    * mpmath.hyp2f1(1, 1 / m, 1 + 1 / m, -(p["k1"] / p["k2"]) * w**m)
                    / (q * p["k2"])
                )

            return float(from_zero(a_hi) - from_zero(a_lo))
        if law.name == "improved":
            return float(_improved_ref(p, a_hi, a_lo))
    raise AssertionError(law.name)


def _improved_ref(p, a_hi, a_lo):
    q = 1 - p["beta"]

    def f(a):  # Eq 36 as printed, |ds/dt| at |s| = a
        x1, x2 = p["c1"] * (a - 1), p["c2"] * (a - 1)
        return (
            2 * p["k1"] / (1 + mpmath.exp(-x1)) * a ** p["alpha"]
            + 2 * p["k2"] * mpmath.exp(-x2) / (1 + mpmath.exp(-x2)) * a ** p["beta"]
        )

    def integrand(y):  # da / f(a) with a = exp(y / q)
        a = mpmath.exp(y / q)
        return a / (q * f(a))

    y_hi = q * mpmath.log(a_hi)
    y_lo = q * mpmath.log(a_lo) if a_lo > 0 else -mpmath.inf
    # fine grid where the integrand has structure: the sigmoids near |s| = 1 and the
    # crossover of the two power terms
    marks = {_mpf(0)}
    for c in (p["c1"], p["c2"]):
        for k in (1, 4, 16, 64):
            marks.add(q * mpmath.log1p(k / c))
            if k / c < 1:
                marks.add(q * mpmath.log1p(-k / c))
    center = (mpmath.log(p["k2"]) - mpmath.log(p["k1"])) / (p["alpha"] - p["beta"])
    for k in (-16, -4, -1, 0, 1, 4, 16):
        marks.add(q * (center + k / (p["alpha"] - p["beta"])))
    pts = sorted(x for x in marks if y_lo < x < y_hi)
    if y_lo == -mpmath.inf:
        start = min([y_hi, *pts]) - 1
        return mpmath.quad(integrand, [-mpmath.inf, start]) + mpmath.quad(
            integrand, [start, *pts, y_hi]
        )
    return mpmath.quad(integrand, [y_lo, *pts, y_hi])


gain = st.floats(1e-3, 1e3)
alpha = st.floats(1.0001, 10.0)
beta = st.one_of(st.floats(0.001, 0.999), st.floats(0.999, 0.99999))
steep = st.floats(0.01, 1e5)
s0s = st.floats(1e-6, 1e12)

numeric_laws = st.one_of(
    st.builds(DoublePowerLaw, k1=gain, k2=gain, alpha=alpha, beta=beta),
    st.builds(ImprovedLaw, k1=gain, k2=gain, alpha=alpha, beta=beta, c1=steep, c2=steep),
)
closed_laws = st.one_of(
    st.builds(ExponentialLaw, epsilon=gain, k=gain),
    st.builds(PowerLaw, k=gain, beta=beta),
    st.builds(QuickPowerLaw, k1=gain, k2=gain, beta=beta),
)


@settings(max_examples=60, deadline=None)
@given(law=numeric_laws, s0=s0s)
def test_quadrature_reaching_time_over_wide_parameters(law, s0):
    assert law.reaching_time(s0) == pytest.approx(ref_time(law, s0), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    law=st.one_of(numeric_laws, closed_laws),
    s0=s0s,
    frac=st.one_of(st.floats(1e-9, 1.0), st.floats(1 - 1e-6, 1 - 1e-12)),
)
def test_time_to_over_wide_parameters(law, s0, frac):
    level = frac * s0
    assume_positive = ref_time(law, s0, level)
    assert law.time_to(s0, level) == pytest.approx(assume_positive, rel=1e-9)


@pytest.mark.parametrize(
    "law,s0",
    [
        (DoublePowerLaw(alpha=1.001, beta=0.999), 1.0),  # alpha - beta small
        (DoublePowerLaw(beta=0.999999), 10.0),  # beta near 1
        (DoublePowerLaw(k1=21101.7, k2=5.75e-5, alpha=1.0000305, beta=0.99998), 7.12e5),
        (DoublePowerLaw(k1=3.47e7, k2=12.8, alpha=3.35, beta=0.99986), 2.04e8),  # sharp crossover
        (ImprovedLaw(c1=1e4, c2=1e4), 10.0),  # steep coefficients
        (ImprovedLaw(c1=3000.0, c2=3000.0), 10.0),
        (ImprovedLaw(alpha=30.0), 1e12),
    ],
)
def test_hard_cases(law, s0):
    assert law.reaching_time(s0) == pytest.approx(ref_time(law, s0), rel=1e-9)


@pytest.mark.parametrize(
    "law,s0,level",
    [
        (PowerLaw(beta=1 - 1e-9), 10.0, 5.0),
        (QuickPowerLaw(), 10.0, 10.0 * (1 - 1e-10)),
        (ImprovedLaw(), 1e12, 1e12 * (1 - 1e-10)),
        (ExponentialLaw(k=1e300), 1e12, 0.0),
    ],
)
def test_no_cancellation(law, s0, level):
    assert law.time_to(s0, level) == pytest.approx(ref_time(law, s0, level), rel=1e-9)


@pytest.mark.parametrize(
    "law",
    [
        PowerLaw(beta=0.99999999),
        QuickPowerLaw(beta=0.9999999),
        DoublePowerLaw(beta=0.999),
        DoublePowerLaw(alpha=3.0),
        ImprovedLaw(beta=0.9999, c1=500.0),
    ],
    ids=repr,
)
def test_solve_at_exact_times(law):
    """s(t) at the exact times of given levels is that level, to 1e-8 absolute."""
    s0 = 1e3
    levels = np.array([900.0, 100.0, 1.0, 1e-3, 1e-6])
    times = np.array([ref_time(law, s0, lv) for lv in levels])
    tr = law.solve(s0, times)
    # the grid itself carries rounding: |ds/dt| * ulp(t) bounds what any method can do
    floor = np.abs(law.rate(levels)) * np.spacing(times) * 4
    assert np.all(np.abs(tr.s - levels) <= 1e-8 + floor)


def test_rate_has_no_nan_for_extreme_valid_gains():
    law = ImprovedLaw(k1=1e300, c1=1e6)
    assert math.isfinite(law.rate(0.5))
