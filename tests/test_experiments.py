"""`reproduce` with every registered experiment: files, metrics and report agree."""

from __future__ import annotations

import json
import math

import numpy as np

import pytest

from agvsmc.paths import Setpoint
from agvsmc.report import reproduce
from agvsmc.studies import EXPERIMENTS
from agvsmc.laws import make_law
from agvsmc.sim import simulate
from agvsmc.control import Gains
from agvsmc.paths import make_trajectory

#: The paper's figures (Fig 5, Fig 6, the sampling study) run the paper's gains whatever
#: the default (docs/design-rule.md).
PAPER = Gains(preset="paper")


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    # every experiment at its defaults but the robustness Monte Carlo, at 100 vehicles a
    # row, and the sampling study's runs at its shortest, 10 s (make reproduce has the full
    # figures; the studies and renderers are the same); this keeps make test under 5 min
    out = tmp_path_factory.mktemp("results")
    paths = reproduce(
        out,
        settings={
            "robustness": {"runs": 100},
            "sampling": {"duration": 10.0},
            "sensing": {"runs": 100},
            "compare": {"runs": 10},
            "margins": {"runs": 10, "duration": 8.0, "tolerance": 0.2},
        },
    )
    return (
        out,
        paths,
        json.loads((out / "metrics.json").read_text()),
        (out / "report.md").read_text(),
    )


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_all_files(outputs):
    out, paths, metrics, report = outputs
    assert sorted(p.name for p in paths) == [
        "arrival.png",
        "compare.png",
        "fig4_reaching.png",
        "fig5_attitude.png",
        "fig6_tracking.png",
        "margins.png",
        "metrics.json",
        "report.md",
        "robustness.png",
        "sampling.png",
        "sensing.png",
    ]
    assert (
        list(metrics)
        == list(EXPERIMENTS)
        == [
            "fig4",
            "fig5",
            "fig6",
            "sampling",
            "robustness",
            "sensing",
            "compare",
            "arrival",
            "margins",
        ]
    )
    for name in (
        "fig4_reaching.png",
        "fig5_attitude.png",
        "fig6_tracking.png",
        "sampling.png",
        "robustness.png",
        "sensing.png",
        "compare.png",
        "arrival.png",
        "margins.png",
    ):
        assert f"]({name})" in report
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_fig5_numbers(outputs):
    _, _, metrics, report = outputs
    m = metrics["fig5"]
    assert (m["v_d"], m["theta_d"], m["rate_hz"]) == (1.0, 1.0, 10_000.0)
    run = simulate(
        Setpoint(1.0, 1.0),
        law=make_law("improved"),
        rate_hz=10_000.0,
        duration=10.0,
        controller="continuous",
        gains=PAPER,
    )
    imp = m["laws"]["improved"]
    assert imp["settling_time_theta"] == run.metrics["settling_time_theta"]
    assert imp["s4_0"] == run.s4[0] == -25.0  # s4(0) = c1 e_theta(0) = 25 * (0 - 1)
    assert imp["s3_0"] == run.s3[0] == -3.0  # s3(0) = c0 e_v(0) = 3 * (0 - 1)
    assert imp["law_time_s4"] == make_law("improved").time_to(-25.0, 0.25)
    for name, v in m["laws"].items():
        # the sampled loop reaches 1 % of |s(0)| close to the law's exact time
        assert v["reaching_time_s4"] == pytest.approx(v["law_time_s4"], rel=0.03)
        assert f"| {name} | {v['settling_time_v']:.3f} | {v['settling_time_theta']:.3f} |" in report


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_fig6_numbers(outputs):
    _, _, metrics, report = outputs
    m = metrics["fig6"]["references"]
    for name in ("line", "sine", "function"):
        ff = simulate(make_trajectory(name), controller="continuous", gains=PAPER).metrics
        assert m[name]["feedforward"]["position_error_final"] == ff["position_error_final"]
        assert ff["position_error_final"] < 2e-2
        assert (
            m[name]["feedforward"]["position_error_late_max"]
            < m[name]["no_feedforward"]["position_error_late_max"]
        )
    assert "all three end within 0.02 m of the reference" in report
    assert "feedforward lowers it on 3 of 3 references" in report


def test_fig5_degenerate_targets_do_not_crash():
    from agvsmc.report.sections import SECTIONS
    from agvsmc.studies import run_experiment

    res = run_experiment("fig5", v_d=0.0, theta_d=0.0, duration=1.0, rate=1000.0)
    assert res.metrics["laws"]["improved"]["settling_time_v"] == 0.0
    assert "no run has a reaching phase to compare" in SECTIONS["fig5"](res).text


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_sampling_numbers(outputs):
    _, _, metrics, report = outputs
    m = metrics["sampling"]["modes"]
    assert set(m) == {"continuous", "discrete"}
    duration = metrics["sampling"]["duration"]
    for rate in (100.0, 1000.0):
        run = simulate(
            make_trajectory("sine"),
            rate_hz=rate,
            duration=duration,
            controller="discrete",
            gains=PAPER,
        ).metrics
        row = next(r for r in m["discrete"]["improved"] if r["rate_hz"] == rate)
        # the study runs the compiled batch engine: the single run's numbers to rounding
        assert row["late_error"] == pytest.approx(run["position_error_late_max"], rel=1e-12)
    for mode in m:
        for law, rows in m[mode].items():
            assert [r["rate_hz"] for r in rows] == [
                100.0,
                200.0,
                500.0,
                1000.0,
                2000.0,
                5000.0,
                10000.0,
            ]
            assert (
                f"| {mode} | {law} | " + " | ".join(f"{r['late_error']:.2e}" for r in rows) + " |"
                in report
            )
    # the digital design is better than emulation at every rate and law
    for law in m["discrete"]:
        for d, c in zip(m["discrete"][law], m["continuous"][law]):
            assert d["late_error"] < c["late_error"]


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_robustness_numbers(outputs):
    from agvsmc.sim import Disturbance, Uncertainty, run_montecarlo

    _, _, metrics, report = outputs
    m = metrics["robustness"]
    assert (m["runs"], m["uncertainty"], m["load_torque"]) == (100, 0.2, 0.1)
    assert list(m["designs"]) == [
        "discrete-nominal",
        "discrete",
        "continuous",
        "continuous-switching",
        "continuous-boundary",
        "continuous-eso",
    ]
    again = run_montecarlo(
        make_trajectory("sine"),
        runs=100,
        seed=0,
        law=make_law("improved"),
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
        controller="discrete",
    )
    late = again.metrics["position_error_late_max"][~again.diverged]
    row = m["designs"]["discrete"]
    assert row["late_error"]["q50"] == pytest.approx(float(np.quantile(late, 0.5)), rel=1e-12)
    assert row["late_error"]["max"] == pytest.approx(float(np.max(late)), rel=1e-12)
    assert row["failures"] == int(np.count_nonzero(again.failed)) == 0
    lost = int(np.count_nonzero(again.failed & ~again.diverged))
    assert f"| robust discrete | {lost} / {int(np.count_nonzero(again.diverged))} | " in report
    plain = run_montecarlo(
        make_trajectory("sine"),
        runs=100,
        seed=0,
        law=make_law("improved"),
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
        controller="discrete-nominal",
    )
    failed = int(np.count_nonzero(plain.failed))
    assert f"| plain discrete | {failed} / {int(np.count_nonzero(plain.diverged))} | " in report
    # the plain design loses many vehicles (lost the path counts as failed), diverges none
    assert m["designs"]["discrete-nominal"]["failures"] == failed > 20
    assert m["designs"]["discrete-nominal"]["diverged"] == 0
    # the nominal reference point is the single-run result
    assert m["nominal"]["discrete"]["late_error"] == pytest.approx(
        simulate(make_trajectory("sine")).metrics["position_error_late_max"], rel=1e-12
    )
    assert m["nominal"]["discrete-nominal"]["late_error"] == pytest.approx(
        simulate(make_trajectory("sine"), controller="discrete-nominal").metrics[
            "position_error_late_max"
        ],
        rel=1e-12,
    )
    assert "Options: runs = 100, uncertainty = 0.2, load = 0.1, seed = 0." in report


def test_robustness_renders_with_no_uncertainty_and_nothing_reached():
    """0 is an allowed uncertainty; with the load alone the plain design never reaches s3
    (median None), the robust one holds."""
    from agvsmc.report.sections import SECTIONS
    from agvsmc.studies import run_experiment

    res = run_experiment("robustness", runs=10, uncertainty=0.0, load=0.1)
    assert res.options == {"runs": 10, "uncertainty": 0.0, "load": 0.1, "seed": 0}
    assert res.metrics["designs"]["discrete-nominal"]["reaching_time_s3"]["q50"] is None
    text = SECTIONS["robustness"](res).text
    assert res.metrics["designs"]["discrete"]["failures"] == 0
    assert "| robust discrete | 0 / 0 | " in text


@pytest.mark.parametrize(
    "settings,message",
    [
        ({"runs": 10.5}, "robustness: runs must be an integer, got 10.5"),
        ({"runs": 5}, "robustness: runs must be in [10, 1e+06], got 5"),
        ({"seed": -1}, "robustness: seed must be in [0, 2.14748e+09), got -1"),
    ],
)
def test_integer_options_refuse_fractions(settings, message):
    from agvsmc import ParameterError
    from agvsmc.studies import run_experiment

    with pytest.raises(ParameterError) as exc:
        run_experiment("robustness", **settings)
    assert str(exc.value) == message


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_sensing_numbers(outputs):
    from agvsmc.sensing import EstimatorTuning, Sensors
    from agvsmc.sim import Disturbance, Uncertainty, run_montecarlo

    _, _, metrics, report = outputs
    m = metrics["sensing"]
    # the nominal encoders-only run is the single run the library gives
    row = m["nominal"]["encoders @ 1000 Hz"]["on"]
    again = simulate(make_trajectory("sine"), sensors=Sensors(exact=False))
    assert row["late_error"] == pytest.approx(again.metrics["position_error_late_max"], rel=1e-12)
    assert row["late_rms"] == pytest.approx(again.metrics["position_error_late_rms"], rel=1e-12)
    # the realistic case: 100 vehicles of the same draw, and the report says what it found
    on = m["realistic"]["estimator on"]
    res = run_montecarlo(
        make_trajectory("sine"),
        runs=100,
        seed=0,
        uncertainty=Uncertainty(m["uncertainty"]),
        disturbance=Disturbance("constant", 0.1),
        sensors=Sensors.default(),
        estimator=EstimatorTuning(),
    )
    assert on["late_rms"] == float(np.median(res.metrics["position_error_late_rms"]))
    assert on["failures"] == int(np.count_nonzero(res.failed))
    assert f"the median late RMS error is {on['late_rms']:.3g} m" in report
    # without the estimator, finite differences at 1 kHz lose the path
    assert m["realistic"]["estimator off"]["failures"] == 100
    assert [r["fix_rate"] for r in m["fix_rate"]["rows"]] == [5.0, 10.0, 20.0, 50.0, 100.0]


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_compare_numbers(outputs):
    """The comparison's rows are the runs themselves, and its verdict is the rows' ranking
    recomputed here."""
    from agvsmc import run_montecarlo
    from agvsmc.sim.config import Disturbance, Uncertainty

    _, _, metrics, report = outputs
    m = metrics["compare"]
    rows = m["rows"]
    # four paths at two rates, and the three harder cases at 100 Hz; nominal and MC
    assert len(rows) == 11 * (4 * 2 + 3) * 2 and m["runs"] == 10
    # one row recomputed: kanayama on the sine at 100 Hz, Monte Carlo
    row = next(
        r
        for r in rows
        if (r["path"], r["controller"], r["rate_hz"], r["case"])
        == ("sine", "kanayama", 100.0, "monte carlo")
    )
    res = run_montecarlo(
        make_trajectory("sine"),
        runs=10,
        controller="kanayama",
        rate_hz=100.0,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
    )
    late = res.metrics["position_error_late_max"]
    assert row["late_error"] == pytest.approx(float(np.median(late)), rel=1e-12)
    assert row["late_error_q95"] == pytest.approx(float(np.quantile(late, 0.95)), rel=1e-12)
    assert row["failures"] == int(np.count_nonzero(res.failed))
    # the harder cases are what their labels say: the default sensors, +-40 %, a route
    from agvsmc.paths import make_route
    from agvsmc.sensing import Sensors

    for label, changes in (
        ("sine, default sensors", {"sensors": Sensors.default()}),
        ("sine, +-40 %", {"uncertainty": Uncertainty(0.4)}),
    ):
        row = next(
            r
            for r in rows
            if (r["path"], r["controller"], r["case"]) == (label, "lqr", "monte carlo")
        )
        res = run_montecarlo(
            make_trajectory("sine"),
            **{
                "runs": 10,
                "controller": "lqr",
                "rate_hz": 100.0,
                "uncertainty": Uncertainty(0.2),
                "disturbance": Disturbance("constant", 0.1),
                **changes,
            },
        )
        late = res.metrics["position_error_late_max"]
        assert row["rate_hz"] == 100.0
        assert row["late_error_q95"] == pytest.approx(float(np.quantile(late, 0.95)), rel=1e-12)
    route = make_route("lane-change")
    lane = [r for r in rows if r["path"] == "lane-change"]
    assert {r["rate_hz"] for r in lane} == {100.0} and len(lane) == 22
    assert all(math.isfinite(r["goal_heading"]) for r in lane if r["failures"] == 0)
    assert route.end_time > 30.0  # (a run of its own length: the comparison's ROUTE_SETTLE)
    # the verdict: rank by (failures, error) per case
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["path"], r["rate_hz"], r["case"]), []).append(r)

    def error(r):  # a route (it stops) on its moving error, any other path its late error
        key = "moving_error" if r["goal_heading"] is not None else "late_error"
        e = r[key] if r["case"] == "nominal" else r[key + "_q95"]
        return math.inf if e is None else e

    criteria = (
        (error, 0.0),
        (lambda r: r["energy"], 0.0),
        (lambda r: r["saturation_time"], 0.01),
        (lambda r: r["chattering"], 0.0),
    )

    def first(g):  # the rule as compare.md states it: fewest failures, then the error with
        # 10 % a tie, broken on energy, time at the limit (or 0.01 s) and chattering
        g = [r for r in g if r["failures"] == min(x["failures"] for x in g)]
        for value, floor in criteria:
            best = min(value(r) for r in g)
            g = [r for r in g if value(r) <= best + max(0.1 * value(r), floor)]
        return min(g, key=error)

    def shares(a, b):  # tied on every criterion: the same rank
        return a["failures"] == b["failures"] and all(
            abs(v(a) - v(b)) <= max(0.1 * max(v(a), v(b)), floor) for v, floor in criteria
        )

    def wins_case(g):
        top = first(g)
        ours = [r for r in g if r["controller"] == "discrete"][0]
        return top["controller"] == "discrete" or shares(ours, top)

    wins = sum(wins_case(g) for g in groups.values())
    assert (m["verdict"]["wins"], m["verdict"]["cases"]) == (wins, 22)
    assert len(m["verdict"]["beaten"]) == 22 - wins
    assert f"ranks first in {wins} of 22 cases" in report
    assert "](compare.png)" in report


def test_compare_command_writes_its_files(cli, tmp_path):
    import pandas as pd

    code, out, err = cli(
        "compare",
        "--trajectory",
        "circle",
        "--controllers",
        "kanayama,lqr",
        "--runs",
        "3",
        "--duration",
        "6",
        "--rate",
        "200",
        "--out",
        tmp_path / "c",
    )
    assert code == 0 and out.endswith("(see compare.md)\n")
    frame = pd.read_csv(tmp_path / "c" / "compare.csv")
    assert list(frame["controller"]) == ["kanayama", "kanayama", "lqr", "lqr"]
    # the spelling: smc is the SMC as built
    code, out, err = cli(
        "compare",
        "--trajectory",
        "circle",
        "--controllers",
        "smc,lqr",
        "--runs",
        "1",
        "--duration",
        "2",
        "--out",
        tmp_path / "s",
        "--json",
    )
    assert code == 0 and [c["name"] for c in json.loads(out)["controllers"]] == ["discrete", "lqr"]
    assert list(pd.read_csv(tmp_path / "s" / "compare.csv")["controller"]) == ["discrete", "lqr"]
    assert list(frame["case"]) == ["nominal", "monte carlo"] * 2
    assert set(frame["runs"]) == {1, 3} and set(frame["rate_hz"]) == {200.0}
    summary = json.loads((tmp_path / "c" / "compare.json").read_text())
    assert summary["verdict"]["reference"] == "kanayama"  # no SMC listed: the first
    assert summary["config"]["disturbance"] == {
        "kind": "constant",
        "amplitude": 0.1,
        "frequency": 0.0,
    }
    assert (tmp_path / "c" / "compare.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--controllers", "discrete,pid"], "unknown controller 'pid'; choose from discrete"),
        (
            ["--controllers", "discrete,,lqr"],
            "--controllers: expected NAME,..., got 'discrete,,lqr'",
        ),
        (["--controllers", "lqr,lqr"], "controllers: lqr is named twice (lqr, lqr)"),
        (["--controllers", "smc,discrete"], "controllers: discrete is named twice (smc, discrete)"),
        (
            ["--duration", "0.002", "--controllers", "smc-sign"],
            "compare: the run (0.002 s) is too short to size the switching gains",
        ),
        (["--controller", "lqr"], "--controller: compare runs each of --controllers"),
        (["--runs", "0"], "runs must be in [1, 1e+06], got 0"),
    ],
)
def test_compare_command_refuses_bad_input(cli, tmp_path, args, message):
    code, out, err = cli("compare", "--trajectory", "sine", *args, "--out", tmp_path / "c")
    assert (code, out) == (2, "") and err.startswith(f"agvsmc: error: {message}")
    assert err.count("\n") == 1 and not (tmp_path / "c").exists()


@pytest.mark.slow  # 22 cases x 11 controllers tuned (about a minute): make bench runs it
def test_reproduce_compare_tune_writes_each_tuned_configuration(tmp_path):
    from agvsmc.sim.configfile import load_config

    pytest.importorskip("optuna")
    paths = reproduce(
        tmp_path, only=["compare"], settings={"compare": {"runs": 2, "tune": 1, "tune_runs": 2}}
    )
    m = json.loads((tmp_path / "metrics.json").read_text())["compare"]
    tuned = sorted(p.name for p in paths if p.name.startswith("tuned-"))
    assert len(tuned) == 11 * 11  # each controller in each of the 11 cases
    assert "tuned-sine-default-sensors-100hz-discrete.toml" in tuned
    assert len(m["tuning"]) == 11 and m["verdict"]["cases"] == 44
    assert {r["tuning"] for r in m["rows"]} == {"rule", "tuned"}
    config = load_config(tmp_path / "tuned-lane-change-100hz-kanayama.toml")
    assert (config.rate_hz, config.controller.name) == (100.0, "kanayama")
    row = m["tuning"]["lane-change @ 100 Hz"]["kanayama"]
    assert row["training_objective"] <= row["rule_training_objective"]
    assert row["training_failures"] <= row["rule_training_failures"]


@pytest.mark.slow  # the reproduce run (about 30 s): make bench runs it
def test_margins_numbers(outputs):
    """Every margin is a bracket of its evaluations: the held value was run and held, the
    lost one was run and lost; the report's table has a row per controller."""
    _, _, metrics, report = outputs
    m = metrics["margins"]
    assert m["rows"] and m["classical"]
    for r in m["rows"]:
        tried = dict((v, n) for v, n in r["tried"])
        if r["held"] is None:
            assert tried[r["base"]] > 0 and len(tried) == 1
            continue
        assert tried[r["held"]] == 0
        if r["lost"] is not None:
            assert (
                tried[r["lost"]] > 0
                and r["lost"] <= (1 + m["tolerance"]) * r["held"]
                or (r["held"] == r["base"])
            )
    for name in {r["controller"] for r in m["rows"]}:
        assert f"| {name} |" in report
    for r in m["classical"]:
        assert r["both"] is None or r["both"] > 0
