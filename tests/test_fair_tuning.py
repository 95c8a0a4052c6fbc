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


def test_every_compared_controller_has_a_space_holding_what_it_runs_with():
    from agvsmc.studies.tune import run_value

    for name in COMPARED:
        config = _for_controller(_case(), name, {})
        space = config.build_controller().tuning_space()
        assert space, name
        for key, (lo, hi) in space.items():
            value = run_value(config, key)
            if key == "baseline.drive_bandwidth":  # it runs at most 0.3 rate (the cap)
                value = min(value, 0.3 * config.rate_hz)
            assert lo < hi and lo <= value <= hi, (name, key, value, lo, hi)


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
        assert t.trained <= t.rule_value
        if t.note:  # the rule is kept: the controller as designed
            assert t.tuned == t.rule
        else:
            assert t.trained < t.rule_value and t.tuned != t.rule
            assert t.result.trials["feasible"].any()
    assert any(not t.note for t in tuned)  # (the budget finds something for someone)


def test_the_training_vehicles_are_not_the_held_out_ones():
    case = _case()
    held = run_montecarlo(case.reference, runs=6, seed=case.seed, duration=0.1,
                          uncertainty=case.uncertainty)  # fmt: skip
    train = run_montecarlo(case.reference, runs=6, seed=training_seed(case.seed),
                           duration=0.1, uncertainty=case.uncertainty)  # fmt: skip
    assert not np.isin(train.runs_frame()["M"], held.runs_frame()["M"]).any()
    assert training_seed(2**63 - 1) == 2**63 - 2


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
    assert both.rows[:6] == rule.rows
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


def test_a_route_is_tuned_on_its_moving_error(one_thread):
    route = make_route("l-turn")
    case = _case(reference=route, duration=route.end_time + 2.0, runs=4)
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
    assert t.rule_value == pytest.approx(float(np.quantile(moving, 0.95)), rel=1e-12)


def test_the_constraints_are_the_same_for_every_controller(one_thread):
    # a chattering cap no controller meets: nothing feasible, the rule kept, and said so
    tight = FairTuning(trials=2, runs=3, max_chattering=1e-9)
    out = tune_controllers(_case(runs=3), ["kanayama", "discrete"], tuning=tight,
                           cluster=one_thread)  # fmt: skip
    for t in out:
        assert t.tuned == t.rule and math.isnan(t.trained)
        assert t.note.startswith("the rule is kept: no trial of 2 met the constraints")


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
        (["--tune", "0"], "agvsmc: error: tuning: trials must be in [1, 100000], got 0"),
        (
            ["--tune", "2", "--tuning", "bogus=1"],
            "agvsmc: error: tuning: unknown key 'bogus'; its keys are trials, runs, batch, "
            "max_saturation, max_chattering, max_peak_voltage",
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
def test_compare_tune_refuses_bad_input_before_anything_runs(cli, tmp_path, args, message):
    out = tmp_path / "c"
    code, text, err = cli("compare", "--trajectory", "sine", "--out", out, *args)
    assert (code, err.strip(), text) == (2, message, "")
    assert not out.exists()
