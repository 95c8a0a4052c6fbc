"""Start, arrive, park and hold (docs/controller.md, "Parking"; docs/paths.md, stops).

The rest equilibrium of the closed loop at a route's goal: its linearisation (the lateral
offset neutral, every other mode inside the unit circle; the surfaces' poles in closed
form), perturbations at rest, long holds in the compiled engine (the growing mode and the
spin it ended in), dwells, reverse docking, every registered controller, the start from
rest, the route's default duration and the route metrics.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agvsmc import VehicleParams, run_batch, run_montecarlo, simulate
from agvsmc.control import CONTROLLERS, Gains, make_controller
from agvsmc.laws.classic import ExponentialLaw
from agvsmc.paths import from_waypoints, make_route, route_from_csv
from agvsmc.sensing import Sensors
from agvsmc.sim.config import Disturbance, RunConfig, Uncertainty
from agvsmc.sim.metrics import (
    ARRIVAL_HEADING_BAND,
    ARRIVAL_POSITION_BAND,
    METRIC_NAMES,
    MOVING_WINDOW_START,
    N_ACC,
    PARKED_SPEED_DELAY,
    metrics_path,
    metrics_result,
    metrics_start,
    metrics_step,
)
from agvsmc.studies.parking import rest_modes

DATA = __import__("pathlib").Path(__file__).parent / "data"
DEG = math.pi / 180.0
LOAD = 0.1  # N m per wheel: the holding voltage is k_R * LOAD on each motor
#: The SMC designs with a linearisation at rest (a switching term's sgn has none).
SMOOTH_SMC = ("discrete", "discrete-nominal", "continuous", "continuous-eso")


def _dock():
    return route_from_csv(DATA / "dock.csv")


# ------------------------------------------------------------ the linearisation at rest


@pytest.mark.parametrize(
    "name,rate",
    [
        (n, r)
        for n in SMOOTH_SMC
        for r in (20.0, 50.0, 100.0, 1000.0, 10000.0)
        if n.startswith("discrete") or r >= 100.0
    ],
)
def test_the_rest_equilibrium_is_stable_at_every_rate(name, rate):
    """At a route's goal every mode of the sampled loop lies inside the unit circle except
    the lateral offset, which no smooth feedback can move at rest (its eigenvalue is exactly
    1 and its eigenvector the lateral position): the growing mode at rest is gone. (The
    continuous designs, the paper's law emulated, fail below 100 Hz while moving as well:
    docs/discrete.md.)"""
    m = rest_modes(make_controller(name, _dock(), rate_hz=rate))
    assert abs(m.eigenvalues[m.lateral] - 1.0) < 1e-9
    v = m.eigenvectors[:, m.lateral]
    heading = math.pi / 2  # the dock heading: the lateral direction is -x
    lateral = np.zeros(len(v))
    lateral[0], lateral[1] = -math.sin(heading), math.cos(heading)
    assert abs(np.vdot(lateral, v)) / np.linalg.norm(v) > 1 - 1e-9
    assert m.largest_other < 1.0 - 1e-6


def test_the_rest_equilibrium_is_stable_off_nominal_with_a_load():
    true = VehicleParams(M=24.0, J_z=5.1, k_R=2.4, k_e=0.42, r=0.09)
    for rate in (100.0, 1000.0):
        m = rest_modes(make_controller("discrete", _dock(), rate_hz=rate), true, load=LOAD)
        assert abs(m.eigenvalues[m.lateral] - 1.0) < 1e-9
        assert m.largest_other < 1.0 - 1e-6


@pytest.mark.parametrize("rate", [500.0, 1000.0])
def test_the_linearised_rest_loop_has_the_poles_of_the_surfaces(rate):
    """With a linear reaching law ``ds/dt = -k s`` the loop at rest is linear; its
    eigenvalues are the surfaces' poles in closed form: the along-track error at the outer
    gain and the speed surface at ``c0`` (``(p + c0)(p + kx)``: on ``s3 = 0``,
    ``v_d = -kx e``), the heading surface ``p^2 + c2 p + c1`` (double pole at -5 1/s), each
    surface reaching at ``1 - k T``, the lateral offset at 1 -- and nothing else. With the
    paper's gains, whose poles (1 to 5 1/s) are slow next to the rate: the discrete
    design's are ``exp(-c T)`` to ``O((c T)^2)``, 1e-4 here."""
    T = 1.0 / rate
    k = 10.0
    ctrl = make_controller(
        "discrete-nominal",
        _dock(),
        rate_hz=rate,
        law=ExponentialLaw(epsilon=1e-100, k=k),
        gains=Gains(preset="paper"),
    )
    m = rest_modes(ctrl, amplitude=1e-7)
    got = np.sort_complex(m.eigenvalues[np.abs(m.eigenvalues) > 1e-6])
    expected = np.sort(
        [
            1.0,
            math.exp(-T),
            math.exp(-3 * T),
            math.exp(-5 * T),
            math.exp(-5 * T),
            1 - k * T,
            1 - k * T,
        ]
    )
    assert len(got) == len(expected)
    np.testing.assert_allclose(got.real, expected, atol=1e-4)
    assert np.max(np.abs(got.imag)) < 1e-3  # (the double pole splits by rounding)


# ---------------------------------------------------------------- perturbations at rest


def test_a_perturbation_at_rest_decays_and_a_lateral_offset_stays():
    """At rest (a long dwell before departure), along-track and heading perturbations of
    1e-9 decay; a lateral offset of 1e-9 m stays as it is, and the vehicle does not turn
    toward it. (Before the parking law, a 1e-11 m lead grew to 1e-9 m in 6 s and the
    vehicle then spun through 180 degrees.)"""
    ref = from_waypoints([(0.0, 0.0), (5.0, 0.0)], dwell=[120.0, 0.0])
    starts = [(1e-9, 0.0, 0.0), (-1e-9, 0.0, 0.0), (0.0, 0.0, 1e-9), (0.0, 1e-9, 0.0)]
    for rate in (100.0, 1000.0):
        res = run_batch(ref, starts, rate_hz=rate, duration=110.0, record=4)
        late = res.t > 60.0
        for i in range(3):
            assert np.max(np.abs(res.x[i])) < 1.1e-9 and np.max(np.abs(res.y[i])) < 1e-15
            assert np.max(np.abs(res.x[i][late])) < 1e-12
            assert np.max(np.abs(res.theta[i])) < 1.1e-9
            assert np.max(np.abs(res.theta[i][late])) < 1e-12
        lateral = res.y[3]
        assert np.max(np.abs(lateral - 1e-9)) < 1e-15
        assert np.max(np.abs(res.theta[3])) < 1e-15 and np.max(np.abs(res.x[3])) < 1e-15


# ------------------------------------------------------------------- long holds, compiled


def _holding_voltage(params: np.ndarray) -> np.ndarray:
    """``k_R T`` of each vehicle: the voltage that holds it against the load."""
    return params[:, 7] * LOAD


def _check_parked(res, *, volts, position=5e-3, heading=2 * DEG, goal=True):
    m = res.metrics
    assert not np.any(res.diverged)
    assert np.all(m["position_error_final"] <= position)
    if goal:  # (a run that ends during a stop has no arrival)
        assert np.all(m["final_heading_error"] <= heading)
    else:
        assert np.all(np.isnan(m["final_heading_error"]))
    assert np.all(m["parked_heading_max"] <= 10 * DEG)
    assert np.all(m["parked_saturation_time"] == 0.0)
    assert np.all(m["parked_peak_voltage"] <= volts + 1.0)
    assert np.all(m["parked_speed_max"] <= 1e-3)


@pytest.mark.parametrize("route,rate", [("l-turn", 100.0), ("dock", 1000.0)])
def test_a_ten_minute_hold_at_the_goal_in_the_compiled_engine(route, rate):
    """Two routes of other shapes (the L; a user's dock, which ends backwards after a turn
    on the spot), held 600 s after the stop: the nominal vehicle, and uncertain vehicles
    with a load. This is the test that would have caught the spin (17 s after the stop at
    1 kHz)."""
    ref = make_route(route) if route != "dock" else _dock()
    duration = ref.end_time + 600.0
    nominal = run_montecarlo(ref, runs=1, rate_hz=rate, duration=duration)
    _check_parked(nominal, volts=0.0)
    assert nominal.metrics["parked_heading_max"][0] < 1e-3  # no turn (a spin: pi)
    assert nominal.metrics["arrival_settling_time"][0] == 0.0
    loaded = run_montecarlo(
        ref,
        runs=8,
        seed=3,
        rate_hz=rate,
        duration=duration,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", LOAD),
    )
    _check_parked(loaded, volts=_holding_voltage(loaded.params))


def test_an_hour_at_the_goal_at_100_hz():
    ref = _dock()
    res = run_montecarlo(ref, runs=1, rate_hz=100.0, duration=ref.end_time + 3600.0)
    _check_parked(res, volts=0.0)
    assert res.metrics["parked_heading_max"][0] < 1e-3


#: Controllers whose sign switching term (the gain sized for +-20 % and a load) chatters
#: everywhere, at rest too (docs/baselines.md: they lose the path on every case).
CHATTERING = ("smc-sign", "continuous-switching")
#: Controllers that reject a constant load (an estimate, an observer or an integrator).
LOAD_REJECTING = ("discrete", "continuous-eso", "kanayama", "pure-pursuit", "lqr")


def test_every_registered_controller_parks():
    """The whole registry on the dock route (a turn on the spot at the stop, the last leg
    backwards), 60 s at the goal, the nominal vehicle, exact state, 1 kHz: none turns at the
    goal (heading within 2 degrees of the dock's, never 10 degrees off while parked), and
    each settles within 5 mm; all but the chattering sign designs hold at rest without the
    limit; the default design, the smooth robust ones and the baselines meet every parking
    target, with a load too where they reject one."""
    ref = _dock()
    for name in CONTROLLERS:
        for load in (0.0, LOAD):
            if load and name not in LOAD_REJECTING:
                continue
            res = run_montecarlo(
                ref,
                runs=1,
                rate_hz=1000.0,
                controller=name,
                duration=ref.end_time + 60.0,
                disturbance=Disturbance("constant", load),
            )
            m = {k: float(v[0]) for k, v in res.metrics.items()}
            where = f"{name}, load {load}: {m}"
            assert not res.diverged[0], where
            assert m["final_heading_error"] <= 2 * DEG, where
            assert m["parked_heading_max"] <= 10 * DEG, where
            if name in CHATTERING:
                continue
            assert m["position_error_final"] <= 5e-3, where
            assert m["parked_saturation_time"] == 0.0, where
            if name != "continuous":  # (the emulation arrives 5 cm late and catches up)
                _check_parked(res, volts=_holding_voltage(res.params) if load else 0.0)


# -------------------------------------------------------------------- dwell and reverse


def test_a_dwell_holds_like_the_goal_and_departs_like_the_route_without_it():
    plain = from_waypoints([(0, 0), (6, 0), (12, 0), (12, 6)])
    dwell = from_waypoints([(0, 0), (6, 0), (12, 0), (12, 6)], dwell=[0, 5, 0, 0])
    ((arrive, depart, x, y, heading),) = dwell.stops
    assert (x, y, heading, depart - arrive) == (6.0, 0.0, 0.0, pytest.approx(5.0))
    for rate in (100.0, 1000.0):
        a = run_montecarlo(plain, runs=1, rate_hz=rate).metrics
        b = run_montecarlo(dwell, runs=1, rate_hz=rate, duration=arrive + 5.0)
        # (the dwell alone: parked from the stop on, not at the goal)
        _check_parked(b, volts=0.0, goal=False)
        c = run_montecarlo(dwell, runs=1, rate_hz=rate).metrics
        assert c["moving_error_max"][0] <= a["moving_error_max"][0] * 1.01
        assert c["parked_heading_max"][0] < 1e-3


def test_reverse_docking_arrives_backwards_at_the_dock_heading():
    """The user's dock: the vehicle turns on the spot at the loading point, backs into the
    dock (its speed negative, never turning around) and ends facing out of it."""
    ref = _dock()
    ((_, depart, _, _, _),) = ref.stops
    for rate in (100.0, 1000.0):
        mc = run_montecarlo(
            ref,
            runs=8,
            seed=5,
            rate_hz=rate,
            record=8,
            uncertainty=Uncertainty(0.2),
            disturbance=Disturbance("constant", LOAD),
        )
        _check_parked(mc, volts=_holding_voltage(mc.params))
        backwards = (mc.t > depart + 0.5) & (mc.t < ref.end_time - 0.5)
        assert np.all(mc.v[:, backwards] < 0.0)
        assert np.max(np.abs(mc.theta[:, backwards] - math.pi / 2)) < 10 * DEG
        for x, y, th in mc.final[:, :3]:
            assert math.hypot(x - 11.0, y + 8.0) < 5e-3 and abs(th - math.pi / 2) < 2 * DEG


def test_the_hand_over_at_a_stop_does_not_jump_the_voltages():
    """Arriving at the dwell, departing after the turn on the spot: the voltage moves no
    more from one sample to the next than it does while cruising."""
    ref = _dock()
    ((arrive, depart, _, _, _),) = ref.stops
    res = run_montecarlo(ref, runs=1, rate_hz=1000.0, record=1, decimate=1)
    du = np.maximum(np.abs(np.diff(res.u_left[0])), np.abs(np.diff(res.u_right[0])))
    t = res.t[1:]
    cruise = du[(t > 5.0) & (t < 10.0)].max()
    for when in (arrive, depart):
        near = np.abs(t - when) < 1.0
        assert du[near].max() <= max(cruise, 1e-3)


# ------------------------------------------------------------------ the start from rest


@pytest.mark.parametrize("sensors", [None, "default"])
def test_leaving_the_first_waypoint_aligned_barely_turns_and_never_saturates(sensors):
    ref = from_waypoints(
        [(1.0, 2.0), (1.0 + 8 * math.cos(0.7), 2.0 + 8 * math.sin(0.7)), (-3.0, 9.0)]
    )
    for rate in (20.0, 50.0, 100.0, 1000.0, 10000.0):
        res = run_montecarlo(
            ref,
            runs=1,
            rate_hz=rate,
            duration=4.0,
            x0=(1.0, 2.0, 0.7),
            record=1,
            decimate=1,
            sensors=Sensors.default() if sensors else None,
        )
        assert np.max(np.abs(res.theta[0] - 0.7)) < 2 * DEG
        assert max(np.max(np.abs(res.u_left)), np.max(np.abs(res.u_right))) < 24.0


# ---------------------------------------------------------------- a route's run length


def test_a_route_runs_to_its_end_and_five_seconds_more():
    ref = _dock()
    assert RunConfig(reference=ref).run_duration == pytest.approx(ref.end_time + 5.0)
    assert RunConfig(reference=ref).as_dict()["duration"] == pytest.approx(
        ref.end_time + 5.0, abs=1e-3
    )
    sine = RunConfig(reference=__import__("agvsmc").make_trajectory("sine"))
    assert sine.run_duration == 20.0
    early = simulate(ref, rate_hz=100.0, duration=20.0)
    assert any("before the route does" in w for w in early.warnings())
    assert not any(
        "before the route does" in w
        for w in simulate(make_route("l-turn"), rate_hz=100.0).warnings()
    )


def test_a_run_that_ends_in_a_stop_has_no_arrival():
    """Ending inside the dock route's interior stop: parked there, but not at the goal."""
    ref = make_route("dock")
    ((arrive, depart, *_),) = ref.stops
    m = run_montecarlo(ref, runs=1, rate_hz=100.0, duration=0.5 * (arrive + depart)).metrics
    assert m["parked_position_max"][0] < 1e-3
    assert math.isnan(m["final_heading_error"][0]) and math.isnan(m["arrival_settling_time"][0])


def test_a_rerun_with_another_route_takes_that_routes_default_length():
    """summary.json stores the length that ran and that it was the default: a rerun of
    the same route gives it again, another route its own, an edited length is kept."""
    a, b = make_route("l-turn"), make_route("dock")
    stored = RunConfig(reference=a, rate_hz=100.0).as_dict()
    assert stored["duration_default"] is True
    again = RunConfig.from_dict(stored)
    assert again.as_dict() == stored and again.duration is None
    other = RunConfig.from_dict({k: v for k, v in stored.items() if k != "reference"}, reference=b)
    assert other.run_duration == pytest.approx(b.end_time + 5.0)
    edited = RunConfig.from_dict({**stored, "duration": 12.0})
    assert edited.duration == 12.0
    with pytest.raises(
        __import__("agvsmc").ParameterError, match="duration_default must be true or false"
    ):
        RunConfig.from_dict({**stored, "duration_default": "yes"})


def test_a_start_facing_away_from_the_route_is_warned_about():
    ref = from_waypoints([(0, 0), (5, 0)], direction="reverse")
    assert ref.heading(0.0)[0] == pytest.approx(math.pi)
    res = run_montecarlo(ref, runs=1, rate_hz=100.0, duration=1.0)
    assert any(
        "starts 180 degrees off the route's heading at its start (180 degrees: the "
        "first segment is driven in reverse)" in w
        for w in res.warnings()
    )
    res = run_montecarlo(ref, runs=1, rate_hz=100.0, duration=1.0, x0=(0, 0, math.pi))
    assert not any("starts" in w for w in res.warnings())


def test_the_default_length_is_named_when_it_is_too_long():
    ref = from_waypoints([(0, 0), (5, 0), (9, 0)], dwell=[0, 1e6, 0])
    with pytest.raises(__import__("agvsmc").ParameterError) as exc:
        RunConfig(reference=ref, rate_hz=100.0)
    assert str(exc.value).startswith(
        "the run would last 1.00002e+06 s (the route's end time plus 5 s) at 100 Hz"
    )


def test_the_cli_prints_the_route_end_and_refuses_a_short_run_with_strict(cli, tmp_path):
    code, out, err = cli(
        "simulate", "--waypoints", DATA / "dock.csv", "--rate", "50", "--out", tmp_path / "a"
    )
    assert code == 0 and err == ""
    assert out.splitlines()[0] == "route end    40.0114 s (the run: 45.02 s)"
    assert "heading goal" in out and "parked speed" in out
    code, out, err = cli(
        "simulate",
        "--waypoints",
        DATA / "dock.csv",
        "--rate",
        "50",
        "--duration",
        "20",
        "--out",
        tmp_path / "b",
    )
    assert code == 0 and "agvsmc: warning: the run ends at 20 s, before the route does" in err
    code, out, err = cli(
        "simulate",
        "--waypoints",
        DATA / "dock.csv",
        "--rate",
        "100",
        "--duration",
        "20",
        "--strict",
        "--out",
        tmp_path / "c",
    )
    assert code == 2 and out == "" and not (tmp_path / "c").exists()
    assert err.startswith(
        "agvsmc: error: --strict: the run ends at 20 s, before the route does (40.01137943 s)"
    )
    assert "or give at least 40.02 s" in err


# --------------------------------------------------------------------- the route metrics


def test_the_route_metrics_against_a_hand_computation():
    """A synthetic run of 0.1 s samples: moving until 5 s, parked from 5 s (the goal), with
    errors and voltages chosen here; every route metric recomputed with numpy."""
    T = 0.1
    t = np.arange(0.0, 9.0 + T / 2, T)
    moving = t < 5.0
    parked = ~moving
    rng = np.random.default_rng(4)
    e_p = np.where(
        moving, 0.01 + 0.02 * rng.random(t.size), 0.008 * np.exp(-(t - 5.0))
    )  # arrives 8 mm off, settles
    e_h = np.where(parked, 0.05 * np.exp(-2.0 * (t - 5.0)) * np.cos(3 * t), 0.0)
    v = np.where(parked, 0.004 * np.exp(-(t - 5.0)), 1.0)
    u = np.where(parked, 0.3 + 0.1 * np.sin(t), 5.0)
    u[t == 6.0] = 24.0  # one sample at the limit
    acc = [0.0] * N_ACC
    metrics_start(acc, 0.0, T, 4.5, 0.0, 0.0, 24.0, True)
    for k in range(t.size):
        metrics_step(acc, t[k], e_p[k], 0.0, 0.0, 0.0, 0.0, 0.0, u[k], u[k])
        metrics_path(
            acc,
            t[k],
            bool(moving[k]),
            bool(parked[k]),
            bool(parked[k]),
            e_p[k],
            e_h[k],
            v[k],
            u[k],
            u[k],
        )
    got = dict(zip(METRIC_NAMES, metrics_result(acc)))
    window = moving & (t >= MOVING_WINDOW_START)
    assert got["moving_error_max"] == pytest.approx(e_p[window].max(), rel=1e-15)
    assert got["moving_error_rms"] == pytest.approx(np.sqrt(np.mean(e_p[window] ** 2)), rel=1e-12)
    assert got["parked_position_max"] == e_p[parked].max()
    assert got["parked_heading_max"] == np.abs(e_h[parked]).max()
    assert got["parked_peak_voltage"] == 24.0
    assert got["parked_saturation_time"] == pytest.approx(T)
    late = parked & (t - 5.0 >= PARKED_SPEED_DELAY - 1e-9)
    assert got["parked_speed_max"] == pytest.approx(v[late].max(), rel=1e-15)
    assert got["final_heading_error"] == abs(e_h[-1])
    outside = parked & ((e_p > ARRIVAL_POSITION_BAND) | (np.abs(e_h) > ARRIVAL_HEADING_BAND))
    assert got["arrival_settling_time"] == pytest.approx(t[outside][-1] + T - 5.0)


def test_route_metrics_are_undefined_for_a_path_that_never_stops():
    """A sine never rests: no arrival, no parked phase; its moving error is its error from
    2 s on."""
    res = run_montecarlo(
        __import__("agvsmc").make_trajectory("sine"),
        runs=1,
        rate_hz=100.0,
        duration=5.0,
        record=1,
        decimate=1,
    )
    for name in (
        "final_heading_error",
        "parked_position_max",
        "parked_heading_max",
        "parked_peak_voltage",
        "parked_saturation_time",
        "arrival_settling_time",
        "parked_speed_max",
    ):
        assert math.isnan(res.metrics[name][0]), name
    e = np.hypot(res.e_x[0], res.e_y[0])[res.t >= 2.0]
    assert res.metrics["moving_error_max"][0] == e.max()
