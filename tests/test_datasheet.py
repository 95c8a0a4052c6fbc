"""A vehicle from its data sheets: the mapping against a hand calculation, the motor's
physics at stall and at no load, configuration files, refusals."""

from __future__ import annotations

import pytest

from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant import VehicleParams
from agvsmc.plant.datasheet import Datasheet
from agvsmc.sim import RunConfig

HUB = dict(
    resistance=0.3,  # ohm
    inductance=5e-4,  # H
    torque_constant=0.06,  # N m/A
    gear_ratio=20.0,
    gear_efficiency=0.85,
    rotor_inertia=1.2e-5,  # kg m^2
    wheel_radius=0.1,
    track=0.5,
    total_mass=60.0,
    wheel_mass=1.5,
    length=0.8,
    width=0.6,
    supply_voltage=24.0,
)


def test_the_worked_example_against_a_hand_calculation():
    v = VehicleParams.from_datasheet(**HUB)
    # by hand: K_t = 0.85 * 20 * 0.06 = 1.02 N m/A at the wheel
    assert v.k_T == pytest.approx(5e-4 / 1.02, rel=1e-12)  # 4.902e-4 V s/(N m)
    assert v.k_R == pytest.approx(0.3 / 1.02, rel=1e-12)  # 0.2941 V/(N m)
    assert v.k_e == pytest.approx(1.2, rel=1e-12)  # 20 * 0.06 V s/rad
    assert v.J == pytest.approx(0.0075 + 0.0048, rel=1e-12)  # disc 1.5*0.01/2 + 400*1.2e-5
    assert (v.M, v.m) == (57.0, 1.5)  # 60 - 2 * 1.5
    assert v.J_z == pytest.approx(57.0 * (0.64 + 0.36) / 12.0, rel=1e-12)  # 4.75 kg m^2
    assert (v.r, v.l, v.u_max) == (0.1, 0.5, 24.0)
    assert v.electrical_time_constant == pytest.approx(5e-4 / 0.3)  # L / R, unchanged
    assert Datasheet(**HUB).wheel_encoder_counts == 4096 * 20


def test_the_motor_at_stall_and_at_no_load():
    """The model's steady states are the armature's: at stall the wheel gets
    eta N K_t,m u / R; with no load it turns at u / (N K_e,m)."""
    v = VehicleParams.from_datasheet(**HUB)
    u = 12.0
    stall_torque = 0.85 * 20 * 0.06 * u / 0.3  # N m at the wheel: 40.8
    assert u / v.k_R == pytest.approx(stall_torque, rel=1e-12)  # u = k_R T at rest
    assert u / v.k_e == pytest.approx(u / (20 * 0.06), rel=1e-12)  # wheel rad/s, T = 0
    assert Datasheet(**HUB).top_speed == pytest.approx(24.0 * 0.1 / 1.2)


def test_given_values_take_the_place_of_the_estimates():
    v = VehicleParams.from_datasheet(
        **HUB, back_emf_constant=0.05, wheel_inertia=0.02, yaw_inertia=9.0
    )
    assert v.k_e == pytest.approx(20 * 0.05)
    assert v.J == pytest.approx(0.02 + 400 * 1.2e-5)
    assert v.J_z == 9.0
    assert v.k_R == pytest.approx(0.3 / 1.02)  # the torque constant still sets k_R


def test_a_configuration_file_table_maps_the_same_and_keys_beside_it_win(tmp_path):
    sine = make_trajectory("sine")
    config = RunConfig.from_dict(
        {"vehicle": {"datasheet": HUB, "u_max": 36.0}, "plant": {"datasheet": HUB}},
        reference=sine,
    )
    want = VehicleParams.from_datasheet(**HUB)
    assert config.vehicle == VehicleParams(**{**want.as_dict(), "u_max": 36.0})
    assert config.plant == want
    path = tmp_path / "hub.toml"
    path.write_text(
        '[reference]\nname = "sine"\n\n[vehicle.datasheet]\n'
        + "".join(f"{k} = {float(x)!r}\n" for k, x in HUB.items())
    )
    assert RunConfig.from_sources(path).vehicle == want


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (
            {"mass": 3.0},
            "vehicle.datasheet: unknown key 'mass'; its keys are resistance, inductance, "
            "torque_constant, back_emf_constant, gear_ratio, gear_efficiency, "
            "rotor_inertia, wheel_radius, track, total_mass, wheel_mass, wheel_inertia, "
            "yaw_inertia, length, width, supply_voltage, encoder_counts",
        ),
        (
            {"total_mass": 2.0},
            "vehicle.datasheet: total_mass 2 kg must exceed the two driven wheels' 3 kg",
        ),
        ({"gear_efficiency": 0.0}, "vehicle.datasheet: gear_efficiency must be in (0, 1], got 0"),
        # L / R below the model's shortest electrical time constant (1e-7 s)
        (
            {"inductance": 1e-8, "resistance": 100.0},
            "vehicle.datasheet: it maps to a vehicle the model refuses: vehicle: the "
            "electrical time constant k_T/k_R = 1e-10 s must be >= 1e-07 s "
            "(k_T=9.80392e-09, k_R=98.0392)",
        ),
    ],
)
def test_invalid_data_sheets_are_named(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        VehicleParams.from_datasheet(**{**HUB, **kwargs})
    assert str(exc.value) == message
