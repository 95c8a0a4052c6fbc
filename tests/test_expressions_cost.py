"""Cost limits of expression paths: hostile expressions are refused quickly, with a
one-line message naming the input and the limit; realistic ones are accepted, quickly,
with the right derivatives."""

from __future__ import annotations

import math
import pickle
import time

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agvsmc import ParameterError
from agvsmc.paths import TRAJECTORIES, Trajectory
from agvsmc.paths.expressions import (
    MAX_DERIVATIVE_SIZE,
    ExpressionError,
    derivatives,
    parse_expression,
)

#: Budget for preparing an accepted pair (parse, 4 derivatives each, lambdify, 1st value).
BUDGET = 2.0
#: Generous bound for a refusal on a shared machine: the point is that nothing hangs.
REFUSAL = 5.0


def prepare(x: str, y: str) -> float:
    """Seconds to prepare a pair and evaluate it once (ExpressionError propagates)."""
    start = time.perf_counter()
    tr = Trajectory.from_expressions(x, y)
    try:
        tr.derivatives(0.7)
    except ParameterError:  # not defined at that time: still prepared
        pass
    return time.perf_counter() - start


TOWER = "**".join(["(t+1)"] * 30)
PRODUCTS = "*".join(f"sin({i}*t+1)**(t+{i})" for i in range(1, 20))
NESTED_EXP = "exp(" * 20 + "t" + ")" * 20
EXP_DEPTH = (
    "exponentials nested too deeply ({} levels of exp or ** with t in the exponent; the limit is 3)"
)
TOO_COMPLEX = (
    "expression too complex to differentiate (with its derivatives up to order {} "
    "it would have about {} terms; the limit is 3000)"
)
HIGH = "power too high in {!r} (exponent {}; the limit is 100 unless base and exponent are numbers)"

HOSTILE = [
    # the four examples of the issue
    (TOWER, EXP_DEPTH.format(29)),
    ("9**9**9**9**9", "'9**9**9**9**9' is not finite in double precision"),
    (PRODUCTS, TOO_COMPLEX.format(1, 4419)),
    (NESTED_EXP, EXP_DEPTH.format(20)),
    # variants
    ("2**t**t**t**t", EXP_DEPTH.format(4)),
    (
        "sin(sin(sin(sin(sin(t)))))",
        "functions nested too deeply (5 levels of calls on t; the limit is 4)",
    ),
    ("*".join(f"(t+{i})" for i in range(1, 60)), TOO_COMPLEX.format(1, 10563)),
    ("(t+1)**(t+1)**(t+1)**(t+1)", TOO_COMPLEX.format(4, 12049)),
    # sympy's own abs/sinh of an argument it cannot prove real: 17 s before
    ("abs(sinh(log(t-1)*(t+2+t**2+t**3)**100))", TOO_COMPLEX.format(4, 6002)),
    # symbolic constants whose sign sympy evaluates numerically again and again: 22 s
    ("(9*(0.5-pi*t)*log(asin(pi))**abs(t*t))**3", "'asin(pi)' at column 19 is not a real number"),
    # exact big-integer arithmetic
    ("((3*t)**999999)**999999", HIGH.format("(3*t)**999999", 999999)),
    ("2**(t+999999)", HIGH.format("2**(t+999999)", 999999)),
    ("(t+1)**101", HIGH.format("(t+1)**101", 101)),
    (
        "(e**999999)**(999999*log(3*t))",
        "'(e**999999)**(999999*log(3*t))' is not finite in double precision",
    ),
    (
        "*".join(["999999"] * 58) + "*t",
        "'999999*999999*999999*999999*99'... (407 characters) is not finite in double precision",
    ),
    ("1e-300*1e-300*t", "'1e-300*1e-300*t' needs numbers beyond double precision"),
    ("+".join(["t*t*t*t*t*t*t*t*t"] * 25), "too many operations (224; the limit is 200)"),
]


@pytest.mark.parametrize("text,message", HOSTILE)
def test_hostile_expression_is_refused_quickly(text, message):
    assert len(text) <= 500
    start = time.perf_counter()
    with pytest.raises(ExpressionError) as exc:
        Trajectory.from_expressions(text, "t")
    elapsed = time.perf_counter() - start
    assert str(exc.value) == f"--x: {message}"
    assert "\n" not in str(exc.value)
    assert isinstance(exc.value, ParameterError)
    assert elapsed < REFUSAL


@pytest.mark.parametrize("text,message", HOSTILE[:4])
def test_hostile_expression_names_y(text, message):
    start = time.perf_counter()
    with pytest.raises(ExpressionError) as exc:
        Trajectory.from_expressions("t", text)
    assert str(exc.value) == f"--y: {message}"
    assert time.perf_counter() - start < REFUSAL


def test_derivative_size_is_checked_before_the_expensive_step():
    # the 2nd derivative of the 19 products has about 50 000 terms and took 6 s
    e = parse_expression(PRODUCTS, name="--x")
    start = time.perf_counter()
    with pytest.raises(ExpressionError):
        derivatives(e, 4, name="--x")
    assert time.perf_counter() - start < 1.0


T = sp.Symbol("t", real=True)

#: Realistic paths, each with the same function written with sympy's own functions
#: (the reference: differentiated by sympy as it comes).
REALISTIC = [
    ("sin(0.5*t) + 0.5*t + 1", lambda t: sp.sin(t / 2) + t / 2 + 1),
    ("2*sin(0.5*t)", lambda t: 2 * sp.sin(t / 2)),
    ("(t+10-abs(t-10))/2", lambda t: (t + 10 - sp.Abs(t - 10)) / 2),
    ("t**3 - 3*t", lambda t: t**3 - 3 * t),
    ("exp(-t)*cos(2*t)", lambda t: sp.exp(-t) * sp.cos(2 * t)),
    ("sqrt(1+t**2)", lambda t: sp.sqrt(1 + t**2)),
    ("tanh(t-5)*3", lambda t: 3 * sp.tanh(t - 5)),
    (
        " + ".join(f"{k + 1}*t**{k}" for k in range(11)),
        lambda t: sum((k + 1) * t**k for k in range(11)),
    ),
    ("t**10 - 0.5*t**7 + 0.25*t**3 - 2", lambda t: t**10 - t**7 / 2 + t**3 / 4 - 2),
    (
        " + ".join(f"{k / 10}*sin({k}.5*t + {k / 10})" for k in range(1, 11)),
        lambda t: sum(
            sp.Rational(k, 10) * sp.sin((k + sp.Rational(1, 2)) * t + sp.Rational(k, 10))
            for k in range(1, 11)
        ),
    ),
    ("10/(1 + exp(-(t-5)))", lambda t: 10 / (1 + sp.exp(5 - t))),
    ("log(1+t)*cos(t)", lambda t: sp.log(1 + t) * sp.cos(t)),
    (
        "atan(t-5)*4 + asin(0.5*sin(t)) - acos(0.5*cos(t))",
        lambda t: 4 * sp.atan(t - 5) + sp.asin(sp.sin(t) / 2) - sp.acos(sp.cos(t) / 2),
    ),
    (
        "sinh(0.1*t)*cosh(0.1*t) + tan(0.1*t)",
        lambda t: sp.sinh(t / 10) * sp.cosh(t / 10) + sp.tan(t / 10),
    ),
    (
        "2*pi*t/20 + sqrt(2)*sin(t) + e**(0.1*t)",
        lambda t: sp.pi * t / 10 + sp.sqrt(2) * sp.sin(t) + sp.exp(t / 10),
    ),
    ("(t-1)*(t-2)*(t-3)*(t-4)", lambda t: (t - 1) * (t - 2) * (t - 3) * (t - 4)),
    ("exp(exp(-t))", lambda t: sp.exp(sp.exp(-t))),
    ("t**t", lambda t: t**t),
    ("sin(t + sin(t))", lambda t: sp.sin(t + sp.sin(t))),
    ("(log(2) + log(3) - log(6))*t + 1", lambda t: 1 + 0 * t),
]


@pytest.mark.parametrize("text,reference", REALISTIC)
def test_realistic_expression_is_accepted_with_right_derivatives(text, reference):
    assert prepare(text, text) < BUDGET
    tr = Trajectory.from_expressions(text, "t")
    f = reference(T)
    for t0 in (0.7, 3.3):
        xd, yd = tr.derivatives(t0)
        expected = [float(sp.diff(f, T, k).subs(T, sp.Rational(t0)).evalf(30)) for k in range(5)]
        assert xd == pytest.approx(expected, rel=1e-12, abs=1e-12)
        assert yd == (t0, 1.0, 0.0, 0.0, 0.0)


def test_realistic_derivatives_by_hand():
    # x = sqrt(1 + t^2): x' = t/x, x'' = 1/x^3, x''' = -3t/x^5, x'''' = (12t^2 - 3)/x^7
    # y = 3 tanh(t - 5): y' = 3(1 - u^2), y'' = -6u(1 - u^2), ...
    tr = Trajectory.from_expressions("sqrt(1+t**2)", "tanh(t-5)*3")
    t = 1.3
    xd, yd = tr.derivatives(t)
    r = math.sqrt(1 + t * t)
    assert xd == pytest.approx(
        (r, t / r, r**-3, -3 * t * r**-5, (12 * t * t - 3) * r**-7), rel=1e-13
    )
    u = math.tanh(t - 5)
    s = 1 - u * u
    assert yd == pytest.approx(
        (
            3 * u,
            3 * s,
            -6 * u * s,
            3 * (-2 * s * s + 4 * u * u * s),
            3 * (16 * u * s * s - 8 * u**3 * s),
        ),
        rel=1e-12,
    )
    # the kink of abs: derivative of (t + 10 - |t - 10|)/2 is 1 before, 0 after
    ramp = Trajectory.from_expressions("(t+10-abs(t-10))/2", "t")
    assert ramp.derivatives(5.0)[0][:3] == (5.0, 1.0, 0.0)
    assert ramp.derivatives(15.0)[0][:3] == (10.0, 0.0, 0.0)
    assert ramp.derivatives(10.0)[0][:2] == (10.0, 0.5)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_builtins_are_accepted_quickly(name):
    x, y, _ = TRAJECTORIES[name]
    assert prepare(x, y) < BUDGET


def test_constants_are_numbers_and_exact_enough():
    # sqrt(2), 2*pi: numbers of 20 digits, compiled to the nearest double
    tr = Trajectory.from_expressions("sqrt(2)*t", "2*pi*t")
    xd, yd = tr.derivatives(1.0)
    assert xd[1] == math.sqrt(2) and yd[1] == 2 * math.pi
    assert str(parse_expression("sin(0.5*t) + 0.5*t + 1")) == "0.5*t + sin(0.5*t) + 1"
    assert str(parse_expression("t/3 + pi*t")) == "t/3 + pi*t"


def test_complex_values_are_reported_as_undefined():
    # math gives a complex number for a negative base and a fractional exponent
    tr = Trajectory.from_expressions("t", "(t-5)**0.5")
    with pytest.raises(ParameterError) as exc:
        tr.derivatives(1.0)
    assert str(exc.value) == "trajectory custom: not defined at t = 1 s (not a real number)"
    with pytest.raises(ExpressionError) as exc:
        Trajectory.from_expressions("(-8)**(1/3)*t", "t")
    assert str(exc.value) == "--x: '(-8)**(1/3)' at column 1 is not a real number"


def test_parsed_expressions_pickle():
    e = parse_expression("abs(sin(t)) + exp(-t)*sqrt(1 + t**2)")
    assert pickle.loads(pickle.dumps(e)) == e
    tr = pickle.loads(pickle.dumps(Trajectory.from_expressions("t", "sin(t)")))
    assert tr.derivatives(0.0)[1][:2] == (0.0, 1.0)


# -- property: whatever is accepted is prepared within the budget --------------------

LEAVES = st.sampled_from(
    ["t", "t", "t", "1", "2", "0.5", "3", "10", "pi", "e", "(t+1)", "999999", "1e300"]
)
FUNCS = st.sampled_from(
    [
        "sin",
        "cos",
        "tan",
        "exp",
        "log",
        "sqrt",
        "abs",
        "tanh",
        "sinh",
        "cosh",
        "atan",
        "asin",
        "acos",
    ]
)
OPS = st.sampled_from(["+", "-", "*", "/", "**"])


def _extend(inner):
    call = st.tuples(FUNCS, inner).map(lambda a: f"{a[0]}({a[1]})")
    binop = st.tuples(inner, OPS, inner).map(lambda a: f"({a[0]}){a[1]}({a[2]})")
    return call | binop


EXPRESSIONS = st.recursive(LEAVES, _extend, max_leaves=12).filter(lambda s: len(s) <= 500)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=EXPRESSIONS, y=EXPRESSIONS)
def test_anything_accepted_is_prepared_within_budget(x, y):
    start = time.perf_counter()
    try:
        elapsed = prepare(x, y)
    except ExpressionError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(("--x: ", "--y: "))
        assert time.perf_counter() - start < REFUSAL
        return
    assert elapsed < BUDGET


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=EXPRESSIONS)
def test_accepted_derivatives_stay_within_the_size_limit(x):
    try:
        e = parse_expression(x, name="--x")
        ds = derivatives(e, 4, name="--x")
    except ExpressionError:
        return
    assert len(ds) == 5
    assert sum(sum(1 for _ in sp.preorder_traversal(d)) for d in ds) <= MAX_DERIVATIVE_SIZE
