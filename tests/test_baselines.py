"""The baseline controllers (Kanayama, pure pursuit, LQR, conventional SMC): their
equations against closed forms and independent computations, the gain rule, the drive
loops' anti-windup, the floor of the issue (a textbook Kanayama + PI written here
independently) and the batch engine against the clear Python loop."""

from __future__ import annotations

import dataclasses

import math

import numpy as np
import pytest

from agvsmc import (
    ConstantLaw,
    Gains,
    ParameterError,
    RunConfig,
    VehicleParams,
    make_law,
    make_trajectory,
    run_montecarlo,
    simulate,
)
from agvsmc.control import CONTROLLERS, make_controller
from agvsmc.control.baseline import (
    BaselineTuning,
    DriveMemory,
    drive_design,
    drive_feedforward,
    drive_step,
    pi_gains,
    reference_motion,
    tracking_errors,
)
from agvsmc.control.inner_loop import wheel_voltages
from agvsmc.control.lqr import error_model, lqr_gains, lqr_weights
from agvsmc.control.pure_pursuit import arc_point
from agvsmc.paths.base import NO_HEADING, reference_at, sample_reference
from agvsmc.plant.discrete import DiscretePlant, plant_step
from agvsmc.plant.frames import wrap_angle_scalar
from agvsmc.plant.vehicle import State
from agvsmc.sim.config import Disturbance, Uncertainty

P = VehicleParams()
CIRCLE = make_trajectory("circle")  # radius 2 m at 1 m/s: omega = 0.5 rad/s
SINE = make_trajectory("sine")
BASELINES = ("kanayama", "pure-pursuit", "lqr")


# ---------------------------------------------------------------- the reference's motion


def test_reference_motion_on_the_circle_is_the_closed_form():
    for t in (0.0, 1.3, 7.0):
        xd, yd, hd = reference_at(CIRCLE, t)
        m = reference_motion(xd, yd, hd, 0.0)
        assert m.v == pytest.approx(1.0, abs=1e-14) and m.omega == pytest.approx(0.5, abs=1e-14)
        assert wrap_angle_scalar(m.theta - 0.5 * t) == pytest.approx(0.0, abs=1e-14)
        assert max(abs(m.dv), abs(m.ddv), abs(m.domega), abs(m.ddomega)) < 1e-13


def test_reference_motion_rates_are_the_derivatives_of_its_values():
    ref = make_trajectory("figure-eight")
    h = 1e-4
    for t in (0.7, 2.9, 5.1):
        f = [reference_motion(*reference_at(ref, t + k * h), 0.0) for k in (-1, 0, 1)]
        assert (f[2].v - f[0].v) / (2 * h) == pytest.approx(f[1].dv, abs=1e-7)
        assert (f[2].dv - f[0].dv) / (2 * h) == pytest.approx(f[1].ddv, abs=1e-7)
        assert wrap_angle_scalar(f[2].theta - f[0].theta) / (2 * h) == pytest.approx(
            f[1].omega, abs=1e-7
        )
        assert (f[2].omega - f[0].omega) / (2 * h) == pytest.approx(f[1].domega, abs=1e-7)
        assert (f[2].domega - f[0].domega) / (2 * h) == pytest.approx(f[1].ddomega, abs=1e-6)


def test_reference_motion_holds_the_heading_where_the_path_stops():
    still = (1.0, 0.0, 0.0, 0.0, 0.0)
    m = reference_motion(still, (2.0, 0.0, 0.0, 0.0, 0.0), NO_HEADING, 0.75)
    assert (m.x, m.y, m.theta, m.v, m.omega) == (1.0, 2.0, 0.75, 0.0, 0.0)


def test_tracking_errors_are_the_reference_in_the_vehicle_frame():
    ex, ey, eth = tracking_errors(1.0, 1.0, math.pi / 2, 1.0, 3.0, math.pi / 2 + 0.1)
    assert (ex, ey, eth) == pytest.approx((2.0, 0.0, 0.1), abs=1e-15)
    ex, ey, _ = tracking_errors(0.0, 0.0, math.pi / 2, 1.0, 0.0, 0.0)
    assert (ex, ey) == pytest.approx((0.0, -1.0), abs=1e-15)  # to the right


# ---------------------------------------------------------------- drive loops


def test_feedforward_keeps_the_nominal_vehicle_on_the_circle():
    """The inverted drive model along the circle, applied to the exact plant from the
    circle's own state, stays on the circle: the feedforward is the model's inverse."""
    T = 1e-3
    drive = drive_design(P, 1000.0, BaselineTuning())
    plant = DiscretePlant.from_params(P, T)
    x = State(0.0, 0.0, 0.0, 1.0, 0.0, 0.5, 0.0)
    for k in range(5000):
        m = reference_motion(*reference_at(CIRCLE, k * T), 0.0)
        assert math.hypot(x.X - m.x, x.Y - m.y) < 1e-10
        u_l, u_r = wheel_voltages(
            *drive_feedforward(drive, m.v, m.dv, m.ddv, m.omega, m.domega, m.ddomega)
        )
        x = plant_step(plant, x, u_l, u_r)
    # the steady voltages are the back-EMF's: u'_1 = (2 k_e / r) v, u'_2 = (k_e l / r) omega
    assert u_l + u_r == pytest.approx(2 * P.k_e / P.r * 1.0, rel=1e-12)
    assert u_r - u_l == pytest.approx(P.k_e * P.l / P.r * 0.5, rel=1e-12)


def test_pi_gains_place_a_double_pole_at_the_bandwidth():
    for inertia, beta in ((P.S_v, 2 * P.k_e / P.r), (P.S_theta, P.k_e * P.l / P.r)):
        kp, ki = pi_gains(inertia, P.k_R, beta, 100.0)
        roots = np.roots([inertia * P.k_R, beta + kp, ki])
        np.testing.assert_allclose(roots, [-100.0, -100.0], rtol=1e-6)
    assert pi_gains(P.S_v, P.k_R, 10.0, 0.1)[0] == 0.0  # never a negative gain


def test_drive_bandwidth_is_capped_by_the_sample_rate():
    tune = BaselineTuning()
    assert tune.bandwidth(1000.0) == 100.0 and tune.bandwidth(100.0) == pytest.approx(30.0)
    assert drive_design(P, 50.0, tune).kt == pytest.approx(15.0)


def test_anti_windup_keeps_the_integrators_bounded_while_clipped():
    d = drive_design(P, 1000.0, BaselineTuning())
    mem = DriveMemory(0.0, 0.0)
    history = []
    for k in range(4000):  # 100 m/s asked: both wheels stay at the limit
        u_l, u_r, mem = drive_step(
            d, mem, 100.0, 0.0, 0.0, 0.0, State(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        )
        history.append(mem.i_v)
    assert (u_l, u_r) == (P.u_max, P.u_max)
    assert history[-1] == pytest.approx(history[1999], rel=1e-9)  # settled, not growing
    free = d._replace(kt=0.0)
    mem = DriveMemory(0.0, 0.0)
    for k in range(4000):
        _, _, mem = drive_step(
            free, mem, 100.0, 0.0, 0.0, 0.0, State(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        )
    assert mem.i_v > 50 * history[-1]  # without it the integrator winds up


# ---------------------------------------------------------------- the kinematic laws


def _state_on(ref, t) -> State:
    m = reference_motion(*reference_at(ref, t), 0.0)
    return State(m.x, m.y, m.theta, m.v, m.dv, m.omega, m.domega), m


@pytest.mark.parametrize("name", ["kanayama", "pure-pursuit", "lqr"])
def test_on_the_circle_every_baseline_applies_the_feedforward(name):
    """On the reference with its motion, every error is zero: the voltages are the
    drive's feedforward (pure pursuit's lookahead on the circle gives its curvature)."""
    ctrl = make_controller(name, CIRCLE, vehicle=P, rate_hz=1000.0)
    x, m = _state_on(CIRCLE, 3.0)
    out = ctrl.step_detail(3.0, x)
    drive = drive_design(P, 1000.0, BaselineTuning())
    u_l, u_r = wheel_voltages(*drive_feedforward(drive, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0))
    assert (out.u_left, out.u_right) == pytest.approx((u_l, u_r), abs=1e-12)
    assert out.v_d == pytest.approx(1.0, abs=1e-12) and out.e_theta == pytest.approx(0, abs=1e-14)


def test_kanayama_gain_rule_places_the_lateral_modes():
    ctrl = make_controller(
        "kanayama", SINE, baseline=BaselineTuning(position_rate=2.0, design_speed=1.5)
    )
    d = ctrl.design
    assert d.kx == 2.0
    roots = np.roots([1.0, 1.5 * d.ktheta, 1.5**2 * d.ky])
    np.testing.assert_allclose(roots, [-2.0, -2.0], rtol=1e-6)


def test_kanayama_law_against_its_formula():
    """Both laws of Kanayama's paper and the first step's voltages, written out here."""
    ctrl = make_controller("kanayama", SINE)
    xd, yd, hd = reference_at(SINE, 1.0)
    m = reference_motion(xd, yd, hd, 0.0)
    x = State(m.x - 1e-3, m.y + 5e-4, m.theta + 2e-3, m.v - 1e-3, 0.0, m.omega + 2e-4, 0.0)
    out = ctrl.step_detail(1.0, x)
    c, s = math.cos(x.theta), math.sin(x.theta)
    ex = c * (m.x - x.X) + s * (m.y - x.Y)
    ey = -s * (m.x - x.X) + c * (m.y - x.Y)
    eth = m.theta - x.theta
    v_c = m.v * math.cos(eth) + 1.0 * ex  # K_x = 1
    w_c = m.omega + m.v * (1.0 * ey + 2.0 * math.sin(eth))  # K_y = 1, K_theta = 2
    assert out.v_d == pytest.approx(v_c, rel=1e-14)
    # the drive: back-EMF at the command, inertia of the path, PI with empty integrators
    beta_v, beta_a = 2 * P.k_e / P.r, P.k_e * P.l / P.r
    kp_v = 2 * 100.0 * P.S_v * P.k_R - beta_v
    kp_a = 2 * 100.0 * P.S_theta * P.k_R - beta_a
    u1 = beta_v * v_c + P.k_R * P.S_v * m.dv + P.k_T * P.S_v * m.ddv + kp_v * (v_c - x.v)
    u2 = (
        beta_a * w_c
        + P.k_R * P.S_theta * m.domega
        + P.k_T * P.S_theta * m.ddomega
        + kp_a * (w_c - x.omega)
    )
    assert (out.u_left, out.u_right) == pytest.approx(((u1 - u2) / 2, (u1 + u2) / 2), rel=1e-12)
    assert max(abs(out.u_left), abs(out.u_right)) < P.u_max  # (not clipped)


def test_arc_point_lies_on_the_circle():
    for kappa in (0.5, -2.0, 1e-7, 0.0):
        for length in (0.3, 1.414):
            px, py = arc_point(length, kappa)
            if kappa == 0.0:
                assert (px, py) == (length, 0.0)
                continue
            # the circle through the origin, tangent to the x axis, centre (0, 1/kappa)
            assert math.hypot(px, py - 1 / kappa) == pytest.approx(abs(1 / kappa), rel=1e-12)
    # the series branch (below a turn of 1e-4 rad) is the closed form there
    kappa = 0.9999e-4
    closed = (math.sin(kappa) / kappa, (1.0 - math.cos(kappa)) / kappa)
    assert arc_point(1.0, kappa) == pytest.approx(closed, rel=1e-7)


def test_pure_pursuit_lookahead_follows_the_gain_rule():
    ctrl = make_controller("pure-pursuit", SINE, baseline=BaselineTuning(position_rate=0.5))
    assert ctrl.design.lookahead == pytest.approx(math.sqrt(2.0) / 0.5)


def test_lqr_gains_are_python_controls_dlqr_for_the_rule():
    """The gains are python-control's dlqr of the weights on scipy's own zero-order hold,
    and the weights put each channel's slowest mode at the position rate."""
    import control
    from scipy.signal import cont2discrete

    for tune in (
        BaselineTuning(),
        BaselineTuning(position_rate=2.0, lqr_heading=0.1, lqr_yaw_rate=0.7),
    ):
        for rate in (100.0, 1000.0):
            k1, k2 = lqr_gains(P, rate, tune)
            Q1, Q2, r = lqr_weights(P, rate, tune)
            assert r[0, 0] == 1.0 / (2 * P.u_max) ** 2
            # every entry, built here from the rule (the position weight is the one the
            # slowest-mode check below pins): Bryson's 1 / e_max^2, the accelerations 0
            mine1 = np.diag([Q1[0, 0], tune.lqr_speed**-2, 0.0])
            mine2 = np.diag([Q2[0, 0], tune.lqr_heading**-2, tune.lqr_yaw_rate**-2, 0.0])
            np.testing.assert_array_equal(Q1, mine1)
            np.testing.assert_array_equal(Q2, mine2)
            A1, B1, A2, B2 = error_model(P, tune.design_speed)
            for A, B, K, Q in ((A1, B1, k1, mine1), (A2, B2, k2, mine2)):
                n = A.shape[0]
                Ad, Bd, *_ = cont2discrete(
                    (A, B, np.eye(n), np.zeros((n, 1))), 1.0 / rate, method="zoh"
                )
                ref, _, _ = control.dlqr(Ad, Bd, Q, r)
                np.testing.assert_allclose(K, np.ravel(ref), rtol=1e-7)
                z = np.abs(np.linalg.eigvals(Ad - Bd @ np.array([K])))
                assert -math.log(z.max()) * rate == pytest.approx(tune.position_rate, rel=1e-6)


def test_the_lqr_s_integral_action_follows_its_rule_and_cancels_a_constant_load():
    """The along channel's gains with the integral (summed as the kernel sums it) put its
    slowest mode at ``lqr_integral * position_rate``; the across channel keeps its gains.
    On a line with a constant load the plain LQR lags by the closed form ``2 k_R load /
    K_a``, and the default integral action removes it."""
    from scipy.signal import cont2discrete

    from agvsmc.control.lqr import lqi_gains

    tune = BaselineTuning(position_rate=2.0, lqr_integral=0.25)
    line = make_trajectory("line")
    for rate in (100.0, 1000.0):
        T = 1.0 / rate
        k1, k2, ki = lqi_gains(P, rate, tune)
        assert k2 == lqr_gains(P, rate, tune)[1]
        A1, B1, _, _ = error_model(P, tune.design_speed)
        Ad, Bd, *_ = cont2discrete((A1, B1, np.eye(3), np.zeros((3, 1))), T, method="zoh")
        Aa = np.block([[np.ones((1, 1)), np.array([[T, 0.0, 0.0]])], [np.zeros((3, 1)), Ad]])
        Ba = np.vstack([np.zeros((1, 1)), Bd])
        z = np.abs(np.linalg.eigvals(Aa - Ba @ np.array([[ki, *k1]])))
        assert -math.log(z.max()) * rate == pytest.approx(0.5, rel=1e-6)
        load = Disturbance("constant", 0.5)
        run = dict(controller="lqr", rate_hz=rate, duration=30.0, disturbance=load)
        plain = simulate(line, **run, baseline=BaselineTuning(lqr_integral=0.0))
        lag = 2.0 * P.k_R * 0.5 / lqr_gains(P, rate, BaselineTuning())[0][0]
        assert plain.metrics["position_error_final"] == pytest.approx(lag, rel=1e-6)
        held = simulate(line, **run)  # the default: the slowest mode at position_rate, 1/s
        assert held.metrics["position_error_final"] < 1e-6 * lag


def test_an_integral_rate_the_lqr_cannot_reach_is_refused():
    from agvsmc.control.lqr import lqi_gains

    with pytest.raises(ParameterError) as exc:
        lqi_gains(P, 100.0, BaselineTuning(lqr_integral=1000.0))
    assert str(exc.value).startswith(
        "baseline.lqr_integral: no weight makes the along channel's slowest mode decay at "
        "1000 x position_rate = 1000 1/s at 100 Hz (the fastest: "
    )


def test_the_lqr_s_integral_sums_the_along_error_only_within_the_voltage_limits():
    """Conditional integration (the anti-windup): a sample whose voltages are within the
    limits adds ``T e_a`` to the sum; one at a limit adds nothing."""
    t = 2.0
    xd, yd, _ = reference_at(CIRCLE, t)
    heading = math.atan2(yd[1], xd[1])
    for offset, within in ((0.004, True), (3.0, False)):  # along the path, m
        ctrl = make_controller(
            "lqr", CIRCLE, rate_hz=100.0, baseline=BaselineTuning(lqr_integral=0.5)
        )
        ctrl.reset()
        x = State(
            xd[0] + offset * math.cos(heading),
            yd[0] + offset * math.sin(heading),
            heading,
            math.hypot(xd[1], yd[1]),
            0.0,
            0.5,
            0.0,
        )
        u_l, u_r = ctrl.step(t, x)
        assert (max(abs(u_l), abs(u_r)) < P.u_max) is within
        z = ctrl._memory.z_along
        assert z == (pytest.approx(0.01 * offset, rel=1e-9) if within else 0.0)


@pytest.mark.parametrize("route", ["dock", "l-turn"])
def test_the_lqr_with_integral_action_parks_against_stiction(route):
    """10 % of the stall torque in Coulomb friction, breakaway 1.25 times it: the plain
    LQR (no integral action) stops where its position gain no longer breaks the wheels
    free (short of the closed-form bound ``2 k_R T_break / K_a``, beyond 5 mm); the
    default LQR (its integral action) parks within 5 mm and 2 degrees, and stays, a
    minute at the goal; so does a vehicle 20 % off nominal with a load, held ten
    minutes (it hunts, stick-slip, but within the bounds)."""
    from agvsmc.paths.waypoints import make_route
    from agvsmc.plant import PlantEffects
    from agvsmc.plant.effects import Friction

    ref = make_route(route)
    coulomb = 0.1 * P.u_max / P.k_R
    effects = PlantEffects(friction=Friction(coulomb=coulomb, static=1.25 * coulomb))
    run = dict(controller="lqr", rate_hz=100.0, duration=ref.end_time + 60.0, effects=effects)
    plain = simulate(ref, **run, baseline=BaselineTuning(lqr_integral=0.0))
    bound = 2.0 * P.k_R * 1.25 * coulomb / lqr_gains(P, 100.0, BaselineTuning())[0][0]
    assert 5e-3 < plain.metrics["position_error_final"] <= bound
    held = simulate(ref, **run)
    assert held.metrics["position_error_final"] < 5e-3
    assert math.degrees(held.metrics["final_heading_error"]) < 2.0
    assert held.metrics["parked_speed_max"] < 0.01  # parked: creeping at most mm/s
    off = dataclasses.replace(P, M=1.2 * P.M, J_z=1.2 * P.J_z, k_R=1.2 * P.k_R, k_e=0.8 * P.k_e)
    run.update(duration=ref.end_time + 600.0, disturbance=Disturbance("constant", 0.1))
    late = simulate(ref, **run, plant=off).to_frame()
    late = late[late["t"] > ref.end_time + 5.0]
    assert np.hypot(late["e_x"], late["e_y"]).max() < 5e-3
    assert np.degrees(np.abs(late["e_theta"])).max() < 2.0


def test_lqr_error_model_is_the_linearised_plant():
    """Finite differences of the true plant's error dynamics on a straight line."""
    from agvsmc.plant.vehicle import state_derivative

    v = 1.0
    base = np.array([0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0])  # on the x axis, reference at x = 0

    def errors(s):  # (e_a, e_v, de_v, e_l, e_theta, e_omega, de_omega), reference at rest
        return np.array([s[0], s[3] - v, s[4], s[1], s[2], s[5], s[6]])

    A1, _, A2, _ = error_model(P, v)
    h = 1e-6
    J = np.zeros((7, 7))
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        J[:, j] = (
            state_derivative(P, base + e, 5.0, 5.0) - state_derivative(P, base - e, 5.0, 5.0)
        ) / (2 * h)
    # the error map is linear: d(errors)/dt = E J E^-1 errors, E the map's matrix
    E = np.array([errors(np.eye(7)[j]) - errors(np.zeros(7)) for j in range(7)]).T
    F = E @ J @ np.linalg.inv(E)
    np.testing.assert_allclose(F[:3, :3], A1, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(F[3:, 3:], A2, rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- the floor of the issue


def _floor_late_error(plant: VehicleParams, load: float) -> float:
    """The issue's floor, written here independently of the package's baselines: a plain
    textbook Kanayama (kx = 1, ky = 2, ktheta = 2) over a PI loop per wheel (bandwidth
    100 rad/s by cancelling the wheel's mechanical pole, back-EMF feedforward, no
    anti-windup), on the sine at 1 kHz for 20 s from rest at the origin."""
    T, n = 1e-3, 20000
    ref = sample_reference(SINE, np.arange(n + 1) * T)
    dp = DiscretePlant.from_params(plant, T)
    J = P.S_v * P.r / 2
    kp = 100.0 * P.k_R * J
    ki = kp * P.k_e / (P.k_R * J)
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    integ = [0.0, 0.0]
    late = 0.0
    for k in range(n + 1):
        xr, dxr, ddxr, yr, dyr, ddyr = (
            ref[k, 0],
            ref[k, 1],
            ref[k, 2],
            ref[k, 5],
            ref[k, 6],
            ref[k, 7],
        )
        vr, thr = math.hypot(dxr, dyr), math.atan2(dyr, dxr)
        wr = (dxr * ddyr - dyr * ddxr) / vr**2
        c, s = math.cos(x.theta), math.sin(x.theta)
        ex, ey = c * (xr - x.X) + s * (yr - x.Y), -s * (xr - x.X) + c * (yr - x.Y)
        eth = wrap_angle_scalar(thr - x.theta)
        vc, wc = vr * math.cos(eth) + ex, wr + vr * (2 * ey + 2 * math.sin(eth))
        if k >= n // 2:
            late = max(late, math.hypot(xr - x.X, yr - x.Y))
        u = []
        for j, sign in enumerate((-1.0, 1.0)):
            w_ref = (vc + sign * wc * P.l / 2) / P.r
            e = w_ref - (x.v + sign * x.omega * P.l / 2) / P.r
            u.append(min(max(P.k_e * w_ref + kp * e + integ[j], -P.u_max), P.u_max))
            integ[j] += T * ki * e
        if k < n:
            x = plant_step(dp, x, u[0] - plant.k_R * load, u[1] - plant.k_R * load)
    return late


def test_kanayama_does_at_least_as_well_as_the_textbook_floor():
    rng = np.random.default_rng(11)
    plants = [P] + [
        VehicleParams(
            **{k: v * (1 + rng.uniform(-0.2, 0.2)) for k, v in P.as_dict().items() if k != "u_max"}
        )
        for _ in range(2)
    ]
    for plant, load in zip(plants, (0.0, 0.1, 0.1)):
        floor = _floor_late_error(plant, load)
        ours = simulate(
            SINE, controller="kanayama", plant=plant, disturbance=Disturbance("constant", load)
        ).metrics
        assert ours["position_error_late_max"] <= floor
        # and the issue's own figures for its floor: 7.3e-4 m nominal, <= 7.0e-4 m loaded
        assert ours["position_error_late_max"] <= (7.3e-4 if load == 0 else 5.7e-4)


# ---------------------------------------------------------------- conventional SMC


def test_conventional_smc_is_the_constant_law_with_the_switching_gain():
    for name, switching in (("smc-sign", "sign"), ("smc-boundary", "boundary")):
        config = RunConfig(reference=SINE, controller=name)
        ctrl = config.build_controller()
        assert config.law == ConstantLaw() and ctrl.law == ConstantLaw()
        assert config.as_dict()["controller"]["options"]["law"] == {
            "name": "constant",
            "params": {"k": 1.5},
        }
        assert (ctrl.mode, ctrl.switching, ctrl.estimator) == ("continuous", switching, "none")
    with pytest.raises(ParameterError) as err:
        RunConfig(
            reference=SINE, controller={"name": "smc-sign", "options": {"law": {"name": "power"}}}
        )
    assert str(err.value) == (
        "law: the controller smc-sign fixes it (the constant law, k = "
        "1.5); for another "
        "law choose another controller (e.g. continuous-switching)"
    )


def test_a_law_fixed_by_one_controller_does_not_leak_into_the_others():
    """A configuration of an smc-sign run (its summary.json says law = constant) compared
    with the SMC: the SMC runs the default law, as in a run of its own."""
    from agvsmc.studies.compare import compare_controllers

    fixed = RunConfig.from_dict(
        RunConfig(reference=CIRCLE, controller="smc-sign", duration=2.0).as_dict()
    )
    assert fixed.law == ConstantLaw()
    row = compare_controllers(fixed, controllers=["discrete"]).rows[0]
    alone = simulate(CIRCLE, duration=2.0).metrics
    assert row.late_error == alone["position_error_late_max"]


def test_every_baseline_is_registered():
    for name in BASELINES + ("smc-sign", "smc-boundary"):
        assert name in CONTROLLERS and "baseline" in CONTROLLERS[name].description


def test_baselines_refuse_a_setpoint():
    from agvsmc import Setpoint

    for name in BASELINES:
        with pytest.raises(ParameterError, match="needs a path, not a setpoint"):
            make_controller(name, Setpoint(1.0, 0.0))


# ---------------------------------------------------------------- all paths, one loop


@pytest.mark.parametrize("name", BASELINES + ("smc-boundary",))
def test_compiled_batch_equals_the_python_loop(name):
    spec = dict(
        runs=3,
        seed=5,
        uncertainty=Uncertainty(0.2),
        controller=name,
        disturbance=Disturbance("random", 0.1),
        duration=0.5,
    )
    a = run_montecarlo(SINE, **spec, compiled=True)
    b = run_montecarlo(SINE, **spec, compiled=False)
    np.testing.assert_allclose(a.metric_table, b.metric_table, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a.final, b.final, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", BASELINES)
def test_a_baseline_runs_with_the_sensors_and_the_estimator(name):
    from agvsmc.sensing import parse_sensors

    exact = simulate(SINE, controller=name, duration=10.0).metrics
    sensed = simulate(SINE, controller=name, duration=10.0, sensors=parse_sensors("default"))
    assert np.any(sensed.x_hat != sensed.x)  # the controller was given the estimate
    late = sensed.metrics["position_error_late_max"]
    assert late < exact["position_error_late_max"] + 0.01


def test_the_single_run_is_the_controller_objects_loop():
    """simulate() with a baseline equals calling the controller object's step() and the
    exact plant, sample by sample."""
    T, n = 1e-3, 300
    res = simulate(SINE, controller="lqr", duration=n * T)
    ctrl = make_controller("lqr", SINE)
    dp = DiscretePlant.from_params(P, T)
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(n + 1):
        u_l, u_r = ctrl.step(k * T, x)
        assert (u_l, u_r) == pytest.approx((res.u_left[k], res.u_right[k]), abs=1e-12)
        x = plant_step(dp, x, u_l, u_r)


# ---------------------------------------------------------------- the energy metric


def test_electrical_energy_balances_losses_stored_energy_and_load_work():
    """Energy conservation, independent of the metric's formula (conftest.energy_balance:
    copper losses, inductors, kinetic energy and load work over 40 sub-steps a hold)."""
    from conftest import energy_balance

    T, n, load, sub = 1e-2, 300, 0.1, 40
    res = simulate(
        SINE,
        controller="smc-boundary",
        rate_hz=100.0,
        duration=n * T,
        disturbance=Disturbance("constant", load),
    )
    balance = energy_balance(P, lambda k, j: (res.u_left[k], res.u_right[k]), T, n, load, sub)
    energy = res.metrics["electrical_energy"]
    assert energy == pytest.approx(balance["total"], rel=1e-4)
    assert balance["copper"] > 0.1 * energy  # every term matters here


# ---------------------------------------------------------------- command line


def test_cli_runs_a_baseline_and_records_its_tuning(cli, tmp_path):
    import json

    code, out, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--duration",
        "10",
        "--controller",
        "kanayama",
        "--baseline",
        "position_rate=2",
        "--out",
        tmp_path / "k",
        "--quiet",
    )
    assert (code, err) == (0, "")
    summary = json.loads((tmp_path / "k" / "summary.json").read_text())
    assert summary["config"]["controller"] == {
        "name": "kanayama",
        "options": {"baseline": {**BaselineTuning().as_dict(), "position_rate": 2.0}},
    }
    code, out, err = cli(
        "simulate", "--config", tmp_path / "k" / "summary.json", "--out", tmp_path / "k2", "--quiet"
    )
    again = json.loads((tmp_path / "k2" / "summary.json").read_text())
    assert code == 0 and again["metrics"] == summary["metrics"]


def test_cli_refuses_an_unknown_baseline_setting(cli, tmp_path):
    code, out, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--controller",
        "lqr",
        "--baseline",
        "gain=2",
        "--out",
        tmp_path / "x",
    )
    assert code == 2 and err.count("\n") == 1 and "gain" in err
    assert not (tmp_path / "x").exists()


def test_cli_montecarlo_runs_a_baseline(cli, tmp_path):
    import pandas as pd

    code, out, err = cli(
        "montecarlo",
        "--trajectory",
        "sine",
        "--controller",
        "pure-pursuit",
        "--runs",
        "4",
        "--uncertainty",
        "0.2",
        "--duration",
        "10",
        "--out",
        tmp_path / "m",
        "--quiet",
    )
    assert code == 0
    runs = pd.read_parquet(tmp_path / "m" / "runs.parquet")
    again = run_montecarlo(
        SINE, runs=4, uncertainty=Uncertainty(0.2), duration=10.0, controller="pure-pursuit"
    )
    np.testing.assert_array_equal(
        runs["position_error_late_max"], again.metrics["position_error_late_max"]
    )
    assert np.all(runs["position_error_late_max"] < 0.05)


@pytest.mark.parametrize(
    "name, options, message",
    [
        (
            "kanayama",
            {"law": make_law("power")},
            "law: the controller kanayama does not take it (its options: baseline)",
        ),
        (
            "lqr",
            {"gains": Gains(kx=2.0)},
            "gains: the controller lqr does not take it (its options: baseline)",
        ),
        (
            "discrete",
            {"baseline": BaselineTuning(position_rate=2.0)},
            "baseline: the controller discrete does not take it (its options: law, gains, "
            "robust, feedforward, delay)",
        ),
    ],
)
def test_an_option_the_controller_does_not_take_is_refused(name, options, message):
    # by simulate's keywords; in the controller's table; in a file of agvsmc 0.1
    with pytest.raises(ParameterError) as err:
        simulate(SINE, controller=name, duration=0.1, **options)
    assert str(err.value) == message
    key, value = next(iter(options.items()))
    table = value.as_dict() if key != "law" else {"name": "power"}
    with pytest.raises(ParameterError) as err:
        RunConfig(reference=SINE, controller={"name": name, "options": {key: table}})
    record = CONTROLLERS[name].options_type
    assert str(err.value) == (
        f"controller.options: unknown key {key!r}; its keys are {', '.join(record.field_names())}"
    )
    with pytest.raises(ParameterError) as err:
        RunConfig.from_dict({"reference": {"name": "sine"}, "controller": name, key: table})
    assert str(err.value) == message


def test_the_lqr_follows_the_rule_at_every_rate():
    """At 10 and 20 Hz too (where the slowest mode's rate is not monotonic in the
    position weight) both channels' slowest modes decay at the position rate."""
    from agvsmc.control.lqr import _zoh, slowest_rate

    for rate in (10.0, 20.0, 100_000.0):
        k1, k2 = lqr_gains(P, rate, BaselineTuning())
        A1, B1, A2, B2 = error_model(P, 1.0)
        for A, B, K in ((A1, B1, k1), (A2, B2, k2)):
            assert slowest_rate(
                *_zoh(A, B, 1.0 / rate), np.array([K]), 1.0 / rate
            ) == pytest.approx(1.0, rel=1e-6)
    res = simulate(SINE, controller="lqr", rate_hz=10.0)
    assert res.metrics["position_error_late_max"] < 0.05


def test_compare_controllers_refuses_bad_input():
    from agvsmc.studies.compare import compare_controllers

    case = RunConfig(reference=SINE, duration=1.0)
    for kwargs, message in (
        ({"controllers": "discrete"}, "controllers must be a list of names, got 'discrete'"),
        ({"controllers": []}, "controllers: give at least one"),
        (
            {"controllers": ["lqr"], "nominal": False},
            "compare: nothing to run (nominal=False and runs = 1)",
        ),
        ({"controllers": ["lqr"], "path": 3}, "path must be a string, got 3"),
    ):
        with pytest.raises(ParameterError) as err:
            compare_controllers(case, **kwargs)
        assert str(err.value) == message
    with pytest.raises(ParameterError, match="^config must be a RunConfig"):
        compare_controllers({"reference": "sine"}, controllers=["lqr"])


def test_switching_gains_are_sized_by_the_documented_recipe():
    """On the sine with +-20 % and 0.1 N m the recipe gives, for the paper's gains,
    RobustTuning's defaults (which tests/test_robust.py derives); for the rule's (the
    default) the faster start's envelope is wider and so is the bound; it grows with the
    uncertainty."""
    from agvsmc.control import ControllerChoice, Gains, RobustTuning
    from agvsmc.studies.compare import sized_switching_gains

    paper = RunConfig(
        reference=SINE,
        runs=10,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
        controller=ControllerChoice("continuous-switching", {"gains": Gains(preset="paper")}),
    )
    tune = sized_switching_gains(paper)
    assert (tune.K_speed, tune.K_attitude) == (RobustTuning().K_speed, RobustTuning().K_attitude)
    case = dataclasses.replace(paper, controller=ControllerChoice("continuous-switching"))
    rule = sized_switching_gains(case)
    assert rule.K_speed > tune.K_speed and rule.K_attitude > tune.K_attitude
    # compare --gain: the gains given for the run size them, not the case's defaults
    given = sized_switching_gains(case, gains=Gains(preset="paper"))
    assert (given.K_speed, given.K_attitude) == (tune.K_speed, tune.K_attitude)
    tune = rule
    wider = sized_switching_gains(
        RunConfig(
            reference=SINE,
            runs=10,
            uncertainty=Uncertainty(0.3),
            disturbance=Disturbance("constant", 0.1),
        )
    )
    assert wider.K_speed > tune.K_speed and wider.K_attitude > tune.K_attitude


def test_cli_gives_each_controller_the_options_it_takes(cli, tmp_path):
    """compare hands --law and --baseline to the controllers that take them; a rerun of a
    summary with another controller drops what the new one does not take (and a law the
    old one fixed)."""
    import json

    code, out, err = cli(
        "compare",
        "--trajectory",
        "circle",
        "--controllers",
        "discrete,kanayama,smc-boundary",
        "--baseline",
        "position_rate=2",
        "--law",
        "power",
        "--runs",
        "1",
        "--duration",
        "2",
        "--out",
        tmp_path / "c",
        "--json",
        "--quiet",
    )
    assert code == 0
    rows = {
        r["controller"]: r
        for r in json.loads((tmp_path / "c" / "compare.json").read_text())["rows"]
    }
    fast = simulate(
        CIRCLE, controller="kanayama", duration=2.0, baseline=BaselineTuning(position_rate=2.0)
    ).metrics
    power = simulate(CIRCLE, law=make_law("power"), duration=2.0).metrics
    assert rows["kanayama"]["late_error"] == fast["position_error_late_max"]
    assert rows["discrete"]["late_error"] == power["position_error_late_max"]
    for first, then in (("smc-boundary", "continuous-switching"), ("kanayama", "discrete")):
        code, _, err = cli(
            "simulate",
            "--trajectory",
            "circle",
            "--controller",
            first,
            "--baseline" if first == "kanayama" else "--seed",
            "position_rate=2" if first == "kanayama" else "0",
            "--duration",
            "1",
            "--out",
            tmp_path / first,
            "--quiet",
        )
        assert code == 0
        code, _, err = cli(
            "simulate",
            "--config",
            tmp_path / first / "summary.json",
            "--controller",
            then,
            "--out",
            tmp_path / then,
            "--quiet",
        )
        config = json.loads((tmp_path / then / "summary.json").read_text())["config"]
        options = config["controller"]["options"]
        assert code == 0 and options["law"]["name"] == "improved"
        assert "baseline" not in options


def test_a_comparison_case_gets_the_load_and_the_sized_gains_only_where_it_sets_none():
    """The policy of `agvsmc compare`, in the study: a 0.1 N m constant load, and the
    switching gains sized for the loaded case when a controller switches."""
    from dataclasses import replace

    from agvsmc.sim import Disturbance, RunConfig
    from agvsmc.studies.compare import compare_case, sized_switching_gains

    base = RunConfig.from_dict(
        {
            "reference": {"name": "sine"},
            "rate_hz": 100.0,
            "duration": 5.0,
            "runs": 10,
            "uncertainty": {"rel": {"M": 0.2, "J_z": 0.2}},
        }
    )
    loaded = replace(base, disturbance=Disturbance(kind="constant", amplitude=0.1))
    case, design = compare_case(base, ["smc-sign", "kanayama"])
    assert case.disturbance == Disturbance(kind="constant", amplitude=0.1)
    assert design["robust"] == sized_switching_gains(loaded) != base.options.robust
    assert compare_case(base, ["discrete", "kanayama"])[1] == {}  # none switches
    assert compare_case(base, ["smc-sign"], load=False, size_gains=False) == (base, {})
    assert compare_case(loaded, ["smc-sign"], load=False)[1] == design
