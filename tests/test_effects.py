"""The plant effects: the input delay against replays of the recorded voltages (exact
zero-order hold, and an independent ODE solution inside the hold), energy with a delay,
the batch engine equal to the single run, validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from agvsmc import simulate
from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant import DiscretePlant, PlantEffects, State, VehicleParams, plant_step
from agvsmc.plant.effects import Friction
from agvsmc.plant.slip import Slip
from agvsmc.plant.vehicle import state_derivative
from agvsmc.sim import Disturbance, RunConfig
from agvsmc.sim.engine import run_vehicles
from agvsmc.sim.metrics import METRIC_NAMES

from conftest import open_loop_controllers

SINE = make_trajectory("sine")
P = VehicleParams()


def _recorded(res):
    return np.column_stack([res.x, res.y, res.theta, res.v, res.omega])


def _command(res, j):
    """The voltages commanded at sample ``j`` (zero before the run)."""
    if j < 0:
        return 0.0, 0.0
    return res.u_left[j], res.u_right[j]


@pytest.mark.parametrize("delay,rate", [(1.0, 100.0), (3.0, 1000.0), (5.0, 200.0)])
def test_a_whole_sample_delay_is_the_recorded_voltages_shifted(delay, rate):
    res = simulate(SINE, rate_hz=rate, duration=1.0, effects=PlantEffects(delay=delay))
    dp = DiscretePlant.from_params(P, 1.0 / rate)
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    got = _recorded(res)
    for k in range(len(res.t) - 1):
        x = plant_step(dp, x, *_command(res, k - int(delay)))
        want = (x.X, x.Y, x.theta, x.v, x.omega)
        assert np.allclose(got[k + 1], want, rtol=0, atol=1e-12), k
    # and the delay matters: the undelayed replay is far from it
    plain = simulate(SINE, rate_hz=rate, duration=1.0)
    assert np.max(np.abs(plain.u_left - res.u_left)) > 0.1


@pytest.mark.parametrize("delay", [0.5, 1.25, 2.9])
def test_a_fractional_delay_is_a_transport_delay_inside_the_hold(delay):
    """Against the continuous plant (Eq 3-4, 33) integrated by an adaptive solver, the
    voltage switching from the older command to the newer at ``f T`` into each hold."""
    rate = 100.0
    T = 1.0 / rate
    res = simulate(
        SINE,
        rate_hz=rate,
        duration=0.6,
        effects=PlantEffects(delay=delay),
        disturbance=Disturbance("constant", 0.1),
    )
    whole, f = int(math.floor(delay)), delay - math.floor(delay)
    y = np.zeros(7)
    got = _recorded(res)
    load = P.k_R * 0.1
    for k in range(len(res.t) - 1):
        parts = ((k * T, (k + f) * T, k - whole - 1), ((k + f) * T, (k + 1) * T, k - whole))
        for t0, t1, j in parts:
            u_l, u_r = _command(res, j)
            sol = solve_ivp(
                lambda t, s: state_derivative(P, s, u_l - load, u_r - load),
                (t0, t1),
                y,
                method="DOP853",
                rtol=1e-12,
                atol=1e-14,
            )
            y = sol.y[:, -1]
        assert np.allclose(got[k + 1], y[[0, 1, 2, 3, 5]], rtol=0, atol=1e-9), k


def test_the_energy_balance_holds_with_a_delay_inside_the_hold():
    """As the undelayed balance (test_baselines): supply = copper + inductors + kinetic +
    load work, the voltages switching at half of each hold (delay 1.5 samples)."""
    from conftest import energy_balance

    T, n, load, sub = 1e-2, 300, 0.1, 200
    res = simulate(
        SINE,
        rate_hz=100.0,
        duration=n * T,
        disturbance=Disturbance("constant", load),
        effects=PlantEffects(delay=1.5),
    )

    def voltages(k, j):  # the command of k - 2 over the first half, then that of k - 1
        return _command(res, k - 2 if j < sub // 2 else k - 1)

    balance = energy_balance(P, voltages, T, n, load, sub)
    assert res.metrics["electrical_energy"] == pytest.approx(balance["total"], rel=1e-4)


@pytest.mark.parametrize(
    "effects", [PlantEffects(delay=1.0), PlantEffects(delay=0.3), PlantEffects(overrun=0.1)]
)
def test_the_batch_engine_runs_the_effects_as_the_single_run(effects):
    """The compiled batch with each vehicle the nominal one and the single run's seed."""
    config = RunConfig(reference=SINE, rate_hz=100.0, duration=4.0, effects=effects, seed=7)
    single = simulate(SINE, rate_hz=100.0, duration=4.0, effects=effects, seed=7)
    batch = run_vehicles(config, np.zeros((2, 3)), np.array([P.physical] * 2), np.array([7, 7]))
    for name in ("position_error_late_max", "electrical_energy", "samples_skipped"):
        assert batch.metric_table[:, METRIC_NAMES.index(name)] == pytest.approx(
            [single.metrics[name]] * 2, rel=1e-9
        ), name
    if effects.overrun:
        assert single.metrics["samples_skipped"] == pytest.approx(40, abs=20)


def test_every_effect_off_is_the_plain_plant_bit_for_bit():
    plain = simulate(SINE, rate_hz=100.0, duration=3.0)
    off = simulate(SINE, rate_hz=100.0, duration=3.0, effects=PlantEffects(delay=0.0))
    assert np.array_equal(plain.data, off.data)
    assert "effects" not in plain.config  # summaries of earlier versions stay the same
    config = RunConfig.from_dict({**plain.config, "effects": {"delay": 1.0}}, reference=None)
    assert config.effects == PlantEffects(delay=1.0)
    assert RunConfig.from_dict(config.as_dict()).effects == PlantEffects(delay=1.0)


def test_a_plant_table_takes_the_effects_beside_the_true_vehicle():
    import tomllib

    text = """
    runs = 4
    [reference]
    name = "l-turn"
    [plant]
    delay = 1.5
    pwm_bits = 10
    [plant.friction]
    coulomb = 0.3
    [plant.slip]
    mu = 0.4
    [effects.friction]
    viscous = 0.02
    """
    config = RunConfig.from_dict(tomllib.loads(text))
    assert config.plant is None  # a Monte Carlo: no true vehicle, only the drive's effects
    assert config.effects == PlantEffects(
        delay=1.5,
        pwm_bits=10,
        friction=Friction(coulomb=0.3, viscous=0.02),
        slip=Slip(mu=0.4),
    )
    single = RunConfig.from_dict(
        tomllib.loads(text.replace("runs = 4", "").replace("[plant]", "[plant]\nM = 22.0"))
    )
    assert single.plant == VehicleParams(M=22.0) and single.effects.delay == 1.5
    # a sweep's or the command line's dotted key, into a file's plant table
    swept = RunConfig.from_sources(config, {"plant.friction.coulomb": 0.5})
    assert swept.effects.friction == Friction(coulomb=0.5, viscous=0.02)
    with pytest.raises(ParameterError) as exc:
        RunConfig.from_dict(tomllib.loads(text.replace("viscous = 0.02", "coulomb = 0.2")))
    assert str(exc.value) == (
        "friction.coulomb is given twice, as plant.friction.coulomb = 0.3 and "
        "effects.friction.coulomb = 0.2"
    )
    # a summary writes every field of its effects: those at their defaults are not given
    rerun = RunConfig.from_dict({**config.as_dict(), "plant": {"overrun": 0.01}})
    assert rerun.effects == dataclasses.replace(config.effects, overrun=0.01)
    with pytest.raises(ParameterError) as exc:
        RunConfig.from_dict({**config.as_dict(), "plant": {"delay": 2.0}})
    assert str(exc.value) == "delay is given twice, as plant.delay = 2.0 and effects.delay = 1.5"
    with pytest.raises(ParameterError) as exc:  # named where it is
        RunConfig.from_dict(tomllib.loads(text.replace("delay = 1.5", "delay = -1")))
    assert str(exc.value) == "plant: delay must be in [0, 5], got -1"
    # the two forms of a table, one in each, merge key by key
    forms = "[reference]\nname = 'sine'\n[plant]\nfriction = 'coulomb=0.3'\n"
    forms += "[effects]\nfriction = {viscous = 0.04}\n"
    assert RunConfig.from_dict(tomllib.loads(forms)).effects.friction == Friction(
        coulomb=0.3, viscous=0.04
    )
    with pytest.raises(ParameterError) as exc:  # a plant table's keys are both kinds
        RunConfig.from_dict(tomllib.loads(text.replace("delay = 1.5", "delya = 1.5")))
    assert str(exc.value).endswith(
        "speed_max, datasheet and the drive's delay, overrun, friction, battery, slip, pwm_bits"
    )
    # what a sweep reads back for its axis
    from agvsmc.studies.sweep import value_at

    assert value_at(config.as_dict(), "plant.delay") == 1.5
    assert value_at(config.as_dict(), "plant.friction.coulomb") == 0.3


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"delay": -1}, "effects: delay must be in [0, 5], got -1"),
        ({"delay": math.nan}, "effects: delay must be finite, got nan"),
        ({"overrun": 0.9}, "effects: overrun must be in [0, 0.5], got 0.9"),
    ],
)
def test_invalid_effects_are_named(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        PlantEffects(**kwargs)
    assert str(exc.value) == message


# ---------------------------------------------------------------- the delay-aware design


@pytest.mark.parametrize("delay", [1.0, 2.0, 1.5, 0.25])
def test_the_design_predicts_the_state_its_command_meets(delay):
    """On the nominal vehicle (exact state, no load) the state the design predicts for
    when its command reaches the motors is the state the delayed plant then has: driven
    here by its own history of commands, each hold split at the delay's fraction."""
    from agvsmc import make_controller
    from agvsmc.control.smc import delayed_state

    rate, T = 100.0, 0.01
    whole, f = int(math.floor(delay)), delay - math.floor(delay)
    ctrl = make_controller("discrete-nominal", SINE, rate_hz=rate, delay=delay)
    full = DiscretePlant.from_params(P, T)
    part, rest = (DiscretePlant.from_params(P, h) for h in (f * T or T, T - f * T or T))
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    commands, predicted, states, nexts = [], [], [x], []
    ctrl.reset()
    for k in range(150):
        predicted.append(delayed_state(ctrl.design, ctrl._memory, x))
        commands.append(ctrl.step(k * T, x))
        nexts.append(ctrl._memory.plant_next)  # what the disturbance is measured against

        def cmd(j):
            return commands[j] if j >= 0 else (0.0, 0.0)

        if f > 0.0:
            x = plant_step(rest, plant_step(part, x, *cmd(k - whole - 1)), *cmd(k - whole))
        else:
            x = plant_step(full, x, *cmd(k - whole))
        states.append(x)
    # the prediction at k is the state at k + delay: with a fraction, after the part f T
    for k in range(len(predicted) - whole - 1):
        want = states[k + whole]
        if f > 0.0:
            want = plant_step(part, want, *commands[k - 1]) if k >= 1 else want
        if f > 0.0 and k < 1:
            continue
        assert np.allclose(tuple(predicted[k]), tuple(want), rtol=0, atol=1e-12), k
    # and its prediction of the next sample's speed, heading and yaw rate is the plant's
    for k, nxt in enumerate(nexts):
        s = states[k + 1]
        want = (s.v, s.dv_dt, s.theta, s.omega, s.domega_dt)
        assert np.allclose(nxt, want, rtol=0, atol=1e-12), k
    assert max(abs(u) for c in commands for u in c) > 1.0  # it moved


def _lost_and_q95(delay, design_delay=None, rate=100.0, runs=100, reference=SINE):
    from agvsmc import run_montecarlo
    from agvsmc.sim import Uncertainty

    options = {} if design_delay is None else {"delay": design_delay}
    res = run_montecarlo(
        reference,
        runs=runs,
        rate_hz=rate,
        duration=20.0,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
        effects=PlantEffects(delay=delay),
        seed=3,
        **options,
    )
    late = res.metric_table[:, METRIC_NAMES.index("position_error_late_max")]
    return int(np.count_nonzero(res.failed)), float(np.nanquantile(late, 0.95))


def test_the_default_smc_holds_a_sample_of_delay_on_uncertain_vehicles():
    # told nothing of the delay it loses vehicles; knowing it (the default: the run's)
    # it holds every one
    lost_blind, _ = _lost_and_q95(1.0, design_delay=0.0)
    lost, q95 = _lost_and_q95(1.0)
    assert lost_blind > 10
    assert lost == 0 and q95 < 1e-3


def test_the_delay_aware_smc_holds_longer_delays_and_another_route():
    from agvsmc.paths.waypoints import make_route

    assert _lost_and_q95(3.0, runs=50) == (0, pytest.approx(0.0, abs=5e-3))
    lost, q95 = _lost_and_q95(1.0, runs=50, reference=make_route("lane-change"))
    assert lost == 0 and q95 < 5e-3


def test_the_known_delay_sets_the_estimate_filter_and_only_discrete_designs_take_it():
    from agvsmc import make_controller

    ctrl = make_controller("discrete", SINE, rate_hz=100.0, delay=1.0)
    assert ctrl.estimate_bandwidth == pytest.approx(50.0)  # 1 / (2 T)
    assert make_controller("discrete", SINE, rate_hz=100.0).estimate_bandwidth == 0.0
    with pytest.raises(ParameterError) as exc:
        make_controller("continuous", SINE, delay=1.0)
    assert str(exc.value) == (
        "controller.options: delay: only the discrete designs predict over an input delay "
        "(they know their model exactly)"
    )


# ---------------------------------------------------------------- friction


@pytest.fixture
def volts():
    names = {"test-volts-1.8": {"u": 1.8}, "test-volts-2.2": {"u": 2.2}, "test-volts-4": {"u": 4.0}}
    names["test-volts-stop"] = {"u": 6.0, "until": 2.0}
    with open_loop_controllers(names):
        yield


LINE = make_trajectory("line")
STICKY = Friction(coulomb=0.8, viscous=0.05, static=1.0)


def test_a_wheel_stays_at_rest_below_breakaway_and_runs_at_the_closed_form_above(volts):
    # at rest the motor drives each wheel with u / k_R: 0.9 N m at 1.8 V (below the
    # 1.0 N m breakaway), 1.1 N m at 2.2 V (above)
    kw = dict(duration=10.0, rate_hz=200.0, effects=PlantEffects(friction=STICKY))
    held = simulate(LINE, controller="test-volts-1.8", **kw)
    assert np.max(np.abs(held.v)) == 0.0 and np.max(np.abs(held.x)) == 0.0
    run = simulate(LINE, controller="test-volts-2.2", **kw)
    # steady state: (u - k_e w) / k_R = T_c + b w  ->  w = (u - k_R T_c) / (k_e + k_R b)
    w = (2.2 - P.k_R * 0.8) / (P.k_e + P.k_R * 0.05)
    assert run.v[-1] == pytest.approx(P.r * w, rel=1e-6)
    # without friction: w = u / k_e
    free = simulate(LINE, controller="test-volts-2.2", duration=10.0, rate_hz=200.0)
    assert free.v[-1] == pytest.approx(P.r * 2.2 / P.k_e, rel=1e-6)


def test_a_wheel_that_stops_sticks_and_the_energy_pays_the_friction(volts):
    res = simulate(
        LINE,
        controller="test-volts-stop",
        duration=6.0,
        rate_hz=500.0,
        effects=PlantEffects(friction=STICKY),
    )
    t = res.t
    assert np.max(res.v) > 0.5
    stopped = t > 3.0
    assert np.max(np.abs(res.v[stopped])) < 1e-6  # it came to rest and stays
    assert np.ptp(res.x[stopped]) < 1e-6


def test_friction_converges_with_the_hold_to_a_stated_tolerance(volts):
    """The friction is held over each hold from the wheel's speed at its start: first
    order in T. The position at 100 Hz and at 1 kHz against 10 kHz (constant 4 V)."""
    kw = dict(controller="test-volts-4", duration=2.0)
    eff = PlantEffects(friction=Friction(coulomb=0.5, viscous=0.2))
    fine = simulate(LINE, rate_hz=10_000.0, effects=eff, **kw)
    errors = []
    for rate in (100.0, 1000.0):
        coarse = simulate(LINE, rate_hz=rate, effects=eff, **kw)
        errors.append(abs(coarse.x[-1] - fine.x[-1]))
    assert errors[1] < errors[0] / 5  # first order
    assert errors[0] < 5e-3 and errors[1] < 5e-4  # docs/plant.md


def test_friction_in_the_batch_engine_and_its_command_line_form():
    from agvsmc.plant.effects import parse_friction

    eff = PlantEffects(friction=STICKY)
    config = RunConfig(reference=SINE, rate_hz=100.0, duration=4.0, effects=eff)
    single = simulate(SINE, rate_hz=100.0, duration=4.0, effects=eff)
    batch = run_vehicles(config, np.zeros((2, 3)), np.array([P.physical] * 2), np.array([0, 0]))
    late = batch.metric_table[:, METRIC_NAMES.index("position_error_late_max")]
    assert late == pytest.approx([single.metrics["position_error_late_max"]] * 2, rel=1e-9)
    assert parse_friction("coulomb=0.8,viscous=0.05,static=1") == STICKY
    with pytest.raises(ParameterError) as exc:
        parse_friction("coulomb=2,static=1")
    assert str(exc.value) == (
        "friction: static 1 N m must be at least the Coulomb torque 2 N m (or 0: the "
        "Coulomb torque)"
    )


def test_the_default_smc_holds_a_tenth_of_the_stall_torque_in_friction_and_parks():
    """Coulomb friction of 10 % of the stall torque at the supply (u_max / k_R = 12 N m:
    1.2 N m per wheel), breakaway at 1.5 N m, on +-20 % vehicles with the 0.1 N m load;
    and the l-turn route parked within 5 mm and 2 degrees."""
    from agvsmc.paths.waypoints import make_route

    friction = Friction(coulomb=0.1 * P.u_max / P.k_R, static=1.5)
    res = run_montecarlo_effects(PlantEffects(friction=friction))
    late = res.metric_table[:, METRIC_NAMES.index("position_error_late_max")]
    assert not np.any(res.failed) and np.quantile(late, 0.95) < 1e-3
    park = simulate(
        make_route("l-turn"),
        rate_hz=100.0,
        effects=PlantEffects(friction=friction),
        disturbance=Disturbance("constant", 0.1),
    )
    assert park.metrics["position_error_final"] < 5e-3
    assert abs(park.metrics["final_heading_error"]) < math.radians(2.0)


def run_montecarlo_effects(effects, runs=100, rate=100.0):
    from agvsmc import run_montecarlo
    from agvsmc.sim import Uncertainty

    return run_montecarlo(
        SINE,
        runs=runs,
        rate_hz=rate,
        duration=20.0,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
        effects=effects,
        seed=5,
    )
