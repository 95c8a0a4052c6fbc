"""Sensors and the state estimator: the Kalman filter against a textbook one, the Riccati
solution, exact sensors reproduce the exact-state loop, latency by replay, every path
(simulate, the objects, the batch engine) the same, and bad parameters."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from agvsmc import ParameterError, make_trajectory, simulate
from agvsmc.control import Gains
from agvsmc.plant import VehicleParams
from agvsmc.sensing import Estimator, EstimatorTuning, Measurements, Sensors, parse_sensors
from agvsmc.sensing.estimator import channel_filters, kalman_gain

VEHICLE = VehicleParams()
ALL = Sensors(exact=False, gyro=True, current=True, current_step=0.001)


def _channel_run(sensors, n, rng):
    """A linear run of both channels (the filter's own model, a load on the disturbance
    states) and the sensor readings it gives."""
    (phi_v, gam_v, H_v, K_v, P_v, Q_v, R_v), (phi_a, gam_a, H_a, K_a, P_a, Q_a, R_a) = (
        channel_filters(sensors, VEHICLE, 1000.0, EstimatorTuning())
    )
    xv = np.zeros(4)
    xa = np.zeros(phi_a.shape[0])
    xv[3], xa[3] = -0.4, 0.1  # a load: voltage-like disturbances on both channels
    if sensors.gyro:
        xa[4] = 0.02  # gyro bias
    us, ys = [], []
    for k in range(n):
        if k:
            u = rng.uniform(-8, 8, size=2)
            xv = phi_v @ xv + gam_v * (u[0] + u[1])
            xa = phi_a @ xa + gam_a * (u[1] - u[0])
        else:
            u = np.zeros(2)
        yv = H_v @ xv + rng.standard_normal(len(R_v)) * np.sqrt(np.diag(R_v))
        ya = H_a @ xa + rng.standard_normal(len(R_a)) * np.sqrt(np.diag(R_a))
        if k == 0:  # the encoders count from their first reading
            yv[0] = ya[0] = 0.0
        us.append(u)
        ys.append((yv, ya))
    return (phi_v, gam_v, H_v, K_v, P_v, Q_v, R_v), (phi_a, gam_a, H_a, K_a, P_a, Q_a, R_a), us, ys


def _readings(sensors, yv, ya):
    """The sensors' readings of the channel measurements (``s``, ``psi``, gyro, torques)."""
    r, l = VEHICLE.r, VEHICLE.l
    s, psi = yv[0], ya[0]
    gyro = ya[1] if sensors.gyro else math.nan
    tl = tr = math.nan
    if sensors.current:
        t_sum, t_diff = yv[1], ya[-1]
        tl, tr = 0.5 * (t_sum - t_diff), 0.5 * (t_sum + t_diff)
    return Measurements(
        (s - 0.5 * l * psi) / r,
        (s + 0.5 * l * psi) / r,
        float(gyro),
        float(tl),
        float(tr),
        False,
        0,
        0.0,
        0.0,
        0.0,
    )


@pytest.mark.parametrize("sensors", [Sensors(exact=False), ALL], ids=["encoders", "all"])
def test_the_channel_filters_are_the_textbook_kalman_filter(sensors):
    rng = np.random.default_rng(3)
    speed, att, us, ys = _channel_run(sensors, 400, rng)
    est = Estimator(sensors, vehicle=VEHICLE)
    # the textbook filter (Simon, Optimal State Estimation, 5.1), started in steady state
    books = []
    for phi, gam, H, _, P, Q, R in (speed, att):
        books.append([np.zeros(len(gam)), P.copy(), phi, gam, H, Q, R])
    books[1][0][0] = 0.0
    worst = 0.0
    for k, (u, (yv, ya)) in enumerate(zip(us, ys)):
        out = est.update(k * 1e-3, _readings(sensors, yv, ya), tuple(u))
        for book, y, inp in ((books[0], yv, u[0] + u[1]), (books[1], ya, u[1] - u[0])):
            x, P, phi, gam, H, Q, R = book
            if k:
                x = phi @ x + gam * inp
                P = phi @ P @ phi.T + Q
            Kk = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            if k:
                x = x + Kk @ (y - H @ x)
            book[0] = x
            book[1] = (np.eye(len(x)) - Kk @ H) @ P
        worst = max(
            worst,
            abs(out.v - books[0][0][1]),
            abs(out.dv_dt - books[0][0][2]),
            abs(out.omega - books[1][0][1]),
            abs(out.domega_dt - books[1][0][2]),
            abs(out.theta - books[1][0][0]),
        )
    assert worst <= 1e-12
    # the disturbance is estimated, within 4 standard deviations of the filter's own
    _, _, H, K, P = speed[:5]
    std = math.sqrt(((np.eye(4) - K @ H) @ P)[3, 3])
    assert abs(books[0][0][3] + 0.4) <= 4.0 * std


def test_the_steady_state_covariance_is_the_riccati_solution():
    (phi, _, H, K, P, Q, R), _ = channel_filters(ALL, VEHICLE, 1000.0, EstimatorTuning())
    Pk = np.eye(4) * 1e-6
    for _ in range(20000):  # the textbook recursion of the prior covariance
        Pk = phi @ (Pk - Pk @ H.T @ np.linalg.inv(H @ Pk @ H.T + R) @ H @ Pk) @ phi.T + Q
    np.testing.assert_allclose(Pk, P, rtol=1e-6, atol=1e-30)
    Kr, Pr = kalman_gain(phi, H, Q, R)
    np.testing.assert_array_equal(K, Kr)
    # and it solves the Riccati equation
    S = H @ P @ H.T + R
    np.testing.assert_allclose(
        phi @ (P - P @ H.T @ np.linalg.solve(S, H @ P)) @ phi.T + Q, P, rtol=1e-9, atol=1e-30
    )


@pytest.mark.parametrize("rate", [1000.0, 100.0])
def test_exact_readings_reproduce_the_exact_state_loop(rate):
    ref = make_trajectory("sine")
    perfect = Sensors(
        exact=False,
        encoder_counts=math.inf,
        gyro=True,
        gyro_noise=0.0,
        current=True,
        current_noise=0.0,
    )
    # the same gains for both (the rule's default would cap them for a measured state)
    gains = Gains.from_rule(rate)
    a = simulate(ref, duration=5.0, rate_hz=rate, gains=gains)
    b = simulate(ref, duration=5.0, rate_hz=rate, sensors=perfect, gains=gains)
    for name in ("x", "y", "theta", "v", "omega", "e_x", "e_y"):
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= 1e-9, name
    for name in (
        "position_error_late_max",
        "position_error_rms",
        "chattering_left",
        "peak_voltage",
    ):
        assert b.metrics[name] == pytest.approx(a.metrics[name], rel=1e-9), name
    # the discrete design divides by the input column of one sample, so the voltages carry
    # the estimate's rounding (1e-12 m) amplified: 1e-7 V at 1 kHz
    assert np.max(np.abs(a.u_left - b.u_left)) <= 1e-6
    for hat, true in (("x_hat", "x"), ("y_hat", "y"), ("v_hat", "v")):
        assert np.max(np.abs(getattr(b, hat) - getattr(b, true))) <= 1e-9, hat


def _fix_sequence(delay):
    """An estimator fed a fixed measurement sequence with one pose fix taken at sample 30,
    delivered ``delay`` samples later."""
    sensors = Sensors(exact=False, gyro=True, pose=True, pose_latency=0.01)
    est = Estimator(sensors, vehicle=VEHICLE)
    rng = np.random.default_rng(5)
    out = []
    for k in range(60):
        phi = 0.002 * k * k
        fix = k == 30 + delay
        m = Measurements(
            phi + 0.01 * rng.standard_normal(),
            phi + 0.3 + 0.01 * rng.standard_normal(),
            0.1 * rng.standard_normal(),
            math.nan,
            math.nan,
            fix,
            30 if fix else 0,
            0.12,
            -0.05,
            0.07,
        )
        out.append(est.update(k * 1e-3, m, (3.0, 4.0)))
    return np.array(out)


def test_a_delayed_fix_gives_the_estimate_of_an_undelayed_one_replayed():
    late, now = _fix_sequence(7), _fix_sequence(0)
    np.testing.assert_allclose(late[37:], now[37:], rtol=0, atol=1e-12)
    assert np.array_equal(late[:30], now[:30])
    assert np.max(np.abs(late[30:37] - now[30:37])) > 1e-4  # before it arrives it is not known


def test_every_path_runs_the_same_estimator():
    from agvsmc.control import SMCController
    from agvsmc.plant import DiscretePlant, State
    from agvsmc.plant.discrete import distance_step, plant_step
    from agvsmc.sensing.sensors import SensorSpec, fix_slots, measure
    from agvsmc.sim import run_vehicles, RunConfig

    ref = make_trajectory("sine")
    sensors = Sensors.default()
    r = simulate(ref, duration=1.0, sensors=sensors, seed=11)
    # the objects in a real-time loop, with the sensor model of the simulator
    ctrl = SMCController(ref, sensors=sensors)  # designed for the estimate, as the run's
    est = Estimator(sensors)
    plant = DiscretePlant.from_params(VEHICLE, 1e-3)
    spec = SensorSpec.of(sensors, 1e-3)
    pending = np.zeros((fix_slots(spec) + 1, 5))
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s, u, us = 0.0, (0.0, 0.0), []
    saved = np.random.get_state()
    np.random.seed(11)
    try:
        for k in range(1001):
            m = measure(
                spec,
                k,
                x,
                0.0,
                s,
                VEHICLE.r,
                VEHICLE.l,
                VEHICLE.S_v,
                VEHICLE.S_theta,
                0.0,
                0.0,
                pending,
                len(pending) - 1,
                True,
            )
            u = ctrl.step(k * 1e-3, est.update(k * 1e-3, m, u))
            us.append(u)
            s += distance_step(plant, x, *u)
            x = plant_step(plant, x, *u)
    finally:
        np.random.set_state(saved)
    us = np.array(us)
    assert np.max(np.abs(us[:, 0] - r.u_left)) <= 1e-12
    assert np.max(np.abs(us[:, 1] - r.u_right)) <= 1e-12
    # the batch engine, compiled, on any number of threads
    config = RunConfig(reference=ref, duration=1.0, sensors=sensors, runs=3)
    params = np.tile(np.asarray(VEHICLE.physical), (3, 1))
    seeds = np.array([11, 12, 13])
    poses = np.zeros((3, 3))
    one = run_vehicles(config, poses, params, seeds, record=3, decimate=1, threads=1, chunk=1)
    two = run_vehicles(config, poses, params, seeds, record=3, decimate=1, threads=2, chunk=1)
    assert np.array_equal(one.data, two.data)
    assert np.array_equal(one.metric_table, two.metric_table, equal_nan=True)
    assert np.max(np.abs(one.data[0] - r.data[0])) <= 1e-12
    assert np.max(np.abs(one.data[1] - one.data[0])) > 1e-6  # its own noise stream


def test_fine_encoders_quantise_to_the_same_bits_in_python_and_compiled():
    # the count x / step beyond int64 (encoders=1e19) or beyond the float range
    # (encoders=1e308): the compiled floor was an int64 and wrapped, Python's overflowed
    from agvsmc import _jit
    from agvsmc.sensing.sensors import _quantise

    fast = _jit.compiled_twin(_quantise)
    for counts in (4096.0, 2.0**32, 1e19, 1e300, 1e308):
        step = 2.0 * math.pi / counts
        for x in (0.0, 3.0, -3.0, 30.0, 1e6, -1e6, 2.0**52 * step, 2.0**63 * step, 1e300):
            q = x / step + 0.5
            expected = step * math.floor(q) if math.isfinite(q) else x  # the exact count
            assert _quantise(x, step) == expected, (counts, x)
            assert fast(x, step) == expected, (counts, x)
    assert _quantise(30.0, 2.0 * math.pi / 1e19) == 29.999999999999996
    assert _quantise(30.0, 2.0 * math.pi / 1e308) == 30.0  # finer than the float: unchanged


@pytest.mark.parametrize("counts", [1e19, 1e308])
def test_fine_encoders_run_the_same_in_simulate_and_the_batch_engine(counts):
    from agvsmc.sim import RunConfig, run_vehicles

    ref = make_trajectory("sine")
    sensors = Sensors(exact=False, encoder_counts=counts)
    r = simulate(ref, duration=1.0, sensors=sensors, seed=11)
    config = RunConfig(reference=ref, duration=1.0, sensors=sensors, runs=1)
    batch = run_vehicles(
        config,
        np.zeros((1, 3)),
        np.asarray(VEHICLE.physical)[None, :],
        np.array([11]),
        record=1,
        decimate=1,
        threads=1,
        chunk=1,
    )
    assert np.array_equal(batch.data[0], r.data[0])
    exact = simulate(
        ref, duration=1.0, sensors=Sensors(exact=False, encoder_counts=math.inf), seed=11
    )
    assert np.max(np.abs(r.data[0] - exact.data[0])) < 1e-7  # as fine as no quantisation


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(encoder_counts=0), "sensors: encoder_counts must be >= 1 (inf admitted), got 0"),
        (dict(encoder_counts=-10), "sensors: encoder_counts must be >= 1 (inf admitted), got -10"),
        (dict(gyro_noise=-1e-3), "sensors: gyro_noise must be in [0, 1e+06], got -0.001"),
        (
            dict(pose_position_noise=-0.01),
            "sensors: pose_position_noise must be in [0, 1e+06], got -0.01",
        ),
        (dict(current_noise=math.nan), "sensors: current_noise must be finite, got nan"),
        (dict(pose_rate=0), "sensors: pose_rate must be in (0, 1e+06], got 0"),
    ],
)
def test_bad_sensor_parameters_are_named(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        Sensors(exact=False, **kwargs)
    assert str(exc.value) == message


def test_sensors_that_do_not_fit_the_run_are_named():
    ref = make_trajectory("sine")
    with pytest.raises(ParameterError) as exc:
        simulate(ref, rate_hz=100.0, sensors=Sensors(exact=False, pose=True, pose_rate=200.0))
    assert str(exc.value) == ("sensors: pose_rate 200 Hz must be at most the control rate 100 Hz")
    with pytest.raises(ParameterError) as exc:
        simulate(ref, duration=0.5, sensors=Sensors(exact=False, pose=True, pose_latency=0.5))
    assert str(exc.value) == "sensors: pose_latency 0.5 s must be shorter than the run (0.5 s)"
    from agvsmc.sim import Noise

    with pytest.raises(ParameterError) as exc:
        simulate(ref, duration=0.5, sensors=Sensors.default(), noise=Noise(speed=0.1))
    assert str(exc.value).startswith("noise: the measured-state noises")


@pytest.mark.parametrize(
    "text,expected",
    [
        ("exact", Sensors()),
        ("default", Sensors.default()),
        ("encoders=1024", Sensors(exact=False, encoder_counts=1024)),
        (
            "encoders=inf,gyro=0.01:0.002",
            Sensors(
                exact=False, encoder_counts=math.inf, gyro=True, gyro_noise=0.01, gyro_bias=0.002
            ),
        ),
        ("encoders=4096,gyro=0.005,pose=20:0.01:0.5:0.02", Sensors.default()),
        ("pose=10:0.02", Sensors(exact=False, pose=True, pose_rate=10, pose_position_noise=0.02)),
        (
            "current=0.02:0.001",
            Sensors(exact=False, current=True, current_noise=0.02, current_step=0.001),
        ),
    ],
)
def test_the_command_line_form(text, expected):
    assert parse_sensors(text) == expected
    assert parse_sensors(expected.describe()) == expected


@pytest.mark.parametrize(
    "text,message",
    [
        (
            "",
            "sensors: expected exact, default or a list of encoders=COUNTS, gyro=NOISE[:BIAS], "
            "current=NOISE[:STEP], pose=RATE[:POSITION[:HEADING_DEG[:LATENCY]]]; got ''",
        ),
        (
            "lidar=1",
            "sensors: expected exact, default or a list of encoders=COUNTS, "
            "gyro=NOISE[:BIAS], current=NOISE[:STEP], "
            "pose=RATE[:POSITION[:HEADING_DEG[:LATENCY]]]; got 'lidar=1'",
        ),
        ("gyro=0.1,gyro=0.2", "sensors: gyro given twice"),
        ("gyro=abc", "sensors: gyro: expected a number, got 'abc'"),
        (
            "pose=20:0.01:0.5:0.02:9",
            "sensors: pose: expected "
            "pose=RATE[:POSITION[:HEADING_DEG[:LATENCY]]], got "
            "'pose=20:0.01:0.5:0.02:9'",
        ),
        ("encoders=0", "sensors: encoder_counts must be >= 1 (inf admitted), got 0"),
    ],
)
def test_malformed_command_line_forms_are_named(text, message):
    with pytest.raises(ParameterError) as exc:
        parse_sensors(text)
    assert str(exc.value) == message


BIG = Measurements(1e308, 0.0, 0.0, 0.0, 0.0, False, 0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "measurements,voltages,message",
    [
        (None, (1e308, 1e308), "estimator: u_left must be in [-1e+09, 1e+09], got 1e+308"),
        (None, (0.0, -2e9), "estimator: u_right must be in [-1e+09, 1e+09], got -2e+09"),
        (
            BIG._replace(phi_left=0.0, fix="yes"),
            (0.0, 0.0),
            "estimator: measurements: fix must be True or False, got 'yes'",
        ),
        (None, None, "estimator: applied_voltages must be (u_left, u_right), got None"),
        (
            None,
            (1.0, 2.0, 3.0),
            ("estimator: applied_voltages must be (u_left, u_right), got 3 values"),
        ),
        (None, "12", "estimator: applied_voltages must be (u_left, u_right), got '12'"),
    ],
)
def test_the_estimator_refuses_a_non_physical_input_and_stays_as_it_was(
    measurements, voltages, message
):
    sensors = Sensors(exact=False, gyro=True, current=True, pose=True)
    zero = Measurements(0.0, 0.0, 0.0, 0.0, 0.0, False, 0, 0.0, 0.0, 0.0)
    moving = zero._replace(phi_left=0.01, phi_right=0.012, gyro=0.1, fix=True, fix_k=1, fix_x=0.001)
    est, clean = Estimator(sensors), Estimator(sensors)
    for e in (est, clean):
        e.update(0.0, zero, (0.0, 0.0))
    before = (copy.deepcopy(est._memory), est._k, est._t)
    with pytest.raises(ParameterError) as exc:
        est.update(1e-3, zero if measurements is None else measurements, voltages)
    assert str(exc.value) == message
    assert (est._memory, est._k, est._t) == before
    # the next valid sample gives what it gives without the refused call
    got = est.update(1e-3, moving, (3.0, 4.0))
    assert got == clean.update(1e-3, moving, (3.0, 4.0))
    assert all(math.isfinite(v) for v in got)


def test_the_estimator_takes_readings_up_to_the_bound():
    from agvsmc.sensing.estimator import MAX_READING

    B = MAX_READING
    est = Estimator(Sensors(exact=False, gyro=True, current=True, pose=True), x0=(B, -B, B))
    m = Measurements(B, -B, B, -B, B, False, 0, B, -B, B)
    for k in range(2000):
        sign = (-1) ** k
        out = est.update(
            k * 1e-3,
            m._replace(phi_left=sign * B, gyro=-sign * B, fix=k % 50 == 1, fix_k=k),
            (sign * B, -B),
        )
    assert all(math.isfinite(v) for v in out)
    with pytest.raises(ParameterError) as exc:
        Estimator(Sensors(exact=False), x0=(0.0, 2e9, 0.0))
    assert str(exc.value) == "estimator: x0.Y must be in [-1e+09, 1e+09], got 2e+09"


def test_the_estimator_object_refuses_what_it_cannot_use():
    est = Estimator(Sensors(exact=False, pose=True))
    zero = Measurements(0.0, 0.0, math.nan, math.nan, math.nan, False, 0, 0.0, 0.0, 0.0)
    est.update(0.0, zero, (0.0, 0.0))
    with pytest.raises(ParameterError) as exc:
        est.update(0.0, zero, (0.0, 0.0))
    assert str(exc.value) == (
        "estimator: t = 0 s must be after the last update at 0 s by one sample (0.001 s) "
        "or, a skipped sample, by at most 1 s (reset() to start again)"
    )
    with pytest.raises(ParameterError) as exc:
        est.update(1.002, zero, (0.0, 0.0))
    assert str(exc.value).startswith("estimator: t = 1.002 s must be after the last update")
    with pytest.raises(ParameterError) as exc:
        est.update(0.001, zero, (math.nan, 0.0))
    assert str(exc.value) == "estimator: u_left must be finite, got nan"
    with pytest.raises(ParameterError) as exc:
        Estimator(Sensors())
    assert str(exc.value) == "estimator: the sensors are exact; there is nothing to estimate"


def test_the_run_records_the_estimate_and_the_configuration_round_trips():
    from agvsmc.sim import RunConfig

    ref = make_trajectory("sine")
    r = simulate(ref, duration=2.0, sensors=Sensors.default(), seed=4)
    err = np.hypot(r.x_hat - r.x, r.y_hat - r.y)
    assert 1e-5 < np.max(err) < 0.05  # fixes of 10 mm noise: an estimate, not the truth
    config = RunConfig.from_dict(r.config, reference=None)
    assert config.sensors == Sensors.default()
    assert config.estimator == EstimatorTuning()
    again = simulate(ref, duration=2.0, sensors=config.sensors, seed=4)
    assert np.array_equal(again.data, r.data)
    assert RunConfig.from_dict({**r.config, "sensors": "default"}).sensors == Sensors.default()


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--sensors", "encoders=0"], "sensors: encoder_counts must be >= 1 (inf admitted), got 0"),
        (["--sensors", "gyro=-1"], "sensors: gyro_noise must be in [0, 1e+06], got -1"),
        (
            ["--sensors", "pose=2000"],
            "sensors: pose_rate 2000 Hz must be at most the control rate 1000 Hz",
        ),
        (
            ["--sensors", "pose=20:0.01:0.5:0.8", "--duration", "0.5"],
            "sensors: pose_latency 0.8 s must be shorter than the run (0.5 s)",
        ),
        (["--sensors", "pose=20:0.01:0.5:30"], "sensors: pose_latency must be in [0, 1], got 30"),
        (
            ["--sensors", "encoders=1e-300"],
            "sensors: encoder_counts must be >= 1 (inf admitted), got 1e-300",
        ),
        (
            ["--estimator", "odometry_noise=0.1"],
            "estimator: the sensors are exact (the controller sees the true state), so no "
            "estimator runs; choose sensors (--sensors) or leave the estimator's tuning alone",
        ),
        (
            ["--sensors", "sonar=1"],
            "sensors: expected exact, default or a list of "
            "encoders=COUNTS, gyro=NOISE[:BIAS], current=NOISE[:STEP], "
            "pose=RATE[:POSITION[:HEADING_DEG[:LATENCY]]]; got 'sonar=1'",
        ),
        (
            ["--sensors", "default", "--estimator", "method=raw2"],
            "estimator: method must be one of kalman, raw, got 'raw2'",
        ),
        (
            ["--sensors", "default", "--estimator", "q=1"],
            "estimator: unknown key 'q'; its keys are method, disturbance_noise, bias_noise, "
            "odometry_noise, heading_noise, initial_position_std, initial_heading_std, "
            "distance_scale_std, heading_scale_std, slip_turn",
        ),
        (
            ["--estimator", "method=kalman"],
            "estimator: the sensors are exact (the controller sees the true state), so no "
            "estimator runs; choose sensors (--sensors) or leave the estimator's tuning alone",
        ),
        (["--sensors", "default,"], "sensors: default stands alone, not in a list; got 'default,'"),
        (
            ["--sensors", "encoders=1e400"],
            "sensors: encoders: 1e400 is beyond the range of a "
            "float (write inf for no quantisation)",
        ),
        (
            ["--sensors", "pose=20:0.01:-1"],
            "sensors: pose: the heading noise must be in [0, 1e+06] degrees, got -1",
        ),
        (
            ["--sensors", "default", "--noise", "speed=0.1"],
            "noise: the measured-state noises (position ... yaw_acceleration) apply to exact "
            "sensors; with sensors the sensors' own noises apply",
        ),
    ],
)
def test_bad_sensor_options_are_one_line_exit_2_and_write_nothing(cli, tmp_path, argv, message):
    out = tmp_path / "o"
    code, stdout, err = cli("simulate", "--trajectory", "sine", *argv, "--out", out)
    assert (code, stdout, err) == (2, "", f"agvsmc: error: {message}\n")
    assert not out.exists()


def test_simulate_and_montecarlo_take_sensors_from_options_and_files(cli, tmp_path):
    import json

    import pandas as pd

    code, _, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--duration",
        "2",
        "--sensors",
        "default",
        "--out",
        tmp_path / "a",
        "--quiet",
    )
    assert code == 0  # (a 2 s run is mostly the transient from rest: maybe a warning)
    frame = pd.read_csv(tmp_path / "a" / "timeseries.csv")
    assert list(frame.columns[-5:]) == ["x_hat", "y_hat", "theta_hat", "v_hat", "omega_hat"]
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["config"]["sensors"] == Sensors.default().as_dict()
    # a TOML [sensors] table, the command-line form in a file, and a rerun of the summary
    (tmp_path / "run.toml").write_text('duration = 2.0\nsensors = "default"\n')
    code, _, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--config",
        tmp_path / "run.toml",
        "--out",
        tmp_path / "b",
        "--quiet",
    )
    assert code == 0
    code, _, err = cli(
        "simulate", "--config", tmp_path / "a" / "summary.json", "--out", tmp_path / "c", "--quiet"
    )
    assert code == 0
    # a rerun with exact sensors drops a stored tuning that only the estimator used
    code, _, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--duration",
        "1",
        "--sensors",
        "default",
        "--estimator",
        "method=raw",
        "--out",
        tmp_path / "r",
        "--quiet",
    )
    code, _, err = cli(
        "simulate",
        "--config",
        tmp_path / "r" / "summary.json",
        "--sensors",
        "exact",
        "--out",
        tmp_path / "e",
        "--quiet",
    )
    assert (
        code == 0
        and "estimator" not in json.loads((tmp_path / "e" / "summary.json").read_text())["config"]
    )
    for d in ("b", "c"):
        again = pd.read_csv(tmp_path / d / "timeseries.csv")
        pd.testing.assert_frame_equal(again, frame)
    code, _, err = cli(
        "montecarlo",
        "--trajectory",
        "sine",
        "--runs",
        "4",
        "--duration",
        "1",
        "--sensors",
        "encoders=1024,gyro=0.01",
        "--uncertainty",
        "0.05",
        "--out",
        tmp_path / "m",
        "--quiet",
    )
    assert code == 0  # (a 1 s run is all transient: a warning that the path was lost)
    runs = pd.read_parquet(tmp_path / "m" / "runs.parquet")
    assert len(runs) == 4 and runs["position_error_late_rms"].notna().all()


def test_the_controllers_disturbance_estimate_is_the_estimators():
    """With the estimator in the loop, the robust SMC's one-sample disturbance of s3 is the
    estimator's disturbance state through the same input column plus the filter's
    correction: ``c0 (Gamma_v d + dv) + (Gamma_a d + da)`` (docs/estimation.md). On
    inner-loop setpoints, where ``v_d`` does not move with the estimated position."""
    from agvsmc import Setpoint
    from agvsmc.control import SMCController
    from agvsmc.plant import DiscretePlant, State
    from agvsmc.plant.discrete import distance_step, plant_step
    from agvsmc.sensing.sensors import SensorSpec, fix_slots, measure

    ref = Setpoint(v_d=1.0, theta_d=0.5)
    sensors = Sensors(exact=False)
    ctrl = SMCController(ref)  # the robust discrete design
    est = Estimator(sensors)
    d = est.design
    phi = np.array(d.phi_v).reshape(4, 4)
    gam = np.array(d.gam_v)
    plant = DiscretePlant.from_params(VEHICLE, 1e-3)
    spec = SensorSpec.of(sensors, 1e-3)
    pending = np.zeros((fix_slots(spec) + 1, 5))
    load = 0.1  # N m on each wheel: the voltage -k_R T on each motor
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s, u, worst, dist = 0.0, (0.0, 0.0), 0.0, []
    c0 = ctrl.gains.c0
    for k in range(2001):
        before = np.array(est._memory.state[0].xv)
        m = measure(
            spec,
            k,
            x,
            0.0,
            s,
            VEHICLE.r,
            VEHICLE.l,
            VEHICLE.S_v,
            VEHICLE.S_theta,
            load,
            load,
            pending,
            len(pending) - 1,
            True,
        )
        xhat = est.update(k * 1e-3, m, u)
        after = np.array(est._memory.state[0].xv)
        u_prev = u
        u = ctrl.step(k * 1e-3, xhat)
        if k >= 2:
            corr = after - (phi @ before + gam * (u_prev[0] + u_prev[1]))
            expected = c0 * (gam[1] * before[3] + corr[1]) + (gam[2] * before[3] + corr[2])
            worst = max(worst, abs(ctrl.memory.f3 - expected) / (1.0 + abs(expected)))
        dist.append(after[3])
        applied = (u[0] - VEHICLE.k_R * load, u[1] - VEHICLE.k_R * load)
        s += distance_step(plant, x, *applied)
        x = plant_step(plant, x, *applied)
    assert worst <= 1e-9
    # and the estimator's disturbance is the load: -k_R (T_L + T_R) = -0.4 V on u'_1
    assert np.mean(dist[-500:]) == pytest.approx(-2 * VEHICLE.k_R * load, abs=0.02)


@pytest.mark.parametrize("rate", [10.0, 20.0, 50.0, 1000.0])
def test_the_process_noise_is_the_integral_at_every_rate(rate):
    from scipy.integrate import quad_vec
    from scipy.linalg import expm

    from agvsmc.sensing.estimator_design import _process_noise, channel_models

    (A, _, _, _), _ = channel_models(VEHICLE, 1.0 / rate)
    G = np.zeros((4, 1))
    G[3, 0] = 0.3
    T = 1.0 / rate
    ref, _ = quad_vec(
        lambda t: expm(A * t) @ G @ G.T @ expm(A.T * t), 0.0, T, epsrel=1e-12, epsabs=0.0, limit=400
    )
    Q = _process_noise(A, G, T)
    np.testing.assert_allclose(Q, ref, rtol=1e-8, atol=1e-12 * np.max(np.abs(ref)))
    assert np.min(np.linalg.eigvalsh(Q)) >= -1e-12 * np.max(np.abs(Q))


@pytest.mark.parametrize("rate", [10.0, 20.0])
def test_slow_rates_run_with_exact_sensors_and_with_the_estimator(rate):
    ref = make_trajectory("sine")
    exact = simulate(ref, rate_hz=rate, duration=20.0)
    sensed = simulate(ref, rate_hz=rate, duration=20.0, sensors=Sensors(exact=False))
    assert np.isfinite(sensed.metrics["position_error_late_max"])
    assert (
        sensed.metrics["position_error_late_max"]
        < 2.0 * exact.metrics["position_error_late_max"] + 1e-3
    )


def test_infinite_counts_survive_a_summary_and_exact_sensors_take_no_tuning(tmp_path):
    from agvsmc.sim import RunConfig

    perfect = Sensors(exact=False, encoder_counts=math.inf)
    r = simulate(make_trajectory("sine"), duration=1.0, sensors=perfect)
    assert r.config["sensors"]["encoder_counts"] == "inf"
    import json

    again = RunConfig.from_dict(json.loads(json.dumps(r.config)))
    assert again.sensors == perfect
    with pytest.raises(ParameterError) as exc:
        simulate(
            make_trajectory("sine"), duration=1.0, estimator=EstimatorTuning(odometry_noise=0.1)
        )
    assert str(exc.value).startswith("estimator: the sensors are exact")
    with pytest.raises(ParameterError) as exc:
        Sensors(exact=False, pose=True, pose_latency=2.0)
    assert str(exc.value) == "sensors: pose_latency must be in [0, 1], got 2"


def test_a_fix_update_is_the_extended_kalman_update():
    """`_fix_update` against the EKF written out in numpy, its Jacobian by differences of
    the measurement model, the covariance carried from the last fix with the drift
    accumulated since (the heading's moment arms included)."""
    from agvsmc.sensing import estimator_kernel as E

    rng = np.random.default_rng(7)
    design = design_estimator_for_test()
    memory = E.estimator_memory_lists(design.slots)
    state, ring = memory.state[0], memory.ring
    X0 = np.array([1.0, -2.0, 0.3])
    state.start[:] = X0
    c = np.array([0.01, -0.02, 0.004, 0.003, -0.006])
    state.c[:] = c
    state.cs[:] = [math.cos(c[2]), math.sin(c[2])]  # kept with dtheta
    L = rng.standard_normal((5, 5)) * 1e-2
    P = L @ L.T + np.eye(5) * 1e-6
    for i in range(5):
        state.P[i][:] = P[i]
    q_base = rng.uniform(0, 1e-4, size=E.NQ)
    state.q_fix[:] = q_base
    j = 3
    slot = ring[j % design.slots]
    odo = np.array([4.0, 1.5, 0.9])  # X_o, Y_o, psi at the fix's sample
    AB = rng.standard_normal(4) * 0.1  # A, B
    q_slot = q_base + rng.uniform(0, 1e-4, size=E.NQ)
    slot.pose[:] = odo
    slot.ab[:] = AB
    slot.q[:] = q_slot
    fix = Measurements(0.0, 0.0, math.nan, math.nan, math.nan, True, j, 4.3, -0.2, 1.25)

    def h(cc):  # the fix's model: the odometry pose of sample j under the correction cc
        dx, dy = odo[0] - X0[0], odo[1] - X0[1]
        vx = dx + cc[4] * (AB[0] + cc[4] * AB[2])
        vy = dy + cc[4] * (AB[1] + cc[4] * AB[3])
        k, ct, st = 1 + cc[3], math.cos(cc[2]), math.sin(cc[2])
        return np.array(
            [
                X0[0] + cc[0] + k * (ct * vx - st * vy),
                X0[1] + cc[1] + k * (st * vx + ct * vy),
                odo[2] + cc[2] + cc[4] * (odo[2] - X0[2]),
            ]
        )

    H = np.array([(h(c + d) - h(c - d)) / 2e-7 for d in np.eye(5) * 1e-7]).T
    dq = q_slot - q_base
    ct, st, k = math.cos(c[2]), math.sin(c[2]), 1 + c[3]
    R = np.array([[ct, -st], [st, ct]])
    M = np.array([[dq[2], dq[3]], [dq[3], dq[4]]])
    Q = np.zeros((5, 5))
    Q[:2, :2] = np.eye(2) * dq[0] + k * k * R @ M @ R.T
    Q[:2, 2] = Q[2, :2] = k * R @ dq[5:7]
    Q[2, 2] = dq[1]
    Pj = P + Q
    Rm = np.diag([design.r_pos, design.r_pos, design.r_head])
    K = Pj @ H.T @ np.linalg.inv(H @ Pj @ H.T + Rm)
    innov = np.array([fix.fix_x, fix.fix_y, fix.fix_theta]) - h(c)
    E._fix_update(design, state, ring, fix)
    np.testing.assert_allclose(state.c, c + K @ innov, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(state.P, (np.eye(5) - K @ H) @ Pj, rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(state.q_fix, q_slot)
    assert state.cs == [math.cos(state.c[2]), math.sin(state.c[2])]


def test_the_first_fix_is_fused_with_the_tunings_prior():
    """At the start the correction's covariance is the tuning's prior, each variance in its
    own entry and nothing off the diagonal; a fix at the first sample is then the textbook
    EKF update from it (there the odometry is the start pose: H = [I 0], the scale errors
    are not seen and keep their priors)."""
    tuning = EstimatorTuning(
        initial_position_std=0.003,
        initial_heading_std=0.002,
        distance_scale_std=0.01,
        heading_scale_std=0.03,
    )
    sensors = Sensors(exact=False, pose=True, pose_position_noise=0.004, pose_heading_noise=0.001)
    est = Estimator(sensors, tuning=tuning, x0=(1.0, -2.0, 0.3))
    est.update(
        0.0,
        Measurements(0.0, 0.0, math.nan, math.nan, math.nan, True, 0, 1.002, -2.003, 0.301),
        (0.0, 0.0),
    )
    state = est._memory.state[0]
    P0 = np.diag([0.003**2, 0.003**2, 0.002**2, 0.01**2, 0.03**2])
    H = np.hstack([np.eye(3), np.zeros((3, 2))])
    R = np.diag([0.004**2, 0.004**2, 0.001**2])
    K = P0 @ H.T @ np.linalg.inv(H @ P0 @ H.T + R)
    np.testing.assert_allclose(state.c, K @ [0.002, -0.003, 0.001], rtol=1e-10, atol=1e-18)
    np.testing.assert_allclose(state.P, (np.eye(5) - K @ H) @ P0, rtol=1e-10, atol=1e-20)


def _fill(value, a):
    """Every float of the nested lists ``a`` set to ``value``, in place."""
    for i, x in enumerate(a):
        if isinstance(x, list):
            _fill(value, x)
        else:
            a[i] = value


def test_the_start_clears_every_entry_of_the_memory():
    """A memory full of another run's numbers (or garbage) starts as a fresh one, in
    Python (lists) and compiled (numpy records): no field is left out of the start."""
    from agvsmc import _jit
    from agvsmc.sensing.estimator_kernel import (
        SLOT_FIELDS,
        STATE_FIELDS,
        estimator_memory,
        estimator_memory_lists,
        estimator_start,
    )

    design = design_estimator_for_test()
    m = Measurements(0.01, 0.02, 0.1, math.nan, math.nan, True, 0, 0.1, 0.2, 0.3)
    fresh = estimator_memory_lists(design.slots)
    want = estimator_start(design, fresh, 1.0, 2.0, 0.5, m)
    dirty = estimator_memory_lists(design.slots)
    for record in [*dirty.state, *dirty.ring]:
        for field in record:
            _fill(7.0, field)
    assert estimator_start(design, dirty, 1.0, 2.0, 0.5, m) == want
    assert dirty == fresh
    # compiled, on numpy records (the batch engine's design: its nodes an array)
    design = design._replace(
        plant=design.plant._replace(nodes=np.array(design.plant.nodes, dtype=float))
    )
    memory = estimator_memory(design.slots)
    assert (memory.state.shape, len(memory.ring)) == ((1,), design.slots)
    for name, shape in STATE_FIELDS:
        assert memory.state[name].shape == (1, *shape)
        memory.state[name] = 7.0
    for name, shape in SLOT_FIELDS:
        assert memory.ring[name].shape == (design.slots, *shape)
        memory.ring[name] = 7.0
    start = _jit.compiled_twin(estimator_start)
    assert tuple(start(design, memory, 1.0, 2.0, 0.5, m)) == pytest.approx(tuple(want), rel=1e-15)
    for name, _ in STATE_FIELDS:
        np.testing.assert_array_equal(
            memory.state[name][0], getattr(fresh.state[0], name), err_msg=name
        )
    for name, _ in SLOT_FIELDS:
        np.testing.assert_array_equal(
            memory.ring[name], [getattr(slot, name) for slot in fresh.ring], err_msg=name
        )


def test_a_sensor_is_its_model_and_its_estimator_terms_in_three_files():
    """docs/estimation.md, Adding a sensor: the gyro and the current sensors are named in
    the package only by their model (sensing/sensors.py), their noise and rows
    (sensing/estimator_design.py) and their innovations (sensing/estimator_kernel.py),
    besides the studies and the report that run them as cases."""
    import re
    from pathlib import Path

    import agvsmc

    root = Path(agvsmc.__file__).parent
    three = {"sensing/sensors.py", "sensing/estimator_design.py", "sensing/estimator_kernel.py"}
    for pattern in (r"\bgyro", r"torque_(left|right)|current_(noise|step)|\.current\b"):
        found = {
            path.relative_to(root).as_posix()
            for path in root.rglob("*.py")
            if re.search(pattern, path.read_text())
        }
        assert {f for f in found if f.split("/")[0] not in ("studies", "report")} == three, pattern


def design_estimator_for_test():
    from agvsmc.sensing import design_estimator

    return design_estimator(Sensors.default(), VEHICLE, 1000.0)


def _measure_straight(spec, s, omega=0.0):
    """One reading of ``spec`` on a vehicle that went ``s`` m straight ahead, turning at
    ``omega`` rad/s now (no fix, no load)."""
    from agvsmc.plant import State
    from agvsmc.sensing.sensors import measure

    x = State(s, 0.0, 0.0, 0.5, 0.0, omega, 0.0)
    return measure(
        spec, 7, x, 0.0, s, VEHICLE.r, VEHICLE.l, 1.0, 1.0, 0.0, 0.0, np.zeros((2, 5)), 1, True
    )


@pytest.mark.parametrize("counts", [1024.0, 4096.0])
def test_an_encoder_reads_the_nearest_of_its_counts(counts):
    """An encoder of N counts per revolution reads the wheel angle as a whole number of
    2 pi / N rad, the nearest one (written out here with integers)."""
    from agvsmc.sensing.sensors import SensorSpec

    spec = SensorSpec.of(Sensors(exact=False, encoder_counts=counts), 1e-3)
    step = 2 * math.pi / counts
    seen = set()
    for s in np.linspace(0.0, 0.05, 2001):
        phi = s / VEHICLE.r
        got = _measure_straight(spec, s).phi_left
        whole = int(math.floor(phi / step + 0.5))
        assert got == pytest.approx(whole * step, abs=1e-12)
        assert abs(got - phi) <= step / 2 + 1e-12
        seen.add(whole)
    # 0.05 m of wheel travel is 0.05 / r rad: every count from 0 to the nearest to it
    assert seen == set(range(int(math.floor(0.05 / VEHICLE.r / step + 0.5)) + 1))


def test_the_gyro_noise_per_sample_is_its_density_over_the_root_of_the_period():
    from agvsmc.sensing.sensors import SensorSpec

    density, rate = 0.005, 400.0
    spec = SensorSpec.of(Sensors(exact=False, gyro=True, gyro_noise=density), 1.0 / rate)
    np.random.seed(11)
    noise = np.array([_measure_straight(spec, 0.1, omega=0.3).gyro - 0.3 for _ in range(20000)])
    expected = density * math.sqrt(rate)  # sigma / sqrt(T) = 0.1 rad/s
    assert abs(noise.mean()) < 4 * expected / math.sqrt(noise.size)
    # the sample std of 20,000 normal draws is within 2 % of sigma (about 4 standard errors)
    assert noise.std() == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize(
    "rate, pose_rate, latency", [(100.0, 20.0, 0.02), (1000.0, 50.0, 0.035), (200.0, 200.0, 0.0)]
)
def test_a_pose_fix_arrives_its_latency_late_with_the_pose_it_was_taken_at(
    rate, pose_rate, latency
):
    """Fixes taken every rate / pose_rate samples, each delivered round(latency * rate)
    samples later (counted here by hand) with the true pose of the sample it was taken
    at (no noise): no sample early, none late."""
    from agvsmc.plant import State
    from agvsmc.sensing.sensors import SensorSpec, fix_slots, measure

    sensors = Sensors(
        exact=False,
        pose=True,
        pose_rate=pose_rate,
        pose_latency=latency,
        pose_position_noise=0.0,
        pose_heading_noise=0.0,
    )
    spec = SensorSpec.of(sensors, 1.0 / rate)
    every, late = round(rate / pose_rate), round(latency * rate)
    pending = np.zeros((fix_slots(spec) + 1, 5))
    poses = {}
    for k in range(200):
        x = State(0.01 * k, -0.002 * k, 0.001 * k, 0.5, 0.0, 0.1, 0.0)
        poses[k] = (x.X, x.Y, x.theta)
        m = measure(
            spec,
            k,
            x,
            0.0,
            0.01 * k,
            VEHICLE.r,
            VEHICLE.l,
            1.0,
            1.0,
            0.0,
            0.0,
            pending,
            len(pending) - 1,
            True,
        )
        taken = k - late
        due = taken >= 0 and taken % every == 0
        assert m.fix == due, k
        if due:
            assert m.fix_k == taken
            assert (m.fix_x, m.fix_y, m.fix_theta) == pytest.approx(poses[taken], abs=1e-15)


def test_the_estimator_learns_a_wheel_radius_error_between_sparse_fixes():
    """A true wheel radius 2 % over the nominal, pose fixes at 1 Hz: dead reckoning with
    the nominal radius drifts 2 % of the distance between two fixes (about 24 mm at the
    sine's 1.2 m/s), which an estimator without its scale state shows; with it the late
    estimate stays within a quarter of that drift."""
    from agvsmc.plant import VehicleParams

    true = VehicleParams(r=VEHICLE.r * 1.02)
    sensors = Sensors(
        exact=False,
        encoder_counts=4096.0,
        gyro=True,
        pose=True,
        pose_rate=1.0,
        pose_position_noise=0.002,
        pose_latency=0.0,
    )
    errors, speed = {}, {}
    for scale in (0.02, 0.0):
        res = simulate(
            make_trajectory("sine"),
            rate_hz=200.0,
            duration=40.0,
            plant=true,
            sensors=sensors,
            estimator=EstimatorTuning(distance_scale_std=scale),
            seed=1,
        )
        late = res.t > 20.0
        errors[scale] = np.hypot(res.x_hat - res.x, res.y_hat - res.y)[late].max()
        speed[scale] = np.abs(res.v_hat - res.v)[late].mean()
        v_mean = float(np.mean(res.v[late]))
    drift = 0.02 * v_mean * 1.0  # per fix interval, m (and the speed's error, m/s)
    assert errors[0.0] > drift  # the scenario needs the scale state
    assert errors[0.02] < 0.25 * drift
    # the speed it gives the controller: 2 % off without the scale, corrected with it
    assert speed[0.0] == pytest.approx(drift, rel=0.1)
    assert speed[0.02] < 0.1 * drift
