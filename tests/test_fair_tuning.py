"""The fair tuning of a comparison (``compare --tune``, docs/baselines.md): each controller's
search space holds its rule, a tuning never returns worse than the rule on the training
vehicles, the tuned comparison is reproducible from its seed and runs on held-out vehicles,
and the tuned configurations are files ``--config`` reads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agvsmc.control import ControllerChoice
from agvsmc.errors import ParameterError
from agvsmc.paths import make_route, make_trajectory
from agvsmc.sim import RunConfig, run_montecarlo
from agvsmc.sim.config import Disturbance, Uncertainty

pytest.importorskip("optuna")

from agvsmc.studies.cluster import Cluster  # noqa: E402
from agvsmc.studies.compare import COMPARED, _for_controller, compare_controllers  # noqa: E402
from agvsmc.studies.fair_tuning import (  # noqa: E402
    FairTuning,
    training_seed,
    tune_controllers,
    tuned_comparison,
)

NAMES = ["discrete", "kanayama", "lqr"]
BUDGET = FairTuning(trials=4, runs=6, batch=2)


def _case(**changes) -> RunConfig:
    base = dict(
        reference=make_trajectory("sine"),
        rate_hz=100.0,
        duration=6.0,
        seed=7,
        runs=12,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
    )
    return RunConfig(**{**base, **changes})


@pytest.fixture(scope="module")
def one_thread():
    with Cluster(workers=1, processes=False) as cluster:
        yield cluster


@pytest.fixture(scope="module")
def tuned(one_thread):
    return tune_controllers(_case(), NAMES, tuning=BUDGET, cluster=one_thread)


@pytest.mark.parametrize(
    "rate, name, rule",
    [
        # the SMC's rule (docs/design-rule.md): omega_i = 0.3 rate up to the drive's
        # 100 1/s, 0.1 rate for the emulated continuous designs; c0 = omega_i,
        # c1 = omega_i^2, c2 = 2 omega_i, kx = ky = max(omega_i / 10, 1)
        (100.0, "discrete", {"kx": 3.0, "ky": 3.0, "c0": 30.0, "c1": 900.0, "c2": 60.0}),
        (100.0, "continuous-eso", {"kx": 1.0, "ky": 1.0, "c0": 10.0, "c1": 100.0, "c2": 20.0}),
        (1000.0, "discrete", {"kx": 10.0, "ky": 10.0, "c0": 100.0, "c1": 1e4, "c2": 200.0}),
        (1000.0, "smc-sign", {"kx": 10.0, "ky": 10.0, "c0": 100.0, "c1": 1e4, "c2": 200.0}),
    ],
)
def test_an_smc_searches_a_factor_4_around_its_rule(rate, name, rule):
    space = _for_controller(_case(rate_hz=rate), name, {}).build_controller().tuning_space()
    assert space == {f"gains.{k}": pytest.approx((v / 4, v * 4)) for k, v in rule.items()}


@pytest.mark.parametrize("rate, cap", [(100.0, 30.0), (1000.0, 300.0)])
def test_a_baseline_searches_its_rule_and_the_drive_up_to_the_cap(rate, cap):
    # the baselines' rule (docs/baselines.md): position_rate 1 1/s, design_speed 1 m/s,
    # the drive loops at min(100 rad/s, 0.3 rate); the LQR has no drive loops but
    # Bryson's largest errors 0.05 rad, 0.1 m/s, 0.5 rad/s
    case = _case(rate_hz=rate)
    kanayama = _for_controller(case, "kanayama", {}).build_controller().tuning_space()
    drive = min(100.0, cap)
    assert kanayama == {
        "baseline.position_rate": pytest.approx((0.25, 4.0)),
        "baseline.design_speed": pytest.approx((0.25, 4.0)),
        "baseline.drive_bandwidth": pytest.approx((drive / 4, min(4 * drive, cap))),
    }
    lqr = _for_controller(case, "lqr", {}).build_controller().tuning_space()
    assert lqr == {
        "baseline.position_rate": pytest.approx((0.25, 4.0)),
        "baseline.design_speed": pytest.approx((0.25, 4.0)),
        "baseline.lqr_heading": pytest.approx((0.0125, 0.2)),
        "baseline.lqr_speed": pytest.approx((0.025, 0.4)),
        "baseline.lqr_yaw_rate": pytest.approx((0.125, 2.0)),
    }


def test_the_rule_inside_every_space_rebuilds_the_rule():
    # each key is an option the run applies: set to the value it runs with, the design is
    # the rule's; set to either end of its range, the design changes
    from agvsmc.studies.studyfile import Study
    from agvsmc.studies.tune import run_value

    for name in COMPARED:
        config = _for_controller(_case(), name, {})
        design = config.build_controller().design
        space = config.build_controller().tuning_space()
        assert space, name
        study = Study("s", config.as_dict(), None, None)
        at_rule = {f"controller.options.{k}": run_value(config, f"controller.options.{k}")
                   for k in space}  # fmt: skip
        assert study.config(at_rule, runs=1, seed=0).build_controller().design == design
        for key, (lo, hi) in space.items():
            for end in (lo, hi):
                moved = study.config({**at_rule, f"controller.options.{key}": end}, runs=1, seed=0)
                if key == "baseline.drive_bandwidth" and end == hi and hi == 30.0:
                    continue  # (the cap at 100 Hz: the rule's value is the top of the range)
                assert moved.build_controller().design != design, (name, key, end)


def _q95_on_training_vehicles(choice: ControllerChoice) -> float:
    """The objective recomputed here: the 95th percentile of the late error over the
    training vehicles (a diverged one counts as infinite), from a Monte Carlo of its own."""
    case = _case()
    res = run_montecarlo(
        case.reference,
        controller=choice,
        rate_hz=case.rate_hz,
        duration=case.duration,
        runs=BUDGET.runs,
        seed=training_seed(case.seed),
        uncertainty=case.uncertainty,
        disturbance=case.disturbance,
    )
    late = np.where(res.diverged, np.inf, res.metrics["position_error_late_max"])
    return float(np.quantile(late, 0.95))


def test_tuning_never_returns_worse_than_the_rule_on_the_training_vehicles(tuned):
    assert [t.name for t in tuned] == NAMES
    for t in tuned:
        rule = _q95_on_training_vehicles(t.rule)
        assert t.rule_value == pytest.approx(rule, rel=1e-12)
        assert _q95_on_training_vehicles(t.tuned) == pytest.approx(t.trained, rel=1e-12)
        assert t.trained <= t.rule_value and t.failures <= t.rule_failures
        if t.note:  # the rule is kept: the controller as designed
            assert t.tuned == t.rule and t.trained == t.rule_value
        else:
            assert t.trained < t.rule_value and t.tuned != t.rule
            assert t.result.trials["feasible"].any()
    assert any(not t.note for t in tuned)  # (the budget finds something for someone)


@pytest.mark.parametrize("name", ["kanayama", "pure-pursuit"])
def test_a_rule_that_fails_a_constraint_is_kept_unless_a_trial_beats_it(one_thread, name):
    # the rule's start is at the limit for 0.19-0.3 s: a cap of 0.1 s makes it infeasible,
    # and the feasible trials (if any) slow the start down: worse on the objective
    strict = FairTuning(trials=6, runs=BUDGET.runs, batch=2, max_saturation=0.1)
    (t,) = tune_controllers(_case(), [name], tuning=strict, cluster=one_thread)
    rule = _q95_on_training_vehicles(t.rule)
    assert t.rule_value == pytest.approx(rule, rel=1e-12)  # (computed, not NaN)
    assert _q95_on_training_vehicles(t.tuned) <= rule
    if t.tuned == t.rule:
        assert t.note.startswith("the rule is kept: ")


def test_the_tuned_comparison_is_reproducible_from_its_seed(tuned, one_thread):
    with Cluster(workers=2) as two:
        again = tune_controllers(_case(), NAMES, tuning=BUDGET, cluster=two)
    assert [t.params for t in again] == [t.params for t in tuned]
    assert [t.tuned for t in again] == [t.tuned for t in tuned]
    a = tuned_comparison(_case(), tuned, path="sine").rows
    b = tuned_comparison(_case(), again, path="sine").rows
    drop = ("step_time_us",)  # (a wall time)
    same = [{k: v for k, v in r._asdict().items() if k not in drop} for r in a]
    assert same == [{k: v for k, v in r._asdict().items() if k not in drop} for r in b]
    other = tune_controllers(_case(seed=8), ["kanayama"], tuning=BUDGET, cluster=one_thread)
    assert other[0].rule_value != tuned[1].rule_value  # other training vehicles


def test_the_tuned_rows_stand_beside_the_rule_based_ones_on_the_held_out_vehicles(tuned):
    case = _case()
    rule = compare_controllers(case, controllers=NAMES, path="sine")
    both = tuned_comparison(case, tuned, rule, path="sine")
    assert [r.tuning for r in both.rows] == ["rule"] * 6 + ["tuned"] * 6
    assert both.controllers == rule.controllers  # (compare.json reruns the rule's)
    # each tuned row is the Monte Carlo of the tuned controller on the case's vehicles
    kanayama = next(t for t in tuned if t.name == "kanayama")
    res = run_montecarlo(
        case.reference,
        controller=kanayama.tuned,
        rate_hz=100.0,
        duration=case.duration,
        runs=case.runs,
        seed=case.seed,
        uncertainty=case.uncertainty,
        disturbance=case.disturbance,
    )
    row = next(r for r in both.rows[6:] if r.controller == "kanayama" and r.runs == 12)
    late = res.metrics["position_error_late_max"]
    assert row.late_error_q95 == pytest.approx(float(np.quantile(late, 0.95)), rel=1e-12)
    verdict = both.verdict()
    assert verdict["cases"] == 4  # nominal and Monte Carlo, rule-based and tuned
    assert set(verdict["best"]) == {
        "sine @ 100 Hz, nominal",
        "sine @ 100 Hz, monte carlo",
        "sine @ 100 Hz, nominal, tuned",
        "sine @ 100 Hz, monte carlo, tuned",
    }


def test_a_tuned_configuration_is_a_file_config_reads(tuned, tmp_path):
    from agvsmc.sim.configfile import load_config

    case = _case()
    for t in tuned:
        path = tmp_path / f"tuned-{t.name}.toml"
        path.write_text(t.toml(case))
        read = load_config(path)
        assert read.controller == t.tuned
        assert (read.rate_hz, read.duration, read.reference) == (100.0, 6.0, case.reference)
        first = path.read_text().splitlines()[0]
        assert first.startswith(f"# agvsmc compare --tune: {t.name} on sine at 100 Hz")
        import tomllib

        data = tomllib.loads(path.read_text())
        assert not {"runs", "seed", "x0_spread"} & set(data)  # (montecarlo --runs N --seed S)


def test_the_kept_rule_is_the_best_of_what_was_tried(tuned):
    for t in tuned:
        feasible = t.result.trials[t.result.trials["feasible"]]
        if t.note:  # nothing feasible beat the rule on the training vehicles
            assert (feasible["objective"] >= t.rule_value).all()
        else:
            assert t.trained == feasible["objective"].min()


def test_a_route_is_tuned_on_its_moving_error(one_thread):
    # parked for most of the second half: the late error (1e-4 m) is not the moving one
    route = make_route("l-turn")
    case = _case(reference=route, duration=2 * route.end_time + 2.0, runs=4)
    (t,) = tune_controllers(
        case, ["pure-pursuit"], tuning=FairTuning(trials=2, runs=3), cluster=one_thread
    )
    res = run_montecarlo(
        route,
        controller=t.rule,
        rate_hz=100.0,
        duration=case.duration,
        runs=3,
        seed=training_seed(case.seed),
        uncertainty=case.uncertainty,
        disturbance=case.disturbance,
    )
    moving = np.where(res.diverged, np.inf, res.metrics["moving_error_max"])
    late = np.where(res.diverged, np.inf, res.metrics["position_error_late_max"])
    assert t.rule_value == pytest.approx(float(np.quantile(moving, 0.95)), rel=1e-12)
    assert float(np.quantile(late, 0.95)) < 0.1 * t.rule_value


def test_every_controller_gets_the_same_four_constraints():
    from agvsmc.studies.fair_tuning import _study
    from agvsmc.studies.studyfile import Objective

    given = FairTuning(max_saturation=0.3, max_chattering=20.0, max_peak_voltage=18.0)
    for name in ("discrete", "lqr"):
        config = _for_controller(_case(), name, {})
        spec = _study(config, name, {"gains.c0": (1.0, 2.0)}, given, 8).tune
        assert spec.constraints == (
            Objective("failures", "mean", 0.0),
            Objective("saturation_time", "q95", 0.3),
            Objective("chattering", "q95", 20.0),
            Objective("peak_voltage", "q95", 18.0),
        )
        assert (spec.runs, spec.seed, spec.holdout, spec.trials) == (50, 8, 0, 20)
    # without max_peak_voltage: the supply limit of the vehicle
    spec = _study(_case(), "discrete", {"gains.c0": (1.0, 2.0)}, FairTuning(), 8).tune
    assert spec.constraints[3] == Objective("peak_voltage", "q95", 24.0)


def test_a_peak_voltage_no_controller_meets_keeps_every_rule(one_thread):
    low = FairTuning(trials=2, runs=3, max_peak_voltage=0.5)  # the start needs volts
    (t,) = tune_controllers(_case(runs=3), ["lqr"], tuning=low, cluster=one_thread)
    assert t.tuned == t.rule and t.note.startswith("the rule is kept: no trial of 2")


def test_the_harder_cases_are_what_their_labels_say():
    from agvsmc.paths.base import reference_name
    from agvsmc.sensing import Sensors
    from agvsmc.studies.compare import compare_cases

    cases = compare_cases(runs=2, uncertainty=0.2, load=0.1, seed=3)
    assert [label for label, _ in cases[:8]] == [
        p for p in ("line", "sine", "function", "l-turn") for _ in (0, 1)
    ]
    assert [c.rate_hz for _, c in cases[:8]] == [100.0, 1000.0] * 4
    (s, sensed), (w, wide), (r, lane) = cases[8:]
    assert (s, w, r) == ("sine, default sensors", "sine, +-40 %", "lane-change")
    assert {sensed.rate_hz, wide.rate_hz, lane.rate_hz} == {100.0}
    assert sensed.sensors == Sensors.default() and sensed.uncertainty.relative()["M"] == 0.2
    assert wide.sensors.exact and set(wide.uncertainty.relative().values()) == {0.4}
    assert reference_name(lane.reference) == "lane-change" and lane.sensors.exact
    route = make_route("lane-change")
    assert lane.duration == pytest.approx(route.end_time + 2.0)
    assert all((c.runs, c.seed, c.disturbance.amplitude) == (2, 3, 0.1) for _, c in cases)


@pytest.mark.parametrize(
    "label, rate, name, expected",
    [
        (
            "sine, default sensors",
            100.0,
            "discrete",
            "tuned-sine-default-sensors-100hz-discrete.toml",
        ),
        ("sine, +-40 %", 100.0, "lqr", "tuned-sine-pm40-100hz-lqr.toml"),
        ("lane-change", 100.0, "kanayama", "tuned-lane-change-100hz-kanayama.toml"),
        ("l-turn", 1000.0, "smc-sign", "tuned-l-turn-1000hz-smc-sign.toml"),
        (None, None, "pure-pursuit", "tuned-pure-pursuit.toml"),
    ],
)
def test_the_tuned_files_are_named_after_the_case_and_rate(label, rate, name, expected):
    from agvsmc.studies.fair_tuning import tuned_file

    assert tuned_file(name, label, rate) == expected


def test_the_constraints_are_the_same_for_every_controller(one_thread):
    # a chattering cap no controller meets: nothing feasible, the rule kept, and said so
    tight = FairTuning(trials=2, runs=3, max_chattering=1e-9)
    out = tune_controllers(_case(runs=3), ["kanayama", "discrete"], tuning=tight,
                           cluster=one_thread)  # fmt: skip
    for t in out:
        assert t.tuned == t.rule and t.trained == t.rule_value
        assert math.isfinite(t.trained) and t.failures == t.rule_failures >= 0
        assert t.note == (
            "the rule is kept: no trial of 2 met every constraint on the training vehicles"
        )


def test_a_range_stays_within_what_the_option_admits():
    # a rule's value near the end of BaselineTuning's [1e-3, 1e3] and [0.1, 1e5]
    from agvsmc.control import BaselineTuning

    odd = BaselineTuning(position_rate=0.001, design_speed=90.0, drive_bandwidth=0.1)
    space = (
        _for_controller(_case(), "kanayama", {"baseline": odd}).build_controller().tuning_space()
    )
    assert space == {
        "baseline.position_rate": pytest.approx((0.001, 0.004)),
        "baseline.design_speed": pytest.approx((22.5, 100.0)),
        "baseline.drive_bandwidth": pytest.approx((0.1, 0.4)),
    }


def test_a_tuning_too_large_is_refused_without_yes(cli, tmp_path):
    # 2 controllers x (100000 trials + the rule) x 1e6 vehicles x 2000 samples (20 s at 100 Hz)
    out = tmp_path / "c"
    args = ["compare", "--trajectory", "sine", "--rate", "100", "--controllers", "discrete,lqr",
            "--tune", "100000", "--tuning", "runs=1000000", "--out", out]  # fmt: skip
    code, text, err = cli(*args)
    assert (code, text) == (2, "") and not out.exists()
    assert err.startswith("agvsmc: error: the tuning (compare --tune) is 400,004,000,000,000 ")
    assert "--yes" in err and len(err.strip().splitlines()) == 1


def test_reproduce_refuses_tune_runs_without_tune(tmp_path):
    from agvsmc.report import reproduce

    with pytest.raises(ParameterError) as info:
        reproduce(tmp_path / "r", only=["compare"], settings={"compare": {"tune_runs": 5}})
    assert str(info.value) == "compare.tune_runs: give compare.tune too (the trials)"
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    "given, message",
    [
        ({"trials": 0}, "tuning: trials must be in [1, 100000], got 0"),
        ({"runs": 2.5}, "tuning: runs must be an integer, got 2.5"),
        ({"max_saturation": -1.0}, "tuning: max_saturation must be in [0, 1e+06], got -1"),
        ({"max_peak_voltage": 0.0}, "tuning: max_peak_voltage must be > 0, got 0"),
    ],
)
def test_bad_tunings_are_refused(given, message):
    with pytest.raises(ParameterError) as info:
        FairTuning(**given)
    assert str(info.value) == message


def test_compare_tune_writes_the_tuned_configurations_beside_the_table(cli, tmp_path):
    import json

    import pandas as pd

    out = tmp_path / "c"
    code, text, err = cli(
        "compare", "--trajectory", "sine", "--rate", "100", "--duration", "5", "--runs", "6",
        "--controllers", "kanayama,pure-pursuit", "--tune", "2", "--tuning", "runs=3",
        "--tuning", "max_chattering=80", "--quiet", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        "compare.csv", "compare.json", "compare.md", "compare.png",
        "tuned-kanayama.toml", "tuned-pure-pursuit.toml",
    ]  # fmt: skip
    table = pd.read_csv(out / "compare.csv")
    assert list(table["tuning"]) == ["rule"] * 4 + ["tuned"] * 4
    data = json.loads((out / "compare.json").read_text())
    assert set(data["tuning"]) == {"kanayama", "pure-pursuit"}
    for t in data["tuning"].values():
        assert t["training_objective"] <= t["rule_training_objective"]
        assert t["training_failures"] <= t["rule_training_failures"]
    table = [
        line
        for line in (out / "compare.md").read_text().splitlines()
        if line.startswith("| sine |")
    ]
    assert [line.split(" | ")[2] for line in table] == ["nominal", "monte carlo"] * 2 + [
        "nominal, tuned", "monte carlo, tuned"] * 2  # fmt: skip
    # the controllers that ran are the rule's (compare --config compare.json reruns them)
    default = {"position_rate": 1.0, "design_speed": 1.0, "drive_bandwidth": 100.0}
    for c in data["controllers"]:
        assert {k: c["options"]["baseline"][k] for k in default} == default
    assert data["verdict"]["cases"] == 4
    assert "monte carlo, tuned" in (out / "compare.md").read_text()
    # the tuned file reruns: its controller is the tuned one
    rerun = tmp_path / "r"
    code, _, err = cli("simulate", "--config", out / "tuned-kanayama.toml", "--quiet",
                       "--out", rerun)  # fmt: skip
    assert code == 0, err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tuning", "runs=3"], "agvsmc: error: --tuning: give --tune TRIALS too"),
        (["--tune", "0"], "agvsmc: error: --tune: trials must be an integer in [1, 100000], got 0"),
        (
            ["--tune", "2", "--tuning", "bogus=1"],
            "agvsmc: error: tuning: unknown key 'bogus'; its keys are runs, batch, "
            "max_failures, max_saturation, max_chattering, max_peak_voltage",
        ),
        (
            ["--tune", "2", "--tuning", "trials=5"],
            "agvsmc: error: tuning: trials is the number of --tune, not a --tuning key",
        ),
        (
            ["--tune", "2", "--tuning", "runs=2.5"],
            "agvsmc: error: tuning: runs must be an integer, got 2.5",
        ),
    ],
)
def test_compare_tune_refuses_bad_input_before_anything_runs(
    cli, tmp_path, monkeypatch, args, message
):
    def sized(*_args, **_kwargs):  # sizing the case's gains runs simulations
        raise AssertionError("the case was prepared before the options were checked")

    monkeypatch.setattr("agvsmc.studies.compare.prepare_comparison", sized)
    out = tmp_path / "c"
    code, text, err = cli("compare", "--trajectory", "sine", "--out", out, *args)
    assert (code, err.strip(), text) == (2, message, "")
    assert not out.exists()


def test_compare_tune_writes_a_file_for_a_rule_it_keeps(cli, tmp_path):
    from agvsmc.sim.configfile import load_config

    out = tmp_path / "c"
    code, _, err = cli(
        "compare", "--trajectory", "sine", "--rate", "100", "--duration", "4", "--runs", "3",
        "--controllers", "lqr", "--tune", "1", "--tuning", "runs=2",
        "--tuning", "max_chattering=1e-9", "--quiet", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    config = load_config(out / "tuned-lqr.toml")
    assert config.controller.name == "lqr" and config.options.baseline.position_rate == 1.0
    assert "the rule is kept" in (out / "tuned-lqr.toml").read_text().splitlines()[1]


def test_compare_tune_refuses_a_tuned_file_it_cannot_write_before_running(
    cli, tmp_path, monkeypatch
):
    def sized(*_args, **_kwargs):  # sizing the case's gains runs simulations
        raise AssertionError("the case was prepared before the files were checked")

    monkeypatch.setattr("agvsmc.studies.compare.prepare_comparison", sized)
    out = tmp_path / "c"
    (out / "tuned-kanayama.toml").mkdir(parents=True)
    code, text, err = cli(
        "compare", "--trajectory", "sine", "--controllers", "kanayama", "--tune", "2",
        "--out", out,
    )  # fmt: skip
    assert (code, text) == (2, "")
    assert err.strip() == (
        f"agvsmc: error: cannot write output: {out / 'tuned-kanayama.toml'} exists and is "
        "not a regular file"
    )
    assert sorted(p.name for p in out.iterdir()) == ["tuned-kanayama.toml"]


def test_the_trial_taken_loses_no_more_than_the_rule_and_is_lower():
    import pandas as pd

    from agvsmc.studies.fair_tuning import better_than_rule

    trials = pd.DataFrame(
        {
            "trial": [0, 1, 2, 3, 4],
            "objective": [0.30, 0.40, 0.20, 0.45, np.nan],
            "failures": [2, 0, 0, 1, -1],
            "feasible": [True, True, False, True, False],  # 2: infeasible, 4: refused
        }
    )
    # the rule: 1 lost, 0.5 -> trial 0 loses more, trial 2 breaks a constraint: trial 3
    # also qualifies (1 lost, 0.45) but trial 1 is lower
    assert better_than_rule(trials, 1, 0.5)["trial"] == 1
    assert better_than_rule(trials, 2, 0.5)["trial"] == 0  # now trial 0 qualifies
    assert better_than_rule(trials, 0, 0.35) is None  # trial 1 (0.40) is not lower
    assert better_than_rule(trials, 0, math.nan) is None  # a rule without an objective
    assert better_than_rule(trials, 0, math.inf)["trial"] == 1  # (every vehicle diverged)


def test_reproduce_refuses_a_compare_tuning_too_large_before_running(tmp_path):
    from agvsmc.report import reproduce

    with pytest.raises(ParameterError) as info:
        reproduce(
            tmp_path / "r",
            only=["fig4", "compare"],
            settings={"compare": {"tune": 10_000, "tune_runs": 10_000}},
        )
    message = str(info.value)
    # 11 controllers x 10,001 x 10,000 vehicles x some 1e5 samples over the 22 cases
    steps = int(message.split(" is ")[1].split(" ")[0].replace(",", ""))
    assert 1e14 < steps < 2e14
    assert message.startswith("the tuning (compare.tune) is ")
    assert message.endswith(" vehicle-steps/s; lower compare.tune or tune_runs")
    assert not (tmp_path / "r").exists()  # (fig4, selected first, never ran)
