"""Closed-loop simulation, metrics, the result object and `agvsmc simulate`."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pandas as pd
import pytest

from agvsmc import ParameterError
from agvsmc.cli import main
from agvsmc.control import Gains
from agvsmc.sim.metrics import first_time_within, settling_time
from agvsmc.sim import COLUMNS, simulate
from agvsmc.paths import make_trajectory
from agvsmc.plant.frames import wrap_angle
from agvsmc.plant import VehicleParams


@pytest.fixture(scope="module")
def paper_runs():
    """The three paper references at 1 kHz, 20 s, with and without feedforward."""
    out = {}
    for name in ("line", "sine", "function"):
        ref = make_trajectory(name)
        out[name] = (
            simulate(ref, controller="continuous"),
            simulate(ref, feedforward=False, controller="continuous"),
        )
    return out


@pytest.mark.parametrize("name", ["line", "sine", "function"])
def test_paper_trajectories_are_tracked(paper_runs, name):
    run, _ = paper_runs[name]
    assert run.metrics["position_error_final"] < 2e-2
    assert run.metrics["position_error_late_max"] < 3e-2  # sine 2.7e-2: sampling-limited
    assert run.metrics["peak_voltage"] <= 24.0
    assert np.hypot(run.e_x[-1], run.e_y[-1]) == run.metrics["position_error_final"]


def test_feedforward_beats_no_feedforward_on_the_sine(paper_runs):
    run, naive = paper_runs["sine"]
    for key in ("position_error_final", "position_error_late_max", "position_error_rms"):
        assert run.metrics[key] < naive.metrics[key]
    assert run.metrics["position_error_late_max"] < 0.1 * naive.metrics["position_error_late_max"]


def test_result_series_are_consistent(paper_runs):
    r, _ = paper_runs["function"]
    n = 20_001
    assert all(getattr(r, c).shape == (n,) for c in COLUMNS)
    np.testing.assert_array_equal(r.t, np.arange(n) * 1e-3)
    np.testing.assert_allclose(r.e_x, r.x - r.x_d, atol=1e-15)
    np.testing.assert_allclose(r.e_v, r.v - r.v_d, atol=1e-15)
    assert np.all((r.theta > -math.pi) & (r.theta <= math.pi))
    assert np.all((r.e_theta > -math.pi) & (r.e_theta <= math.pi))
    ref = make_trajectory("function").evaluate(r.t)
    np.testing.assert_allclose(r.x_d, ref[0, 0], atol=1e-13)
    np.testing.assert_allclose(r.y_d, ref[1, 0], atol=1e-13)


def test_frame_csv_and_summary(paper_runs, tmp_path):
    r, _ = paper_runs["line"]
    df = r.to_frame()
    assert list(df.columns) == list(COLUMNS)
    path = tmp_path / "ts.csv"
    r.to_csv(path)
    back = pd.read_csv(path)
    assert list(back.columns) == list(COLUMNS)
    np.testing.assert_allclose(back["u_left"], r.u_left, rtol=1e-9, atol=1e-12)
    s = r.summary()
    assert s["config"]["reference"] == {"name": "line", "x": "t + 1", "y": "t"}
    assert s["config"]["controller"]["options"]["law"]["name"] == "improved"
    assert s["config"]["rate_hz"] == 1000.0 and s["config"]["duration"] == 20.0
    json.dumps(s, allow_nan=False)


def test_determinism():
    a = simulate(make_trajectory("circle"), duration=2.0)
    b = simulate(make_trajectory("circle"), duration=2.0)
    for c in COLUMNS:
        np.testing.assert_array_equal(getattr(a, c), getattr(b, c))


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"duration": -1.0}, "duration must be > 0, got -1"),
        ({"duration": 1e-5}, "duration must cover at least one sample period (0.001 s), got 1e-05"),
        ({"x0": (0.0, 1.0)}, "x0 must be X,Y,THETA (3 numbers), got 2"),
        ({"x0": (0.0, 1.0, float("inf"))}, "x0.theta must be finite, got inf"),
    ],
)
def test_bad_simulation_arguments(kwargs, message):
    with pytest.raises(ParameterError) as exc:
        simulate(make_trajectory("sine"), **kwargs)
    assert str(exc.value) == message


def test_plant_mismatch_is_recorded_in_the_configuration():
    """The true plant and the nominal design are both in the configuration; what the
    mismatch does to the run is asserted in numbers in test_derivations.py."""
    heavy = simulate(make_trajectory("sine"), duration=0.5, plant=VehicleParams(M=30.0))
    assert heavy.config["plant"]["M"] == 30.0 and heavy.config["vehicle"]["M"] == 20.0
    assert heavy.params[0].tolist() == list(VehicleParams(M=30.0).physical)


# --- metrics on hand-made series ----------------------------------------------------


def _stream(t, e_x, e_y, e_th, e_v, s3, s4, u_l, u_r, u_max=24.0, has_position=True):
    from agvsmc.sim.metrics import N_ACC, metrics_dict, metrics_result, metrics_start, metrics_step

    acc = [0.0] * N_ACC
    dt = t[1] - t[0]
    metrics_start(acc, t[0], dt, t[0] + 0.5 * (t[-1] - t[0]), e_v[0], e_th[0], u_max, has_position)
    for k in range(len(t)):
        metrics_step(acc, t[k], e_x[k], e_y[k], e_th[k], e_v[k], s3[k], s4[k], u_l[k], u_r[k])
    return metrics_dict(metrics_result(acc))


def test_metric_definitions():
    t = np.arange(6) * 0.5
    e_x = np.array([3.0, 0.0, 0.0, 0.0, 0.3, 0.0])
    e_y = np.array([4.0, 1.0, 0.0, 0.0, 0.4, 0.1])
    e_v = np.array([1.0, 0.5, 0.03, 0.01, -0.025, 0.001])  # leaves the 2 % band again at t = 2
    e_th = np.array([0.5, 0.2, 0.005, 0.001, 0.002, 0.0])
    s3 = np.array([0.0, -4.0, -2.0, -0.5, -0.03, 0.0])  # peak at t = 0.5
    s4 = np.array([2.0, 1.0, 0.5, 0.1, 0.05, 0.03])  # never within 1 %
    u = np.array([0.0, 2.0, -1.0, -1.0, 24.0, 3.0])
    m = _stream(t, e_x, e_y, e_th, e_v, s3, s4, u, -u)
    assert m["position_error_max"] == 5.0 and m["position_error_final"] == pytest.approx(0.1)
    assert m["position_error_rms"] == pytest.approx(math.sqrt((25 + 1 + 0 + 0 + 0.25 + 0.01) / 6))
    assert m["position_error_late_max"] == pytest.approx(0.5)  # t >= 1.25: 0, 0.5, 0.1
    assert m["heading_error_max"] == 0.5
    assert m["settling_time_v"] == 2.5  # band 0.02: last outside at t = 2
    assert m["settling_time_theta"] == 1.0  # band 0.01: last outside at t = 0.5
    assert (m["reaching_time_s3"], m["reaching_level_s3"]) == (2.0, 0.04)
    assert (m["reaching_time_s4"], m["reaching_level_s4"]) == (None, 0.02)
    assert m["chattering_left"] == pytest.approx((2 + 3 + 0 + 25 + 21) / 2.5)
    assert m["control_energy"] == pytest.approx(2 * 0.5 * (0 + 4 + 1 + 1 + 576))
    assert m["saturation_time_left"] == 0.5 and m["peak_voltage"] == 24.0


def test_time_at_the_limit_after_the_first_second():
    """Each sample's voltage is held for one period (the last one for none); the late count
    takes the samples from t = 1 s on (inclusive) where either wheel is at the limit."""
    t = np.arange(6) * 0.5
    z = np.zeros(6)
    u_l = np.array([24.0, 24.0, 24.0, 0.0, 0.0, 0.0])
    u_r = np.array([0.0, 0.0, 0.0, -24.0, 0.0, -24.0])
    m = _stream(t, z, z, z, z, z, z, u_l, u_r)
    assert (m["saturation_time_left"], m["saturation_time_right"]) == (1.5, 0.5)
    assert m["saturation_time_after_1s"] == 1.0  # left at t = 1, right at t = 1.5
    both = _stream(t, z, z, z, z, z, z, u_l, -u_l)  # both wheels at once count once
    assert both["saturation_time_after_1s"] == 0.5


def test_metrics_without_a_position_reference():
    t = np.arange(3) * 1.0
    z = np.zeros(3)
    m = _stream(t, z * np.nan, z * np.nan, z + 1, z + 1, z, z, z, z, has_position=False)
    assert m["position_error_rms"] is None and m["position_error_late_max"] is None
    assert m["settling_time_v"] is None and m["heading_error_rms"] == 1.0


def test_offline_helpers():
    t = np.arange(6) * 0.5
    e = np.array([1.0, 0.5, 0.03, 0.01, -0.025, 0.001])
    assert settling_time(t, e, 0.02) == 2.5
    assert settling_time(t, np.array([0, 0, 0, 0, 0, 1.0]), 0.1) is None
    assert first_time_within(t, e, 0.02) == 1.5
    assert first_time_within(t, e, 1e-6) is None


# --- agvsmc simulate ----------------------------------------------------------------


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_simulate_writes_the_three_files(capsys, tmp_path):
    out = tmp_path / "o"
    code, stdout, err = run_cli(
        capsys,
        "simulate",
        "--x",
        "t",
        "--y",
        "sin(t)",
        "--duration",
        "3",
        "--rate",
        "500",
        "--x0",
        "0,0.1,0.2",
        "--gain",
        "preset=paper",
        "--out",
        out,
        "--json",
    )
    assert sorted(os.listdir(out)) == ["summary.json", "timeseries.csv", "tracking.png"]
    summary = json.loads((out / "summary.json").read_text())
    # 3 s from rest behind a reference that starts at 1.4 m/s: with the paper's slow
    # surfaces still catching up late on (the rule's: 8 mm)
    late = summary["metrics"]["position_error_late_max"]
    assert late > 0.1 and (code, err) == (
        0,
        f"agvsmc: warning: tracking was lost: late error {late:.3g} m (above 0.1 m)\n",
    )
    assert json.loads(stdout) == summary
    lib = simulate(
        make_trajectory("sine"),
        duration=3.0,
        rate_hz=500.0,
        x0=(0.0, 0.1, 0.2),
        gains=Gains(preset="paper"),
    )
    for key, value in lib.metrics.items():
        assert (
            summary["metrics"][key] == pytest.approx(value, rel=1e-12, abs=1e-300)
            if value is not None
            else summary["metrics"][key] is None
        )
    assert summary["config"]["reference"] == {"name": "custom", "x": "t", "y": "sin(t)"}
    assert summary["config"]["x0"] == [0.0, 0.1, 0.2]
    df = pd.read_csv(out / "timeseries.csv")
    assert list(df.columns) == list(COLUMNS) and len(df) == 1501
    np.testing.assert_allclose(df["s4"], lib.s4, rtol=1e-9, atol=1e-12)
    assert (out / "tracking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv,message",
    [
        (
            ["--trajectory", "spiral"],
            "unknown trajectory 'spiral'; choose from line, sine, function, "
            "circle, figure-eight, l-turn, lane-change, warehouse-loop, dock",
        ),
        (["--x", "t"], "--x needs --y"),
        (["--trajectory", "sine", "--y", "t"], "--y goes with --x, not with --trajectory"),
        (
            ["--x", "t", "--y", "t.__class__"],
            "--y: attribute access 't.__class__' at column 1 is "
            "not allowed (use numbers, t, pi, e, + - * / ** and sin, cos, tan, exp, log, sqrt, abs, "
            "tanh, sinh, cosh, atan, asin, acos)",
        ),
        (
            ["--x", "t", "--y", "log(t)"],
            "trajectory custom: not finite at t = 0 s (derivatives up to order 4 must be)",
        ),
        (
            ["--trajectory", "sine", "--law", "magic"],
            "unknown reaching law 'magic'; choose from "
            "constant, exponential, power, quick-power, double-power, improved",
        ),
        (
            ["--trajectory", "sine", "-p", "alpha=0.5"],
            "improved: alpha must be in (1, 100], got 0.5",
        ),
        (
            ["--trajectory", "sine", "--gain", "c9=1"],
            "gains: unknown key 'c9'; its keys are preset, kx, ky, c0, c1, c2, v_blend",
        ),
        (
            ["--trajectory", "sine", "--vehicle", "M=-1"],
            "vehicle: M must be in [0.001, 1e+06], got -1",
        ),
        (
            ["--trajectory", "sine", "--vehicle", "u_max=1e308"],
            "vehicle: u_max must be in (0, 10000], got 1e+308",
        ),
        (
            ["--trajectory", "sine", "--vehicle", "k_T=1e-300"],
            "vehicle: k_T must be in [1e-09, 1000], got 1e-300",
        ),
        (
            ["--trajectory", "sine", "--vehicle", "k_T=1e-9"],
            "vehicle: the electrical time constant k_T/k_R = 5e-10 s must be >= 1e-07 s (k_T=1e-09, k_R=2)",
        ),
        (["--trajectory", "sine", "--rate", "5"], "rate_hz must be in [10, 100000], got 5"),
        (["--trajectory", "sine", "--duration", "nan"], "duration must be finite, got nan"),
        (["--trajectory", "sine", "--x0", "1,2"], "argument --x0: expected X,Y,THETA, got '1,2'"),
        (
            ["--trajectory", "sine", "--trajectory", "line", "--x", "t"],
            "argument --x: not allowed with argument --trajectory",
        ),
    ],
)
def test_cli_simulate_bad_input(capsys, tmp_path, argv, message):
    out = tmp_path / "o"
    code, stdout, err = run_cli(capsys, "simulate", *argv, "--out", out)
    assert (code, stdout, err) == (2, "", f"agvsmc: error: {message}\n")
    assert not out.exists()


def test_controller_overflow_and_nan_are_errors():
    from agvsmc.control import Gains
    from agvsmc.errors import NumericalError
    from agvsmc.laws import DoublePowerLaw

    rest = "X=0, Y=0, theta=0, v=0, dv_dt=0, omega=0, domega_dt=0"
    with pytest.raises(NumericalError) as exc:
        simulate(
            make_trajectory("sine"),
            law=DoublePowerLaw(alpha=2.0),
            gains=Gains(c1=1e300),
            duration=1.0,
        )
    assert str(exc.value) == (
        f"controller: the control law overflows float64 at t = 0 s for state {rest}"
    )
    with pytest.raises(NumericalError) as exc:
        simulate(make_trajectory("sine"), gains=Gains(kx=1e300), duration=1.0)
    assert str(exc.value) == f"controller: non-finite voltages at t = 0 s for state {rest}"


def test_initial_heading_is_wrapped():
    ref = make_trajectory("sine")
    a = simulate(ref, duration=2.0, x0=(0.0, 0.0, 1e17))
    b = simulate(ref, duration=2.0, x0=(0.0, 0.0, wrap_angle(1e17)))
    # the configuration keeps the heading as given (a Monte Carlo draws around it)
    assert (a.config["x0"][2], b.config["x0"][2]) == (1e17, wrap_angle(1e17))
    assert -math.pi < b.config["x0"][2] <= math.pi
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_cli_controller_option(capsys, tmp_path, mode):
    code, out, err = run_cli(
        capsys,
        "simulate",
        "--trajectory",
        "line",
        "--duration",
        "1",
        "--controller",
        mode,
        "--out",
        tmp_path / mode,
        "--json",
    )
    assert code == 0 and json.loads(out)["config"]["controller"]["name"] == mode


def test_cli_unknown_controller(capsys, tmp_path):
    code, out, err = run_cli(
        capsys,
        "simulate",
        "--trajectory",
        "line",
        "--controller",
        "digital",
        "--out",
        tmp_path / "x",
    )
    assert (code, out) == (2, "")
    assert (
        err
        == "agvsmc: error: unknown controller 'digital'; choose from discrete, discrete-nominal, continuous, continuous-switching, continuous-boundary, continuous-eso, kanayama, pure-pursuit, lqr, smc-sign, smc-boundary\n"
    )
    assert not (tmp_path / "x").exists()


def test_rms_error_does_not_overflow_for_huge_finite_errors():
    """e_p up to 1e300 m: the RMS is accumulated scaled by the running maximum (no null)."""
    big = np.array([1e300, 3e299, 0.0, 2e300])
    t = np.arange(4) * 1.0
    z = np.zeros(4)
    m = _stream(t, big, z, z, z, z, z, z, z)
    expected = 1e300 * math.sqrt((1 + 0.09 + 0 + 4) / 4)
    assert m["position_error_rms"] == pytest.approx(expected, rel=1e-15)
    assert m["position_error_max"] == 2e300
    small = _stream(t, big * 1e-300, z, z, z, z, z, z, z)["position_error_rms"]
    assert small == pytest.approx(expected * 1e-300, rel=1e-15)


def test_a_single_run_pickles_whatever_its_path():
    """A result keeps its reference for its warnings, but a pickle leaves it behind (a
    path class defined in a function cannot be pickled)."""
    import pickle

    from agvsmc import Trajectory

    class Local(Trajectory):
        pass

    run = simulate(make_trajectory("sine"), duration=1.0)
    object.__setattr__(run, "reference", Local.__new__(Local))
    back = pickle.loads(pickle.dumps(run))
    assert back.reference is None
    np.testing.assert_array_equal(back.x, run.x)


def test_a_run_and_a_monte_carlo_have_typed_series_of_their_shapes():
    """simulate gives a RunResult whose series are 1-D attributes of the class (typed, seen
    by IDEs and mypy), run_montecarlo an EnsembleResult whose series are 2-D: the recorded
    vehicles' samples; both are the columns of the recorded data."""
    import inspect

    from agvsmc.sim import EnsembleResult, RunResult, SimulationResult, run_montecarlo

    one = simulate(make_trajectory("sine"), duration=0.5)
    many = run_montecarlo(make_trajectory("sine"), runs=3, record=2, decimate=5, duration=0.5)
    assert type(one) is RunResult and type(many) is EnsembleResult
    assert isinstance(one, SimulationResult) and not one.ensemble and many.ensemble
    for j, name in enumerate(COLUMNS[1:], start=1):
        assert name in vars(RunResult) and name in vars(EnsembleResult), name  # declared
        assert inspect.getdoc(vars(RunResult)[name]), name
        assert getattr(one, name).shape == (len(one.t),)
        np.testing.assert_array_equal(getattr(one, name), one.data[0, :, j])
        assert getattr(many, name).shape == (2, len(many.t))
        np.testing.assert_array_equal(getattr(many, name), many.data[:, :, j])
    assert one.to_frame()["u_left"].tolist() == one.u_left.tolist()
