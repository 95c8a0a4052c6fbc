"""Frames (Eq 1-2), the vehicle model (Eq 3-4, 29-33) and its exact ZOH propagation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import ode, solve_ivp

from agvsmc.plant.frames import vehicle_to_world, world_to_vehicle, wrap_angle, wrap_angle_scalar
from agvsmc.sim import simulate
from agvsmc.paths import make_trajectory
from agvsmc.plant import DiscretePlant, VehicleParams, linear_model, state_derivative


# --- frames -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "a,expected",
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (2 * math.pi + 0.1, 0.1),
        (-2.5 * math.pi, -0.5 * math.pi),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_angle(a, expected):
    assert wrap_angle_scalar(a) == pytest.approx(expected, abs=1e-15)
    assert wrap_angle(a) == wrap_angle_scalar(a)


def test_wrap_angle_array_matches_scalar_and_range():
    a = np.random.default_rng(1).uniform(-50, 50, 10_000)
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert np.array_equal(w, [wrap_angle_scalar(x) for x in a])


def test_frames_known_point_and_identity():
    # vehicle at (1, 2) facing +Y: the world point (1, 3) is 1 m straight ahead
    x, y = world_to_vehicle(1.0, 3.0, 1.0, 2.0, math.pi / 2)
    assert (x, y) == pytest.approx((1.0, 0.0), abs=1e-15)
    rng = np.random.default_rng(2)
    X, Y, xc, yc = rng.normal(size=(4, 3, 5))
    th = rng.uniform(-10, 10, size=(3, 5))
    xv, yv = world_to_vehicle(X, Y, xc, yc, th)
    assert xv.shape == (3, 5)
    X2, Y2 = vehicle_to_world(xv, yv, xc, yc, th)
    np.testing.assert_allclose(X2, X, atol=1e-14)
    np.testing.assert_allclose(Y2, Y, atol=1e-14)


# --- model --------------------------------------------------------------------------


def test_derived_inertia_terms():
    p = VehicleParams()
    assert p.S_v == pytest.approx(2 * 0.005 / 0.1 + 2 * 1 * 0.1 + 0.1 * 20, rel=1e-15)  # 2.3
    assert p.S_theta == pytest.approx(
        0.005 * 0.8 / 0.1 + 0.1 * 1 * 0.8 + 2 * 0.1 * 6.4 / 0.8, rel=1e-15
    )  # 1.72
    assert p.electrical_time_constant == pytest.approx(1e-3)


def test_linear_model_matrices():
    p = VehicleParams()
    A, B = linear_model(p)
    assert A.shape == (5, 5) and B.shape == (5, 2)
    assert A[1, 0] == pytest.approx(-2 * 0.5 / (0.1 * 0.002 * 2.3))
    assert A[4, 3] == pytest.approx(-0.5 * 0.8 / (0.1 * 0.002 * 1.72))
    assert A[1, 1] == A[4, 4] == -1000.0
    assert B[1, 0] == B[1, 1] == pytest.approx(1 / (0.002 * 2.3))
    assert B[4, 1] == -B[4, 0] == pytest.approx(1 / (0.002 * 1.72))
    # open loop: the speed channel is stable, the heading a pure integrator
    eig = np.linalg.eigvals(A)
    assert np.sum(np.isclose(eig, 0.0, atol=1e-9)) == 1
    assert np.all(eig.real[~np.isclose(eig, 0.0, atol=1e-9)] < 0)


def _hold(p, u_left, u_right, seconds=40.0, dt=0.01):
    # slowest modes: -2.2 1/s (speed), -1.16 1/s (turn rate); 40 s leaves e^-46
    plant = DiscretePlant.from_params(p, dt)
    state = (0.0,) * 7
    for _ in range(int(round(seconds / dt))):
        state = plant.step(state, u_left, u_right)
    return state


def test_equal_voltages_drive_straight_at_u_r_over_k_e():
    p = VehicleParams()
    X, Y, th, v, dv, w, dw = _hold(p, 3.0, 3.0)
    assert v == pytest.approx(3.0 * p.r / p.k_e, rel=1e-9)
    assert (w, dv, dw, th, Y) == pytest.approx((0.0,) * 5, abs=1e-12)
    assert X > 0


def test_opposite_voltages_turn_on_the_spot():
    p = VehicleParams()
    X, Y, th, v, dv, w, dw = _hold(p, -2.0, 2.0)
    assert w == pytest.approx(2 * 2.0 * p.r / (p.k_e * p.l), rel=1e-9)
    assert (v, X, Y, dv) == pytest.approx((0.0,) * 4, abs=1e-12)


def test_state_derivative_matches_model():
    p = VehicleParams()
    state = np.array([1.0, 2.0, 0.3, 0.8, 0.1, -0.2, 0.05])
    d = state_derivative(p, state, 4.0, 6.0)
    A, B = linear_model(p)
    lin = A @ state[[3, 4, 2, 5, 6]] + B @ [4.0, 6.0]
    np.testing.assert_allclose(
        d, [0.8 * math.cos(0.3), 0.8 * math.sin(0.3), -0.2, 0.1, lin[1], 0.05, lin[4]], rtol=1e-14
    )


def test_simulator_plant_against_tight_reference():
    """20 s closed-loop run at 1 kHz: its recorded voltages replayed through an independent
    integrator (Hairer's DOP853, Fortran, rtol 1e-8, restarted at each hold) give the same
    positions to 1e-9 m (measured: 9.3e-12 m, the same with rtol 1e-9, 1e-10 and 1e-11:
    DOP853 meets far less than the tolerance asked of it here; rtol 1e-10 costs 3 times longer)."""
    r = simulate(make_trajectory("sine"), rate_hz=1000.0, duration=20.0)
    p = VehicleParams()
    y = np.zeros(7)
    dt = 1e-3
    worst = 0.0
    solver = ode(lambda _t, s, ul, ur: state_derivative(p, s, ul, ur))
    solver.set_integrator("dop853", rtol=1e-8, atol=1e-10, nsteps=100_000)
    for k in range(len(r.t) - 1):
        solver.set_initial_value(y, 0.0).set_f_params(r.u_left[k], r.u_right[k])
        y = solver.integrate(dt)
        assert solver.successful()
        worst = max(worst, abs(y[0] - r.x[k + 1]), abs(y[1] - r.y[k + 1]))
    assert worst < 1e-9
    assert r.v[-1] == pytest.approx(y[3], abs=1e-11)


@pytest.mark.parametrize("rate", [10.0, 100.0, 1000.0, 100_000.0])
def test_discrete_plant_one_long_hold(rate):
    """Any hold interval, 10 Hz to 100 kHz, against one tight solve_ivp."""
    p = VehicleParams()
    dt = 1.0 / rate
    x0 = np.array([0.5, -0.2, 0.4, 0.7, 0.3, 0.9, -2.0])
    got = DiscretePlant.from_params(p, dt).step(tuple(x0), 7.0, -3.0)
    ref = solve_ivp(
        lambda _t, s: state_derivative(p, s, 7.0, -3.0),
        (0.0, dt),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-13,
    ).y[:, -1]
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-11)


def test_vehicle_parameters_validated():
    with pytest.raises(ValueError) as exc:
        VehicleParams(J_z=0.0)
    assert str(exc.value) == "vehicle: J_z must be in [1e-06, 1e+08], got 0"


@pytest.mark.parametrize("k_T,rate", [(2e-7, 1000.0), (2e-7, 10.0), (0.2, 1000.0)])
def test_discrete_plant_for_extreme_motor_time_constants(k_T, rate):
    """Graded sub-steps keep a stiff (or a slow) motor exact and cheap."""
    p = VehicleParams(k_T=k_T)
    dt = 1.0 / rate
    x0 = np.array([0.5, -0.2, 0.4, 0.7, 0.3, 0.9, -2.0])
    plant = DiscretePlant.from_params(p, dt)
    assert len(plant.nodes) < 400
    got = plant.step(tuple(x0), 7.0, -3.0)
    ref = solve_ivp(
        lambda _t, s: state_derivative(p, s, 7.0, -3.0),
        (0.0, dt),
        x0,
        method="Radau",
        rtol=1e-12,
        atol=1e-14,
    ).y[:, -1]
    np.testing.assert_allclose(got[:2], ref[:2], rtol=0, atol=1e-9)
    # the compiled-friendly expm (scaling and squaring) loses a little at stiffness 1e8
    rtol = 1e-9
    np.testing.assert_allclose(got[2:], ref[2:], rtol=rtol, atol=1e-9)


def test_a_small_turn_is_the_cosine_and_sine_of_the_libm():
    """The series within 0.01 rad agrees with math to an ulp of 1, and math beyond."""
    from agvsmc.plant.discrete import small_turn

    for d in np.concatenate([np.linspace(-0.0099999, 0.0099999, 201), [0.0, 1e-300]]):
        c, s = small_turn(float(d))
        assert abs(c - math.cos(d)) <= 2.3e-16 and abs(s - math.sin(d)) <= 1e-18 + 2.3e-16 * abs(d)
    for d in (0.01, -0.01, 0.3, -2.0, 7.0):
        assert small_turn(d) == (math.cos(d), math.sin(d))
