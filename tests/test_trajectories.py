"""Reference trajectories and the whitelist expression parser."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agvsmc import ParameterError
from agvsmc.paths.expressions import ExpressionError, parse_expression
from agvsmc.paths import TRAJECTORIES, Trajectory, make_trajectory, sample_reference

ALLOWED = (
    "(use numbers, t, pi, e, + - * / ** and sin, cos, tan, exp, log, sqrt, abs, "
    "tanh, sinh, cosh, atan, asin, acos)"
)


def hand(name, t):
    """Derivatives 0..4 written out by hand."""
    s, c = math.sin, math.cos
    if name == "line":
        return (t + 1, 1, 0, 0, 0), (t, 1, 0, 0, 0)
    if name == "sine":
        return (t, 1, 0, 0, 0), (s(t), c(t), -s(t), -c(t), s(t))
    if name == "function":
        h = 0.5 * t
        return (t, 1, 0, 0, 0), (
            s(h) + h + 1,
            0.5 * c(h) + 0.5,
            -0.25 * s(h),
            -0.125 * c(h),
            0.0625 * s(h),
        )
    if name == "circle":
        h = 0.5 * t
        return (
            (2 * s(h), c(h), -0.5 * s(h), -0.25 * c(h), 0.125 * s(h)),
            (2 - 2 * c(h), s(h), 0.5 * c(h), -0.25 * s(h), -0.125 * c(h)),
        )
    if name == "figure-eight":
        h = 0.5 * t
        return (
            (2 * s(h), c(h), -0.5 * s(h), -0.25 * c(h), 0.125 * s(h)),
            (s(t), c(t), -s(t), -c(t), s(t)),
        )
    raise AssertionError(name)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
@pytest.mark.parametrize("t", [0.0, 0.7, 13.3])
def test_builtin_derivatives_by_hand(name, t):
    xd, yd = make_trajectory(name).derivatives(t)
    hx, hy = hand(name, t)
    assert xd == pytest.approx(hx, abs=1e-14)
    assert yd == pytest.approx(hy, abs=1e-14)
    assert all(type(v) is float for v in xd + yd)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_vector_evaluation_matches_scalar(name):
    tr = make_trajectory(name)
    t = np.linspace(0.0, 20.0, 41)
    values = tr.evaluate(t)
    assert values.shape == (2, 5, 41)
    for k in (0, 17, 40):
        xd, yd = tr.derivatives(float(t[k]))
        np.testing.assert_allclose(values[0, :, k], xd, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(values[1, :, k], yd, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_the_written_builtins_are_what_sympy_derives_from_their_expressions(name):
    """The five are written out with their derivatives (no sympy at run time); derived
    again from their expression strings by sympy, they are the same numbers, bit for bit,
    in the controller's scalar form and the grid's vector form."""
    x, y, _ = TRAJECTORIES[name]
    derived = Trajectory.from_expressions(x, y, name="derived")
    written = make_trajectory(name)
    for t in np.linspace(-40.0, 400.0, 2201):
        assert written.derivatives(float(t)) == derived.derivatives(float(t)), t
    grid = np.linspace(-40.0, 400.0, 4403)
    assert np.array_equal(written.evaluate(grid), derived.evaluate(grid))
    assert written.describe() == {"name": name, "x": x, "y": y}


def test_user_expression_derivatives():
    tr = Trajectory.from_expressions("t**3 - 2*t", "exp(-t) * cos(2*t)")
    xd, yd = tr.derivatives(1.5)
    assert xd == pytest.approx((1.5**3 - 3, 3 * 1.5**2 - 2, 9.0, 6.0, 0.0), abs=1e-13)
    # y = Re exp((-1 + 2i) t): k-th derivative Re((-1 + 2i)^k exp((-1 + 2i) t))
    lam = complex(-1, 2)
    expected = tuple((lam**k * np.exp(lam * 1.5)).real for k in range(5))
    assert yd == pytest.approx(expected, rel=1e-13)


def test_undefined_reference_is_reported_with_time():
    tr = Trajectory.from_expressions("t", "sqrt(t - 1)")
    with pytest.raises(ParameterError) as exc:
        sample_reference(tr, np.linspace(0, 2, 5))
    assert str(exc.value) == (
        "trajectory custom: not finite at t = 0 s (derivatives up to order 4 must be)"
    )
    with pytest.raises(ParameterError) as exc:
        tr.derivatives(0.5)
    assert str(exc.value) == "trajectory custom: not defined at t = 0.5 s (math domain error)"


def test_unknown_trajectory():
    with pytest.raises(ParameterError) as exc:
        make_trajectory("spiral")
    assert str(exc.value) == (
        "unknown trajectory 'spiral'; choose from line, sine, function, "
        "circle, figure-eight, l-turn, lane-change, warehouse-loop, dock"
    )


@pytest.mark.parametrize(
    "text,message",
    [
        (
            "__import__('os').system('x')",
            f"--x: call of \"__import__('os').system\" at column 1 is not allowed {ALLOWED}",
        ),
        (
            "t.__class__",
            f"--x: attribute access 't.__class__' at column 1 is not allowed {ALLOWED}",
        ),
        ("[t]", f"--x: list '[t]' at column 1 is not allowed {ALLOWED}"),
        ("lambda: 1", f"--x: lambda 'lambda: 1' at column 1 is not allowed {ALLOWED}"),
        ("open", f"--x: name 'open' at column 1 is not allowed {ALLOWED}"),
        ("t + open(t)", f"--x: call of 'open' at column 5 is not allowed {ALLOWED}"),
        ("x" * 10_000, "--x: expression too long (10000 characters; the limit is 500)"),
        (
            "t^2",
            "--x: operator BitXor at column 1 in 't^2' is not allowed ('^' is not a power: use '**')",
        ),
        ("'t'", f"--x: constant \"'t'\" at column 1 is not allowed {ALLOWED}"),
        ("t +", "--x: syntax error at the end: invalid syntax"),
        ("t ** * 2", "--x: syntax error at column 6: invalid syntax"),
        ("", "--x: empty expression"),
        ("1/0", "--x: '1/0' is not finite in double precision"),
        ("9**9**9", "--x: '9**9**9' is not finite in double precision"),
        ("sin(t, t)", f"--x: call 'sin(t, t)' at column 1 is not allowed {ALLOWED}"),
        ("t\nimport os", "--x: expression must be on one line"),
    ],
)
def test_parser_rejects(text, message):
    with pytest.raises(ExpressionError) as exc:
        parse_expression(text, name="--x")
    assert str(exc.value) == message
    assert isinstance(exc.value, ValueError)


def test_parser_accepts_the_grammar():
    e = parse_expression(" -t**2 + 3*sin(pi*t)/2 - e**(0.5*t) + abs(t - 1) ")
    import sympy as sp

    t = sp.Symbol("t", real=True)
    assert float(e.subs(t, 0.3)) == pytest.approx(
        -0.09 + 1.5 * math.sin(math.pi * 0.3) - math.exp(0.15) + 0.7, rel=1e-14
    )


def test_parser_never_evaluates(monkeypatch):
    import builtins

    def boom(*args, **kwargs):
        raise AssertionError("eval/exec called")

    monkeypatch.setattr(builtins, "eval", boom)
    monkeypatch.setattr(builtins, "exec", boom)
    with pytest.raises(ExpressionError):
        parse_expression("__import__('os').system('echo hi')", name="--y")
    assert str(parse_expression("sin(0.5*t) + 0.5*t + 1")) == "0.5*t + sin(0.5*t) + 1"
