"""The motor drivers' current and wheel-speed limits: in the drive, and as the
controllers' own limits (docs/plant.md, "The drive's limits")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agvsmc import simulate
from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant import State, VehicleParams
from agvsmc.plant.drive import limit_voltages, voltage_limits
from agvsmc.sim import Disturbance

from conftest import open_loop_controllers

LINE = make_trajectory("line")
SINE = make_trajectory("sine")


def test_the_limits_bound_each_wheel_s_voltage():
    p = VehicleParams(current_max=4.0, speed_max=30.0)  # 2 N m; 30 rad/s
    lim = voltage_limits(p)
    assert lim.torque_max == pytest.approx(2.0) and lim.speed_max == 30.0
    # at rest, no torque: the current limit allows k_R T_max = 4 V either way
    rest = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert limit_voltages(lim, 10.0, -10.0, rest) == pytest.approx((4.0, -4.0))
    # the wheels at 10 rad/s (v = 1 m/s): k_e w = 5 V back-EMF, so 1 V to 9 V
    moving = State(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    assert limit_voltages(lim, 20.0, 0.0, moving) == pytest.approx((9.0, 1.0))
    # the speed limit: at most k_e w_max = 15 V
    fast = State(0.0, 0.0, 0.0, 2.9, 0.0, 0.0, 0.0)  # 29 rad/s: 14.5 V back-EMF
    assert limit_voltages(lim, 24.0, -24.0, fast) == pytest.approx((15.0, 10.5))
    # (the right wheel: -15 V by the speed limit, then 14.5 - 4 V by the current limit)
    # none: the supply only
    free = voltage_limits(VehicleParams())
    assert free.torque_max == math.inf and free.speed_max == math.inf
    assert limit_voltages(free, 30.0, -3.0, moving) == (24.0, -3.0)


@pytest.fixture
def drive():
    with open_loop_controllers({"test-limits-30": {"u": 30.0}}):
        yield


def test_a_current_limited_drive_accelerates_at_the_limit_s_torque(drive):
    """30 V from rest with 4 A (2 N m) per motor: both wheels at the torque limit, so
    S_v dv/dt = 2 T_max, and never faster (until 2.6 m/s, well before the back-EMF and
    k_R T_max reach the 24 V supply at 4 m/s)."""
    p = VehicleParams(current_max=4.0)
    run = simulate(LINE, controller="test-limits-30", vehicle=p, duration=1.5, rate_hz=1000.0)
    bound = 2.0 * p.torque_max * run.t / p.S_v
    assert np.all(run.v <= bound + 1e-12)
    late = run.t > 0.5
    assert np.allclose(run.v[late], bound[late], rtol=0.01)
    # without the limit the 30 V reach the motors (the open loop is not clipped)
    free = simulate(LINE, controller="test-limits-30", duration=1.5, rate_hz=1000.0)
    assert free.v[-1] > 2.0 * run.v[-1]


@pytest.mark.parametrize("load", [0.0, 1.5])
def test_a_speed_limited_drive_caps_the_wheel_speed(drive, load):
    """The cap k_e w_max: in steady state the wheel turns at w_max - k_R T / k_e."""
    p = VehicleParams(speed_max=20.0)
    run = simulate(LINE, controller="test-limits-30", vehicle=p, duration=12.0, rate_hz=200.0,
                   disturbance=Disturbance("constant", load))  # fmt: skip
    assert run.v[-1] == pytest.approx(p.r * (20.0 - p.k_R * load / p.k_e), rel=1e-9)


@pytest.mark.parametrize("name", ["discrete", "kanayama", "pure-pursuit", "lqr"])
def test_the_controllers_hold_the_current_limit_themselves(name):
    """Every voltage a controller commands is within the driver's current limit at the
    wheels' speed (the drive never has to cut it), and it still tracks (8 A: 4 N m per
    wheel; the sine asks up to about 2 N m, and more to catch up from rest)."""
    p = VehicleParams(current_max=8.0)
    run = simulate(SINE, controller=name, vehicle=p, duration=20.0, rate_hz=1000.0)
    h = 0.5 * p.l
    for u, w in ((run.u_left, (run.v - h * run.omega) / p.r),
                 (run.u_right, (run.v + h * run.omega) / p.r)):  # fmt: skip
        assert np.all(np.abs(u - p.k_e * w) <= p.k_R * p.torque_max * (1 + 1e-12))
    top = max(np.max(np.abs(run.u_left - p.k_e * (run.v - h * run.omega) / p.r)),
              np.max(np.abs(run.u_right - p.k_e * (run.v + h * run.omega) / p.r)))  # fmt: skip
    assert top == pytest.approx(p.k_R * p.torque_max, rel=1e-9)  # (reached at the start)
    assert run.metrics["position_error_late_max"] < 1e-3


def test_bad_limits_are_named():
    with pytest.raises(ParameterError) as err:
        VehicleParams(current_max=-1.0)
    assert str(err.value) == "vehicle: current_max must be in [0, 100000], got -1"
    with pytest.raises(ParameterError) as err:
        VehicleParams(speed_max=math.nan)
    assert str(err.value) == "vehicle: speed_max must be finite, got nan"


def test_each_vehicle_s_drive_limits_its_own_motor_s_current():
    """The current limit is a torque k_e current_max of each true motor: a vehicle of the
    batch with k_e 20 % above the nominal runs as the single run of that vehicle."""
    from agvsmc.sim import RunConfig
    from agvsmc.sim.engine import run_vehicles
    from agvsmc.sim.metrics import METRIC_NAMES

    with open_loop_controllers({"test-limits-30b": {"u": 30.0}}):
        nominal = VehicleParams(current_max=4.0)
        true = VehicleParams(current_max=4.0, k_e=0.6)
        config = RunConfig(reference=LINE, controller="test-limits-30b", vehicle=nominal,
                           duration=1.5, rate_hz=1000.0)  # fmt: skip
        batch = run_vehicles(
            config, np.zeros((1, 3)), np.array([true.physical]), np.array([0]), compiled=False
        )  # fmt: skip (its Python twin)
        single = simulate(LINE, controller="test-limits-30b", vehicle=nominal, plant=true,
                          duration=1.5, rate_hz=1000.0)  # fmt: skip
    k = METRIC_NAMES.index("electrical_energy")
    assert batch.metric_table[0, k] == pytest.approx(single.metrics["electrical_energy"], rel=1e-9)
    # and that is the true motor's torque limit: S_v dv/dt = 2 k_e,true current_max
    assert single.v[-1] == pytest.approx(2.0 * 0.6 * 4.0 * 1.5 / true.S_v, rel=0.01)
