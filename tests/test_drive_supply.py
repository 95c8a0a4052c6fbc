"""The drive's supply and PWM (docs/plant.md, "The supply and the PWM")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agvsmc import simulate
from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant import PlantEffects, VehicleParams
from agvsmc.plant.effects import Battery, drive_voltages, supply_voltage
from agvsmc.sim import Disturbance, RunConfig
from agvsmc.sim.engine import run_vehicles
from agvsmc.sim.metrics import METRIC_NAMES

from conftest import energy_balance, open_loop_controllers

P = VehicleParams()
LINE = make_trajectory("line")


@pytest.fixture
def drives():
    with open_loop_controllers(
        {"test-drive-30": {"u": 30.0}, "test-drive-2.2": {"u": 2.2}, "test-drive-7": {"u": 7.0}}
    ):
        yield


def test_the_supply_solves_its_circuit():
    # both motors below the supply: V^2 - V_oc V + R (u_L i_L + u_R i_R) = 0
    v = supply_voltage(24.0, 0.1, 10.0, 10.0, 5.0, 5.0)
    assert v * (24.0 - v) == pytest.approx(0.1 * 100.0, rel=1e-12)
    assert v == pytest.approx(0.5 * (24.0 + math.sqrt(24.0**2 - 40.0)), rel=1e-15)
    # both at full duty: the motors on the supply, V = V_oc - R (i_L + i_R)
    assert supply_voltage(24.0, 0.1, 30.0, -30.0, 5.0, -3.0) == pytest.approx(24.0 - 0.8)
    # fed back (braking): the voltage rises
    assert supply_voltage(24.0, 0.1, 10.0, 10.0, -5.0, -5.0) > 24.0
    # 400 W asked of a supply that gives at most V_oc^2 / 4 R = 144 W: the duty reaches 1
    # and the motors are on the supply, V = V_oc - R (i_L + i_R)
    assert supply_voltage(24.0, 1.0, 20.0, 20.0, 10.0, 10.0) == 4.0
    assert supply_voltage(24.0, 0.0, 10.0, 10.0, 5.0, 5.0) == 24.0


def test_pwm_sets_each_voltage_to_a_whole_step_of_the_supply():
    # 8 bits: steps of 24 / 255 V; 2.2 V is 23.375 steps -> 23; beyond the supply: clipped
    left, right = drive_voltages(24.0, 255.0, 2.2, -30.0)
    assert left == pytest.approx(23 * 24.0 / 255.0, rel=1e-15) and right == -24.0
    assert drive_voltages(24.0, 15.0, -2.3, 0.79) == pytest.approx((-1.6, 0.0))
    assert drive_voltages(24.0, 15.0, -2.5, 2.5) == pytest.approx((-3.2, 3.2))  # (odd)
    assert drive_voltages(12.0, 0.0, 13.0, 11.5) == (12.0, 11.5)  # no PWM: the limit only


def test_a_sagging_supply_sets_the_top_speed_under_load(drives):
    """At full duty each motor is on the supply: in steady state its current carries the
    load, T / k_e, so V = V_oc - 2 R T / k_e and the wheels turn at (V - k_R T) / k_e."""
    load, R = 2.0, 0.3
    eff = PlantEffects(battery=Battery(resistance=R))
    res = simulate(LINE, controller="test-drive-30", duration=24.0, rate_hz=200.0, effects=eff,
                   disturbance=Disturbance("constant", load))  # fmt: skip
    supply = P.u_max - 2.0 * R * load / P.k_e
    assert res.v[-1] == pytest.approx(P.r * (supply - P.k_R * load) / P.k_e, rel=1e-9)
    ideal = simulate(LINE, controller="test-drive-30", duration=24.0, rate_hz=200.0,
                     disturbance=Disturbance("constant", load))  # fmt: skip
    # (the open-loop command itself is not clipped by an ideal plant: 30 V reach the motors)
    assert ideal.v[-1] == pytest.approx(P.r * (30.0 - P.k_R * load) / P.k_e, rel=1e-9)
    # another open-circuit voltage
    eff = PlantEffects(battery=Battery(resistance=R, voltage=36.0))
    res = simulate(LINE, controller="test-drive-30", duration=24.0, rate_hz=200.0, effects=eff,
                   disturbance=Disturbance("constant", load))  # fmt: skip
    assert res.v[-1] == pytest.approx(P.r * (30.0 - P.k_R * load) / P.k_e, rel=1e-9)


def test_pwm_quantises_the_speed_it_holds(drives):
    for bits, steps in ((4, 1), (8, 23)):  # 2.2 V: 1.375 steps of 1.6 V; 23.375 of 24/255
        eff = PlantEffects(pwm_bits=bits)
        res = simulate(LINE, controller="test-drive-2.2", duration=20.0, rate_hz=200.0, effects=eff)
        applied = steps * P.u_max / (2**bits - 1)
        assert res.v[-1] == pytest.approx(P.r * applied / P.k_e, rel=1e-9)


def test_the_energy_is_that_of_the_applied_voltages(drives):
    """The metric against the conftest energy balance, driven by the quantised voltage."""
    T, n, load = 1.0 / 200.0, 400, 0.5
    eff = PlantEffects(pwm_bits=6)
    res = simulate(LINE, controller="test-drive-7", duration=n * T, rate_hz=200.0, effects=eff,
                   disturbance=Disturbance("constant", load))  # fmt: skip
    u = round(7.0 / (24.0 / 63.0)) * 24.0 / 63.0
    balance = energy_balance(P, lambda k, j: (u, u), T, n, load, 8)
    assert res.metrics["electrical_energy"] == pytest.approx(balance["total"], rel=1e-4)


def test_the_batch_engine_runs_the_supply_and_pwm_as_the_single_run():
    sine = make_trajectory("sine")
    eff = PlantEffects(battery=Battery(resistance=0.2), pwm_bits=10)
    config = RunConfig(reference=sine, rate_hz=100.0, duration=4.0, effects=eff)
    single = simulate(sine, rate_hz=100.0, duration=4.0, effects=eff)
    batch = run_vehicles(config, np.zeros((2, 3)), np.array([P.physical] * 2), np.array([0, 0]))
    for name in ("position_error_late_max", "electrical_energy", "peak_voltage"):
        assert batch.metric_table[:, METRIC_NAMES.index(name)] == pytest.approx(
            [single.metrics[name]] * 2, rel=1e-9
        ), name
    plain = simulate(sine, rate_hz=100.0, duration=4.0)
    assert single.metrics["electrical_energy"] != plain.metrics["electrical_energy"]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"pwm_bits": 1}, "effects: pwm_bits must be 0 (none) or 2 to 24, got 1"),
        ({"pwm_bits": 30}, "effects: pwm_bits must be in [0, 24], got 30"),
        ({"pwm_bits": 2.5}, "effects: pwm_bits must be an integer, got 2.5"),
        ({"battery": "resistance=-1"}, "battery: resistance must be in [0, 100], got -1"),
        (
            {"battery": "ohm=1"},
            "battery: expected none or a list of resistance=..., voltage=...; got 'ohm=1'",
        ),
    ],
)
def test_bad_supply_and_pwm_are_named(kwargs, message):
    with pytest.raises(ParameterError) as err:
        PlantEffects(**kwargs)
    assert str(err.value) == message


def test_the_default_smc_holds_a_sagging_supply_and_a_coarse_pwm():
    """200 vehicles at +-20 % with the load, a 0.2 ohm battery and 10-bit PWM at 100 Hz
    and 1 kHz: none lost, none at the limit for 5 % of the run."""
    from agvsmc.sim import Uncertainty, run_montecarlo

    sine = make_trajectory("sine")
    eff = PlantEffects(battery=Battery(resistance=0.2), pwm_bits=10)
    for rate in (100.0, 1000.0):
        res = run_montecarlo(sine, runs=200, rate_hz=rate, uncertainty=Uncertainty(0.2),
                             disturbance=Disturbance("constant", 0.1), effects=eff)  # fmt: skip
        assert not res.failed.any()
        assert np.max(res.metrics["saturation_time_after_1s"]) < 0.05 * 19.0
        assert np.quantile(res.metrics["position_error_late_max"], 0.95) < 1e-3
