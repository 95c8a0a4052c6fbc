"""Monte Carlo engine: reproducibility, invariances, specs, CLI."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest

from agvsmc import ParameterError, make_trajectory, simulate
from agvsmc.cli import main
from agvsmc.sim.metrics import METRIC_NAMES
from agvsmc.sim import (
    Disturbance,
    Noise,
    Uncertainty,
    parse_disturbance,
    parse_noise,
    run_montecarlo,
)
from agvsmc.plant import PHYSICAL, VehicleParams

REF = make_trajectory("sine")
SPEC = dict(
    runs=12,
    seed=7,
    uncertainty=Uncertainty(0.2),
    disturbance=Disturbance("random", 0.1),
    noise=Noise(voltage=0.05, position=1e-3),
    duration=1.0,
)


def test_seed_gives_identical_results_whatever_threads_and_chunks():
    a = run_montecarlo(REF, **SPEC, chunk=5, threads=1)
    b = run_montecarlo(REF, **SPEC, chunk=4096, threads=2)
    c = run_montecarlo(REF, **SPEC, chunk=1, threads=2)
    for other in (b, c):
        assert np.array_equal(a.metric_table, other.metric_table, equal_nan=True)
        assert np.array_equal(a.final, other.final) and np.array_equal(a.params, other.params)
    d = run_montecarlo(REF, **{**SPEC, "seed": 8})
    assert not np.array_equal(a.metric_table, d.metric_table, equal_nan=True)


def test_python_and_compiled_kernels_agree_with_noise():
    spec = {**SPEC, "runs": 3, "duration": 0.3}
    a = run_montecarlo(REF, **spec, compiled=True)
    b = run_montecarlo(REF, **spec, compiled=False)
    np.testing.assert_allclose(a.metric_table, b.metric_table, rtol=1e-12, atol=1e-15)


def test_a_nominal_vehicle_is_the_single_run():
    res = run_montecarlo(REF, runs=1, duration=2.0, record=1, decimate=1)
    run = simulate(REF, duration=2.0)
    for j, name in enumerate(METRIC_NAMES):
        expected = run.metrics[name]
        assert (
            np.isnan(res.metric_table[0, j])
            if expected is None
            else res.metric_table[0, j] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        ), name
    np.testing.assert_allclose(res.u_left[0], run.u_left, atol=1e-12)


def test_parameter_draws_follow_the_specification():
    res = run_montecarlo(
        REF, runs=2000, seed=3, uncertainty=Uncertainty({"M": 0.1, "k_e": 0.05}), duration=0.01
    )
    nominal = np.asarray(VehicleParams().physical)
    factors = res.params / nominal
    m, ke = PHYSICAL.index("M"), PHYSICAL.index("k_e")
    assert np.all(np.abs(factors[:, m] - 1) <= 0.1) and np.all(np.abs(factors[:, ke] - 1) <= 0.05)
    assert np.std(factors[:, m]) == pytest.approx(0.1 / np.sqrt(3), rel=0.05)  # uniform
    others = [j for j in range(len(PHYSICAL)) if j not in (m, ke)]
    assert np.all(factors[:, others] == 1.0)
    normal = run_montecarlo(
        REF, runs=4000, seed=3, uncertainty=Uncertainty(0.1, "normal"), duration=0.01
    )
    f = normal.params / nominal
    assert np.std(f[:, m]) == pytest.approx(0.1, rel=0.05) and np.max(np.abs(f - 1)) <= 0.3 + 1e-12


def test_a_load_holds_the_vehicle_back_and_a_negative_one_pushes_it():
    """A positive load opposes the motion (it acts as the voltage -k_R T on each wheel): on
    the line (motion towards +X, +Y) the loaded vehicle ends behind the free one, and one
    driven by a negative load ends ahead; the tracking error grows either way (the plain
    design, which does not estimate the load)."""
    line = make_trajectory("line")
    # 10 s: the free vehicle's start transient has decayed (4e-7 m late, 9e-3 m loaded)
    plain = dict(runs=1, duration=10.0, controller="discrete-nominal")
    free = run_montecarlo(line, **plain)
    held = run_montecarlo(line, **plain, disturbance=Disturbance("constant", 0.05))
    pushed = run_montecarlo(line, **plain, disturbance=Disturbance("constant", -0.05))
    assert held.final[0, 0] < free.final[0, 0] < pushed.final[0, 0]
    assert held.final[0, 1] < free.final[0, 1] < pushed.final[0, 1]
    late = METRIC_NAMES.index("position_error_late_max")
    assert (
        min(held.metric_table[0, late], pushed.metric_table[0, late])
        > 1.5 * free.metric_table[0, late]
    )


@pytest.mark.parametrize(
    "text,expected",
    [
        ("none", Disturbance()),
        ("constant:0.5", Disturbance("constant", 0.5)),
        ("sine:0.5,2", Disturbance("sine", 0.5, 2.0)),
        ("random:0.1", Disturbance("random", 0.1)),
    ],
)
def test_parse_disturbance(text, expected):
    assert parse_disturbance(text) == expected


@pytest.mark.parametrize(
    "call,message",
    [
        (
            lambda: parse_disturbance("sine:1"),
            "disturbance: expected none, constant:A, sine:A,F or random:A, got 'sine:1'",
        ),
        (
            lambda: parse_noise("volt=1"),
            "noise: expected NAME=STD with NAME one of voltage, position, "
            "heading, speed, acceleration, yaw_rate, yaw_acceleration; got 'volt=1'",
        ),
        (lambda: parse_noise("voltage=-1"), "noise: voltage must be in [0, 1e+06], got -1"),
        (lambda: Uncertainty(1.0), "uncertainty: r error 1 would allow a non-positive parameter"),
        (
            lambda: Uncertainty({"mass": 0.1}).relative(),
            "uncertainty: unknown parameter 'mass'; choose from r, l, J, M, m, J_z, k_T, k_R, k_e",
        ),
        (lambda: run_montecarlo(REF, runs=0), "runs must be in [1, 1e+06], got 0"),
        (lambda: run_montecarlo(REF, runs=10.5), "runs must be an integer, got 10.5"),
        (lambda: run_montecarlo(REF, runs=1, seed=-1), "seed must be in [0, 9.22337e+18), got -1"),
        (
            lambda: run_montecarlo(REF, runs=1, duration=1e9),
            "duration * rate_hz must be at most 5e+06 samples, got 1e+12",
        ),
        (
            lambda: run_montecarlo(REF, runs=1, x0=(0, 0.5)),
            "x0 must be X,Y,THETA (3 numbers), got 2",
        ),
        (
            lambda: run_montecarlo(REF, runs=1, x0_spread=(1e308, 0)),
            "x0_spread.position must be in [0, 1e+07], got 1e+308",
        ),
        (lambda: parse_noise("voltage=1,voltage=2"), "noise: voltage given twice"),
        (
            lambda: parse_noise(""),
            "noise: expected NAME=STD with NAME one of voltage, position, "
            "heading, speed, acceleration, yaw_rate, yaw_acceleration; got ''",
        ),
        (
            lambda: Disturbance("random", -1.0),
            "disturbance: the random amplitude is a standard deviation and must be >= 0, got -1",
        ),
        (
            lambda: run_montecarlo(REF, runs=1, x0_spread=(1, 2, 3)),
            "x0_spread must be 2 numbers (position, heading), got 3",
        ),
        (
            lambda: run_montecarlo(REF, runs=1, threads=0),
            "threads must be in [1, 2.14748e+09), got 0",
        ),
        (
            lambda: run_montecarlo(
                REF, runs=200, duration=0.01, uncertainty=Uncertainty({"r": 0.9999})
            ),
            "uncertainty: vehicle 95 of the Monte Carlo draws r = 4.79965e-05, which must be in "
            "[0.001, 10]; narrow the uncertainty of r",
        ),
        (
            lambda: run_montecarlo(
                REF,
                runs=200,
                duration=0.01,
                vehicle=VehicleParams(k_T=3e-7),
                uncertainty=Uncertainty({"k_T": 0.5}),
            ),
            "uncertainty: vehicle 7 of the Monte Carlo draws k_T/k_R = 9.08243e-08 s, which must be "
            ">= 1e-07 s; narrow the uncertainty of k_T and k_R",
        ),
    ],
)
def test_bad_specs(call, message):
    with pytest.raises(ParameterError) as exc:
        call()
    assert str(exc.value) == message


def test_cli_montecarlo(capsys, tmp_path):
    out = tmp_path / "mc"
    code = main(
        [
            "montecarlo",
            "--trajectory",
            "line",
            "--runs",
            "20",
            "--uncertainty",
            "0.1",
            "--disturbance",
            "sine:0.1,1",
            "--noise",
            "voltage=0.02",
            "--seed",
            "4",
            "--duration",
            "1",
            "--out",
            str(out),
            "--json",
        ]
    )
    stdout, err = capsys.readouterr()
    # no progress bar when stderr is not a terminal; one line if the engine compiles first;
    # the vehicles start 1 m behind the line and have not caught up after 1 s, most of
    # which the rule's fast surfaces spend at the voltage limit
    warning = (
        "agvsmc: warning: 20 of 20 vehicles were at the voltage limit for more than 5 % of "
        "the run\nagvsmc: warning: 20 of 20 vehicles lost tracking (late error above 0.1 m)\n"
    )
    assert code == 0 and err in (
        warning,
        "agvsmc: compiling the batch engine (once, about 20 s)\n" + warning,
    )
    assert sorted(os.listdir(out)) == ["montecarlo.png", "runs.parquet", "summary.json"]
    df = pd.read_parquet(out / "runs.parquet")
    assert len(df) == 20 and list(df.columns[:10]) == ["vehicle", *PHYSICAL]
    summary = json.loads((out / "summary.json").read_text())
    assert json.loads(stdout) == summary and summary["runs"] == 20
    late = df["position_error_late_max"]
    assert late.min() > 0.1
    assert summary["metrics"]["position_error_late_max"]["q50"] == pytest.approx(late.median())
    again = run_montecarlo(
        make_trajectory("line"),
        runs=20,
        seed=4,
        uncertainty=Uncertainty(0.1),
        disturbance=Disturbance("sine", 0.1, 1.0),
        noise=Noise(voltage=0.02),
        duration=1.0,
    )
    np.testing.assert_array_equal(late.to_numpy(), again.metrics["position_error_late_max"])


def test_cli_montecarlo_bad_input(capsys, tmp_path):
    code = main(
        [
            "montecarlo",
            "--trajectory",
            "line",
            "--runs",
            "5",
            "--noise",
            "x=1",
            "--out",
            str(tmp_path / "mc"),
        ]
    )
    _, err = capsys.readouterr()
    assert code == 2 and err.startswith("agvsmc: error: noise: expected NAME=STD")
    assert not (tmp_path / "mc").exists()


def test_cli_initial_pose_spread(capsys, tmp_path):
    code = main(
        [
            "montecarlo",
            "--trajectory",
            "line",
            "--runs",
            "50",
            "--duration",
            "0.1",
            "--x0",
            "1,2,0.5",
            "--x0-spread",
            "0.1,0.05",
            "--out",
            str(tmp_path / "a"),
        ]
    )
    assert code == 0
    df = pd.read_parquet(tmp_path / "a" / "runs.parquet")
    assert abs(df["x0"].mean() - 1.0) < 0.05 and abs(df["theta0"].mean() - 0.5) < 0.03
    assert 0.05 < df["y0"].std() < 0.15
    capsys.readouterr()
    code = main(
        [
            "montecarlo",
            "--trajectory",
            "line",
            "--runs",
            "5",
            "--x0-spread",
            "1",
            "--out",
            str(tmp_path / "b"),
        ]
    )
    _, err = capsys.readouterr()
    assert code == 2 and err == (
        "agvsmc: error: argument --x0-spread: expected two numbers A,B, got '1'\n"
    )
