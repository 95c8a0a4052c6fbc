"""The SMC's gain rule (docs/design-rule.md): closed forms at the four rates a drive runs
at, and what the rule's gains do on the paper's sine."""

from __future__ import annotations

import math

import pytest

from agvsmc.control import Gains, inner_bandwidth, rule_gains
from agvsmc.errors import ParameterError
from agvsmc.plant import VehicleParams


@pytest.mark.parametrize(
    "rate_hz, omega",
    [(50.0, 15.0), (100.0, 30.0), (1000.0, 100.0), (10000.0, 100.0)],
)  # 0.3 x rate, capped a decade below the motor's corner k_R / k_T = 2 / 0.002 = 1000 1/s
def test_the_rule_s_gains_are_their_closed_forms(rate_hz, omega):
    gains = rule_gains(rate_hz)
    assert inner_bandwidth(rate_hz) == pytest.approx(omega, rel=1e-15)
    assert gains == pytest.approx(
        {"kx": omega / 10, "ky": omega / 10, "c0": omega, "c1": omega**2, "c2": 2 * omega},
        rel=1e-15,
    )
    # the attitude surface's polynomial p^2 + c2 p + c1 has a double root at -omega
    disc = gains["c2"] ** 2 - 4 * gains["c1"]
    assert abs(disc) <= 1e-9 * gains["c1"] and -gains["c2"] / 2 == pytest.approx(-omega)


@pytest.mark.parametrize(
    "rate_hz, omega", [(50.0, 5.0), (100.0, 10.0), (500.0, 50.0), (1000.0, 100.0)]
)  # 0.1 x rate for an emulated (continuous) design, the same drive cap
def test_the_continuous_designs_take_a_tenth_of_the_rate(rate_hz, omega):
    from agvsmc.control import SMCController
    from agvsmc.paths import make_trajectory

    assert inner_bandwidth(rate_hz, emulated=True) == pytest.approx(omega, rel=1e-15)
    assert Gains.from_rule(rate_hz, emulated=True).c0 == pytest.approx(omega, rel=1e-15)
    ctrl = SMCController(make_trajectory("sine"), rate_hz=rate_hz, mode="continuous")
    d = ctrl.design
    assert (d.c0, d.c1, d.c2) == pytest.approx((omega, omega**2, 2 * omega), rel=1e-15)
    assert d.kx == pytest.approx(max(omega / 10, 1.0), rel=1e-15)


def test_the_drive_cap_follows_the_motor():
    slow = VehicleParams(k_T=0.02)  # electrical corner k_R / k_T = 100 1/s
    assert inner_bandwidth(1000.0, slow) == pytest.approx(10.0, rel=1e-15)
    assert inner_bandwidth(20.0, slow) == pytest.approx(6.0, rel=1e-15)  # 0.3 x 20 Hz
    with pytest.raises(ParameterError, match=r"^rate_hz must be in \[10, 100000\]"):
        rule_gains(5.0)


def test_gains_from_the_rule_keep_what_is_given():
    gains = Gains.from_rule(100.0, v_blend=0.5)
    assert (gains.c0, gains.c1, gains.c2, gains.kx, gains.v_blend) == (30.0, 900.0, 60.0, 3.0, 0.5)
    assert gains.preset == "rule"
    # a gain left out comes from the preset: the rule's by default, the paper's on request
    paper = Gains(preset="paper", kx=1.0, ky=1.0, c0=3.0, c1=25.0, c2=10.0)
    assert Gains(preset="paper").resolved(1000.0) == paper
    assert Gains(preset="paper", c0=3.0).resolved(100.0) == paper
    mixed = Gains(c0=40.0).resolved(100.0)
    assert (mixed.preset, mixed.c0, mixed.c1, mixed.c2, mixed.kx, mixed.ky) == (
        "rule",
        40.0,
        900.0,
        60.0,
        3.0,
        3.0,
    )
    fast = Gains().resolved(1000.0)
    assert (fast.c0, fast.c1, fast.c2, fast.kx, fast.ky) == (100.0, 1e4, 200.0, 10.0, 10.0)


def test_a_controller_runs_with_its_preset_s_gains_at_its_own_rate():
    from agvsmc.control import SMCController
    from agvsmc.paths import make_trajectory

    ref = make_trajectory("sine")
    for rate, omega in ((100.0, 30.0), (2000.0, 100.0)):
        ctrl = SMCController(ref, rate_hz=rate, gains=Gains(preset="rule"))
        d = ctrl.design
        assert (d.c0, d.c1, d.c2, d.kx, d.ky) == (
            omega,
            omega**2,
            2 * omega,
            omega / 10,
            omega / 10,
        )
    d = SMCController(ref, rate_hz=100.0, gains=Gains(preset="paper")).design
    assert (d.c0, d.c1, d.c2, d.kx, d.ky) == (3.0, 25.0, 10.0, 1.0, 1.0)
    d = SMCController(ref, rate_hz=100.0).design  # the rule is the default
    assert (d.c0, d.c1, d.c2, d.kx, d.ky) == (30.0, 900.0, 60.0, 3.0, 3.0)


def test_the_rule_tracks_the_sine_within_the_issue_s_target_at_100_hz():
    from agvsmc.paths import make_trajectory
    from agvsmc.sim import simulate

    # nominal vehicle from rest at the origin: the paper's gains leave 6.9e-4 m late error
    # at 100 Hz; the rule's surfaces (30 1/s) and outer loop (3 1/s) are to hold 1e-4 m
    result = simulate(
        make_trajectory("sine"), rate_hz=100.0, duration=20.0, gains=Gains.from_rule(100.0)
    )
    late = result.metrics["position_error_late_max"]
    assert late <= 1e-4
    assert result.metrics["saturation_time_after_1s"] == 0.0
    assert math.isfinite(result.metrics["chattering_left"])


def test_the_command_line_takes_the_rule_as_a_preset(cli, tmp_path):
    import json

    code, out, err = cli(
        "simulate", "--trajectory", "sine", "--rate", "100", "--gain", "preset=rule",
        "--gain", "c0=40", "--out", tmp_path / "r", "--json",
    )  # fmt: skip
    assert (code, err) == (0, "")
    summary = json.loads(out)
    gains = summary["config"]["controller"]["options"]["gains"]
    assert (gains["preset"], gains["c0"], gains["c1"]) == ("rule", 40.0, None)
    assert summary["metrics"]["position_error_late_max"] <= 1e-4
    code, out, err = cli(
        "simulate", "--trajectory", "sine", "--gain", "preset=fast", "--out", tmp_path / "s"
    )
    assert code == 2 and err.startswith("agvsmc: error: gains: preset must be one of")


def test_a_saturated_start_recovers_within_the_documented_time():
    """docs/design-rule.md, "The saturated start": a vehicle at a corner of the +-20 % box
    with the 0.1 N m load starts 1 m and 30 degrees off the sine; with the rule's gains at
    1 kHz its first voltages clip for about 1.4 s, and it is within 1 mm of the path from
    3.5 s on (the test allows 4 s), its disturbance estimate bounded meanwhile."""
    from agvsmc.control import SMCController
    from agvsmc.paths import make_trajectory
    from agvsmc.plant import DiscretePlant, State
    from agvsmc.plant.discrete import plant_step

    ref = make_trajectory("sine")
    true = VehicleParams(M=24.0, J_z=7.68, J=0.006, m=1.2, k_T=0.0024, k_R=2.4, k_e=0.4)
    T, load = 1e-3, 0.1
    ctrl = SMCController(ref, rate_hz=1000.0, gains=Gains(preset="rule"))
    plant = DiscretePlant.from_params(true, T)
    x = State(0.0, -1.0, -math.radians(30.0), 0.0, 0.0, 0.0, 0.0)
    clipped, errors, f3, f4 = [], [], [], []
    for k in range(4500):
        u_l, u_r = ctrl.step(k * T, x)
        f3.append(abs(ctrl.memory.f3))
        f4.append(abs(ctrl.memory.f4))
        clipped.append(max(abs(u_l), abs(u_r)) == 24.0)
        x = plant_step(plant, x, u_l - true.k_R * load, u_r - true.k_R * load)
        xd, yd = ref.derivatives((k + 1) * T)
        errors.append(math.hypot(x.X - xd[0], x.Y - yd[0]))
    assert all(clipped[:100]) and not any(clipped[1400:])  # at the limit for about 1.4 s
    assert max(errors[4000:]) < 1e-3 < max(errors[3000:])
    assert errors[0] > 0.9
    # the estimate is held to what the whole voltage range moves s3, s4 by in one sample
    # (2 x 24 V x the next sample's input gain of the nominal ZOH model, rule gains at
    # 1 kHz: c0 = 100, c1 = 1e4, c2 = 200); unbounded it wound up to 2787 and 4989
    zoh = DiscretePlant.from_params(VehicleParams(), T)
    b3 = 48.0 * abs(100.0 * zoh.gam_v[0] + zoh.gam_v[1])
    b4 = 48.0 * abs(1e4 * zoh.gam_a[0] + 200.0 * zoh.gam_a[1] + zoh.gam_a[2])
    assert max(f3) == pytest.approx(b3, rel=1e-12) and max(f4) == pytest.approx(b4, rel=1e-12)
    assert 5.0 < b3 < 10.0 and 5.0 < b4 < 15.0


def test_with_a_measured_state_the_rule_stays_below_the_fix_rate():
    from agvsmc.sensing import Sensors

    # 0.3 x the pose-fix rate (the estimate's correction), the outer loop at least 1 1/s
    assert inner_bandwidth(1000.0, sensors=Sensors.default()) == pytest.approx(6.0, rel=1e-15)
    fast = Sensors(exact=False, pose=True, pose_rate=50.0)
    assert inner_bandwidth(1000.0, sensors=fast) == pytest.approx(15.0, rel=1e-15)
    odometry = Sensors(exact=False, gyro=True)  # no fixes: 0.3 x 20 Hz
    assert inner_bandwidth(100.0, sensors=odometry) == pytest.approx(6.0, rel=1e-15)
    assert inner_bandwidth(1000.0, sensors=Sensors()) == 100.0  # exact: the state itself
    assert rule_gains(1000.0, sensors=Sensors.default()) == pytest.approx(
        {"kx": 1.0, "ky": 1.0, "c0": 6.0, "c1": 36.0, "c2": 12.0}, rel=1e-15
    )
    assert rule_gains(10.0)["kx"] == 1.0  # 3 / 10 would be slower than the baselines' 1 1/s


def test_a_run_and_a_real_time_loop_design_the_same_controller_for_the_same_sensors():
    from agvsmc.control import SMCController
    from agvsmc.paths import make_trajectory
    from agvsmc.sensing import Sensors
    from agvsmc.sim import RunConfig

    ref = make_trajectory("sine")
    for sensors in (Sensors.default(), Sensors()):
        config = RunConfig.from_sources(
            None, {"sensors": sensors, "controller.options.gains.preset": "rule"}, reference=ref
        )
        run = config.build_controller()
        loop = SMCController(ref, sensors=sensors, gains=Gains(preset="rule"))
        assert run.design == loop.design
    assert (run.design.c0, run.design.kx) == (100.0, 10.0)  # the exact state: 1 kHz's rule
    default = RunConfig.from_sources(None, {"sensors": Sensors.default()}, reference=ref)
    assert default.build_controller().design.c0 == 6.0  # the rule's default: 0.3 x 20 Hz
    paper = RunConfig.from_sources(
        None,
        {"sensors": Sensors.default(), "controller.options.gains.preset": "paper"},
        reference=ref,
    )
    assert paper.build_controller().design.c0 == 3.0  # the paper preset ignores the sensors
