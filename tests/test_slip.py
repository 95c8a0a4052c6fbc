"""Wheel slip: the tyre's force, the slipping plant against an independent integration,
its energy, its no-slip limit, what the encoders see (docs/plant.md, "Wheel slip")."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agvsmc import simulate
from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant import PlantEffects, Slip, State, VehicleParams
from agvsmc.plant import slip as slip_module
from agvsmc.plant.effects import EffectsSpec
from agvsmc.plant.slip import GRAVITY, tyre_force
from agvsmc.sensing import EstimatorTuning, Sensors
from agvsmc.sim import RunConfig
from agvsmc.sim.engine import run_vehicles
from agvsmc.sim.loop import Truth
from agvsmc.sim.metrics import METRIC_NAMES

from conftest import open_loop_controllers

P = VehicleParams()
LINE = make_trajectory("line")
SINE = make_trajectory("sine")


def test_the_tyre_force_is_linear_in_the_slip_ratio_up_to_the_floor_s_friction():
    # 2000 N per unit slip ratio, 0.3 x 100 N: 0.01 m/s of slip at 1 m/s is 20 N
    assert tyre_force(30.0, 2000.0, 0.01, 1.0) == pytest.approx(20.0, rel=1e-15)
    assert tyre_force(30.0, 2000.0, -0.01, 1.0) == pytest.approx(-20.0, rel=1e-15)
    assert tyre_force(30.0, 2000.0, 0.5, 1.0) == 30.0  # saturated at mu N
    assert tyre_force(30.0, 2000.0, -0.5, 1.0) == -30.0
    # at low speed the slip is taken against the regularisation speed
    assert tyre_force(30.0, 2000.0, 0.0005, 0.05) == pytest.approx(20.0, rel=1e-12)


def _ode(p: VehicleParams, mu: float, stiffness: float, speed: float, u):
    """The slipping vehicle written out (not the library's code): motors, wheels, body,
    and the energies (supplied, copper, slip)."""
    normal = 0.5 * (p.M + 2 * p.m) * GRAVITY
    M_t, J_t, h = p.M + 2 * p.m, p.J_z + 0.5 * p.m * p.l**2, 0.5 * p.l

    def force(w, vc):
        f = stiffness * (p.r * w - vc) / max(abs(p.r * w), abs(vc), speed)
        return float(np.clip(f, -mu * normal, mu * normal))

    def rhs(t, z):
        tl, tr, wl, wr, v, om, X, Y, th, *_ = z
        fl, fr = force(wl, v - h * om), force(wr, v + h * om)
        ul, ur = u(t)
        il, ir = tl / p.k_e, tr / p.k_e
        return [
            (ul - p.k_R * tl - p.k_e * wl) / p.k_T,
            (ur - p.k_R * tr - p.k_e * wr) / p.k_T,
            (tl - p.r * fl) / p.J,
            (tr - p.r * fr) / p.J,
            (fl + fr) / M_t,
            (fr - fl) * h / J_t,
            v * math.cos(th),
            v * math.sin(th),
            om,
            ul * il + ur * ir,  # supplied
            p.k_R * p.k_e * (il**2 + ir**2),  # copper: R i^2, R = k_R k_e
            fl * (p.r * wl - (v - h * om)) + fr * (p.r * wr - (v + h * om)),  # slip work
        ]

    return rhs


@pytest.mark.parametrize("mu", [0.05, 0.3])
def test_the_slipping_plant_is_the_continuous_one_and_its_energy_balances(mu):
    """1 s of a turning, slipping vehicle: :func:`slip_hold` against solve_ivp (Radau),
    and the energy the loop would book against supplied = copper + inductors + kinetic
    (wheels and body) + slip work of the reference."""
    T, n = 1e-3, 1000
    speed, stiffness = 0.05, 2000.0

    def u(t):  # a step, then a turn
        return (6.0, 9.0) if t < 0.5 else (12.0, 4.0)

    rhs = _ode(P, mu, stiffness, speed, u)
    ref = solve_ivp(rhs, (0.0, n * T), np.zeros(12), method="Radau", rtol=1e-10, atol=1e-12,
                    max_step=T / 4)  # fmt: skip
    z = ref.y[:, -1]
    spec = EffectsSpec.of(PlantEffects(slip=Slip(mu=mu, stiffness=stiffness, speed=speed)))
    truth = Truth.of(P)
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    wheel = np.zeros(4)
    energy = 0.0
    for k in range(n):
        ul, ur = u(k * T)
        x, _, e = slip_module.slip_hold(spec, truth, x, wheel, ul, ur, ul, ur, 0.0, 0.0, T, mu)
        energy += e
    tl = 0.5 * (P.S_v * x.dv_dt - P.S_theta * x.domega_dt)
    tr = 0.5 * (P.S_v * x.dv_dt + P.S_theta * x.domega_dt)
    got = [tl, tr, wheel[0], wheel[1], x.v, x.omega, x.X, x.Y, x.theta]
    scale = np.maximum(np.abs(z[:9]), [1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1])
    assert np.max(np.abs(np.array(got) - z[:9]) / scale) < 2e-3  # first order in 1e-4 s
    assert wheel[0] * P.r > x.v + 0.1  # it did slip (the left wheel, driven hardest)
    supplied, copper, slip_work = z[9], z[10], z[11]
    L = P.k_T * P.k_e
    inductors = 0.5 * L * (z[0] ** 2 + z[1] ** 2) / P.k_e**2
    kinetic = (
        0.5 * P.J * (z[2] ** 2 + z[3] ** 2)
        + 0.5 * (P.M + 2 * P.m) * z[4] ** 2
        + 0.5 * (P.J_z + 0.5 * P.m * P.l**2) * z[5] ** 2
    )
    assert supplied == pytest.approx(copper + inductors + kinetic + slip_work, rel=1e-6)
    assert slip_work > 0.01 * supplied  # (2.7 % at mu = 0.3, 39 % at 0.05)
    assert energy == pytest.approx(supplied, rel=2e-3)


def test_a_stiff_grippy_tyre_is_the_paper_s_plant_to_first_order_in_the_sub_step(monkeypatch):
    grip = PlantEffects(slip=Slip(mu=5.0, stiffness=1e9))
    plain = simulate(SINE, rate_hz=100.0, duration=6.0)
    errors = []
    for sub in (1e-4, 5e-5):
        monkeypatch.setattr(slip_module, "SUBSTEP", sub)
        run = simulate(SINE, rate_hz=100.0, duration=6.0, effects=grip)
        errors.append(np.max(np.hypot(run.x - plain.x, run.y - plain.y)))
    assert errors[0] < 5e-5
    assert errors[1] == pytest.approx(errors[0] / 2, rel=0.2)  # first order


def test_on_a_slippery_floor_the_body_accelerates_at_mu_g_and_the_encoders_count_the_wheels():
    """30 V on both wheels with mu = 0.05: each wheel spins, the floor pushes with mu N,
    so dv/dt = 2 mu N / M_t = mu g; dead reckoning from the encoders sees the spin."""
    with open_loop_controllers({"test-slip-30": {"u": 30.0}}):
        eff = PlantEffects(slip=Slip(mu=0.05))
        run = simulate(LINE, controller="test-slip-30", duration=2.0, rate_hz=500.0,
                       effects=eff, sensors=Sensors(exact=False),
                       estimator=EstimatorTuning(method="raw"))  # fmt: skip
    t = run.t
    late = t > 0.5
    assert np.allclose(run.v[late], 0.05 * GRAVITY * t[late], rtol=0, atol=2e-3)
    # the dead-reckoned distance is the wheels': far more than the body went
    assert run.x_hat[-1] - run.x_hat[0] > 2.0 * (run.x[-1] - run.x[0])


def test_the_batch_engine_runs_slip_as_the_single_run():
    eff = PlantEffects(slip=Slip(mu=0.3))
    config = RunConfig(reference=SINE, rate_hz=100.0, duration=4.0, effects=eff)
    single = simulate(SINE, rate_hz=100.0, duration=4.0, effects=eff)
    batch = run_vehicles(config, np.zeros((2, 3)), np.array([P.physical] * 2), np.array([0, 0]))
    for name in ("position_error_late_max", "electrical_energy", "peak_voltage"):
        assert batch.metric_table[:, METRIC_NAMES.index(name)] == pytest.approx(
            [single.metrics[name]] * 2, rel=1e-9
        ), name


@pytest.mark.parametrize(
    "text, message",
    [
        ("mu=-1", "slip: mu must be in [0, 10], got -1"),
        ("mu=0.3,speed=0", "slip: speed must be in (0, 10], got 0"),
        (
            "grip=1",
            "slip: expected none or a list of mu=..., stiffness=..., normal=..., "
            "speed=..., mu_spread=...; got 'grip=1'",
        ),  # fmt: skip
    ],
)
def test_bad_slip_is_named(text, message):
    with pytest.raises(ParameterError) as err:
        PlantEffects(slip=text)
    assert str(err.value) == message


def test_each_vehicle_of_a_monte_carlo_draws_its_own_floor():
    """mu +- mu_spread, uniform, from each vehicle's seed: the same vehicle the same floor
    in any chunk; the runs' table (runs.parquet) has it, and a more slippery floor loses more vehicles."""
    from agvsmc.plant.slip import vehicle_floors
    from agvsmc.sim import Disturbance, Uncertainty, montecarlo

    slip = Slip(mu=0.4, mu_spread=0.3)
    seeds = np.arange(20000, dtype=np.int64) * 7919 + 11
    mu = vehicle_floors(slip, seeds)
    assert mu.min() >= 0.1 and mu.max() < 0.7
    assert np.mean(mu) == pytest.approx(0.4, abs=0.005)  # uniform: mean mu,
    assert np.std(mu) == pytest.approx(0.3 / math.sqrt(3.0), rel=0.02)  # std w / sqrt(3)
    assert np.array_equal(vehicle_floors(slip, seeds[5:9]), mu[5:9])
    assert np.all(vehicle_floors(Slip(mu=0.4), seeds) == 0.4)
    config = RunConfig(reference=SINE, rate_hz=100.0, duration=8.0, runs=60, seed=2,
                       uncertainty=Uncertainty(0.2), disturbance=Disturbance("constant", 0.1),
                       effects=PlantEffects(slip=slip))  # fmt: skip
    res = montecarlo(config)
    frame = res.runs_frame()

    def mu_of(j):
        return frame["slip_mu"][j]

    assert frame["slip_mu"].min() >= 0.1 and frame["slip_mu"].max() < 0.7
    lost = frame["failed"].to_numpy()
    assert lost.any() and not lost.all()
    assert frame["slip_mu"][lost].mean() < frame["slip_mu"][~lost].mean()
    # each vehicle ran on its own floor: vehicle j alone on a floor of its mu, the same
    from agvsmc.sim import draw_vehicles

    poses, params, seeds_ = draw_vehicles(config)
    for j in (int(np.flatnonzero(lost)[0]), int(np.flatnonzero(~lost)[0])):
        own = dataclasses.replace(config, effects=PlantEffects(slip=Slip(mu=float(mu_of(j)))))
        alone = run_vehicles(own, poses[j : j + 1], params[j : j + 1], seeds_[j : j + 1])
        k = METRIC_NAMES.index("position_error_late_max")
        assert alone.metric_table[0, k] == res.metric_table[j, k]


def test_a_spread_must_leave_every_floor_positive():
    with pytest.raises(ParameterError) as err:
        Slip(mu=0.3, mu_spread=0.3)
    assert str(err.value) == (
        "slip: mu_spread 0.3 must be below mu 0.3 (every vehicle's floor a positive friction "
        "coefficient)"
    )


def test_the_tractions_solve_the_implicit_step_when_both_wheels_look_saturated():
    """One wheel spinning (a huge linear force), the other gripping: the end slips satisfy
    sigma = e - h G F(sigma), F = tyre_force(sigma), to rounding (a case where clipping
    both to the limit would be 50 % off for the gripping wheel)."""
    from agvsmc.plant.slip import _solve_traction

    limit, stiff, h = 30.0, 2000.0, 1e-4
    ref_l, ref_r, e_l, e_r = 0.118, 1.397, -1.2, 0.0186
    d, o = 2.0 + 1.0 / 22.0 + 0.16 / 6.72, 1.0 / 22.0 - 0.16 / 6.72
    f_l, f_r = _solve_traction(limit, stiff, ref_l, ref_r, e_l, e_r, h, d, o)
    s_l = e_l - h * (d * f_l + o * f_r)
    s_r = e_r - h * (o * f_l + d * f_r)
    assert f_l == pytest.approx(tyre_force(limit, stiff, s_l, ref_l), abs=1e-9)
    assert f_r == pytest.approx(tyre_force(limit, stiff, s_r, ref_r), abs=1e-9)
    assert f_l == -limit and abs(f_r) < limit


def test_a_hold_split_at_a_hair_runs():
    """A fractional delay that leaves a part of the hold of 1e-16 s, with slip."""
    eff = PlantEffects(delay=2.0000000000000004, slip=Slip(mu=0.5))
    run = simulate(SINE, rate_hz=100.0, duration=1.0, effects=eff)
    assert np.isfinite(run.x).all()


# ------------------------------------------------------------ the estimator's spin gate


def _spin_allowance(sensors: Sensors, T: float) -> float:
    """The gate's allowance per sample, from its documented terms (docs/estimation.md):
    5 gyro standard deviations of the turn, 2 encoder counts' turn, 20 rad/s^2 of yaw
    acceleration between the gyro's reading and its mean over the sample."""
    count = P.r * 2.0 * math.pi / sensors.encoder_counts
    return 5.0 * sensors.gyro_noise * math.sqrt(T) + 2.0 * count / P.l + 10.0 * T * T


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_a_vehicle_at_rest_spinning_its_wheels_is_not_taken_to_turn(rate):
    """The gyro reads no turn while the encoders count the wheels turning in opposite
    directions at 30 rad/s (a spin on the spot, 7.5 rad/s of encoder heading): with the
    gate the heading estimate moves by the allowance a sample (within 5 %: what the bias
    estimate and the model add), a fraction of the spin; without it (slip_turn = 0) it
    follows the wheels. (The allowance is the gate's limit: a spin slower than it a
    sample, 0.39 rad/s at 100 Hz and 1.18 rad/s at 1 kHz here, passes.)"""
    from agvsmc.sensing import Estimator, Measurements

    sensors = Sensors(exact=False, gyro=True, pose=False)
    T = 1.0 / rate
    spun = P.r * 60.0 / P.l  # the encoders' heading after 1 s, rad
    leak = rate * _spin_allowance(sensors, T)  # the allowance over 1 s, rad
    for share in (0.2, 0.0):
        est = Estimator(sensors, rate_hz=rate, tuning=EstimatorTuning(slip_turn=share))
        for k in range(int(rate) + 1):
            m = Measurements(-30 * k * T, 30 * k * T, 0.0, math.nan, math.nan, False, 0, 0, 0, 0)
            out = est.update(k * T, m, (-3.0, 3.0))
        if share:
            assert leak <= out.theta <= 1.05 * leak < 0.2 * spun
        else:
            assert out.theta == pytest.approx(spun, rel=1e-3)


def test_the_spin_gate_changes_nothing_where_nothing_spins():
    """Without slip the encoders' turn stays within the gyro's and the allowance: the
    closed loop with the default sensors gives the same metrics to the bit with the gate
    on and off (the compiled engine, as a Monte Carlo runs it), on a route and on the
    sine, at 100 Hz and 1 kHz, on vehicles up to 10 % off nominal."""
    from agvsmc.paths.waypoints import make_route

    off = dataclasses.replace(P, r=1.1 * P.r, l=0.9 * P.l, M=1.1 * P.M, k_R=0.9 * P.k_R)
    low = dataclasses.replace(P, r=0.9 * P.r, l=1.1 * P.l, J_z=1.1 * P.J_z, k_e=1.1 * P.k_e)
    params = np.array([P.physical, off.physical, low.physical])
    for ref, rate in ((make_route("lane-change"), 100.0), (make_trajectory("sine"), 1000.0)):
        tables = []
        for share in (0.2, 0.0):
            config = RunConfig(
                reference=ref,
                rate_hz=rate,
                duration=20.0,
                sensors=Sensors.default(),
                estimator=EstimatorTuning(slip_turn=share),
            )
            res = run_vehicles(config, np.zeros((3, 3)), params, np.array([1, 2, 3]))
            tables.append(res.metric_table)
        assert np.array_equal(*tables, equal_nan=True)
        assert np.all(np.isfinite(tables[0][:, METRIC_NAMES.index("position_error_late_max")]))


def test_a_wheel_spinning_in_a_corner_does_not_run_the_estimate_away():
    """The l-turn at 100 Hz with the default sensors on a floor of mu = 0.3, a vehicle
    of the margins study's Monte Carlo that the exact state holds: without the gate the
    encoders' count of a spinning wheel in the corner turns the estimate and the vehicle
    away (metres off); with it the vehicle holds the route within a few cm."""
    from agvsmc.paths.waypoints import make_route
    from agvsmc.sim import Disturbance

    rel = {"r": 0.826, "l": 1.137, "J": 0.827, "M": 0.938, "m": 0.972, "J_z": 1.186,
           "k_T": 1.025, "k_R": 0.904, "k_e": 0.897}  # fmt: skip
    plant = dataclasses.replace(P, **{k: v * getattr(P, k) for k, v in rel.items()})
    ref = make_route("l-turn")
    run = RunConfig(
        reference=ref,
        rate_hz=100.0,
        duration=ref.end_time + 2.0,
        effects=PlantEffects(slip=Slip(mu=0.3)),
        disturbance=Disturbance("constant", 0.1),
        sensors=Sensors.default(),
    )

    def metric(config: RunConfig, name: str) -> float:  # the compiled engine, this vehicle
        res = run_vehicles(
            config, np.zeros((1, 3)), np.array([plant.physical]), np.zeros(1, dtype=np.int64)
        )
        return float(res.metric_table[0, METRIC_NAMES.index(name)])

    exact = dataclasses.replace(run, sensors=Sensors())
    assert metric(exact, "position_error_late_max") < 1e-3
    gated = metric(run, "moving_error_max")
    loose = metric(
        dataclasses.replace(run, estimator=EstimatorTuning(slip_turn=0.0)), "moving_error_max"
    )
    assert gated < 0.1 < 1.0 < loose


def test_the_gate_s_share_of_the_gyro_s_turn_is_the_heading_scale_it_forgives():
    """A fast turn on the spot (the gyro 10 rad/s, 100 Hz, no fixes) with encoders that
    count q of it: within the share (q = 0.85: 15 % < slip_turn = 0.2) the heading
    estimate is the one without the gate, to the bit; beyond it (q = 0.6) each sample's
    encoder turn is raised towards the gyro's but never past the gyro's less the share,
    so after 1 s the estimate lies between the encoders' 6 rad and 10 (1 - 0.2) = 8 rad
    (below that by what the gyro-bias estimate takes of the difference)."""
    from agvsmc.sensing import Estimator, Measurements

    sensors = Sensors(exact=False, gyro=True, gyro_noise=0.0, pose=False)
    T, w = 0.01, 10.0
    for q in (0.85, 0.6):
        wheel = q * w * P.l / (2.0 * P.r)  # each wheel's rate for q w of encoder turn
        got = []
        for share in (0.2, 0.0):
            est = Estimator(sensors, rate_hz=100.0, tuning=EstimatorTuning(slip_turn=share))
            for k in range(101):
                phi = wheel * k * T
                m = Measurements(-phi, phi, w if k else 0.0, math.nan, math.nan, False, 0, 0, 0, 0)
                out = est.update(k * T, m, (-6.0, 6.0))
            got.append(out.theta)
        gated, plain = got
        assert plain == pytest.approx(q * w, rel=2e-2)
        if q > 0.8:
            assert gated == plain
        else:
            assert plain + 0.5 < gated < w * (1 - 0.2)
