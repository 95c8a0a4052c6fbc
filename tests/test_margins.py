"""The margins study: bisection, the effects it grows, the command (docs/margins.md)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.plant.effects import Friction, PlantEffects
from agvsmc.plant.slip import Slip
from agvsmc.sensing import Sensors
from agvsmc.sim import Disturbance, RunConfig, Uncertainty, run_montecarlo
from agvsmc.studies.margins import (
    AXES,
    STICTION_RATIO,
    case_margins,
    designed_case,
    find_margin,
    margin_rows,
)
from agvsmc.studies.verdicts import margins_verdict


def _step(threshold: float):
    calls = []

    def lost(value: float) -> int:
        calls.append(value)
        return 0 if value <= threshold else 3

    return lost, calls


@pytest.mark.parametrize("threshold", [0.037, 1.234, 4.4])
@pytest.mark.parametrize("base", [0.0, 0.02])
def test_bisection_brackets_the_boundary_to_the_tolerance(threshold, base):
    lost, calls = _step(threshold)
    m = find_margin(lost, base, 5.0, tolerance=0.05, axis="x")
    assert m.held <= threshold < m.lost
    assert m.lost <= 1.05 * m.held
    assert [v for v, _ in m.tried] == calls and calls[:2] == [base, 5.0]
    # halving: about log2 of the range over the tolerance, not a scan
    assert len(calls) <= 2 + math.ceil(math.log2(5.0 / 0.01)) + math.ceil(
        math.log2(math.log(5.0 / 0.01) / 0.049)
    )


def test_bisection_reports_a_held_bound_and_a_lost_base():
    m = find_margin(lambda v: 0, 0.0, 2.0)
    assert m.censored and m.held == 2.0 and math.isnan(m.lost) and len(m.tried) == 2
    m = find_margin(lambda v: 1, 0.5, 2.0)
    assert not m.held_at_base and math.isnan(m.held) and m.tried == ((0.5, 1),)
    assert m.as_dict()["held"] is None and m.as_dict()["lost"] == 0.5


def test_bisection_stops_at_the_resolution_when_nothing_above_the_base_holds():
    lost, calls = _step(1e-9)
    m = find_margin(lost, 0.0, 1.0, tolerance=0.05, resolution=1e-3)
    assert m.held == 0.0 and 0.0 < m.lost <= 1e-3
    assert len(calls) <= 2 + math.ceil(math.log2(1e3))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"tolerance": 0.9}, "tolerance must be in [0.001, 0.5], got 0.9"),
        ({"tolerance": math.nan}, "tolerance must be finite, got nan"),
    ],
)
def test_bisection_refuses_bad_options(kwargs, message):
    with pytest.raises(ParameterError) as err:
        find_margin(lambda v: 0, 0.0, 1.0, **kwargs)
    assert str(err.value) == message


@pytest.mark.parametrize("base, bound", [(2.0, 2.0), (1.0, 0.0), (1.0, math.inf)])
def test_bisection_refuses_an_empty_interval(base, bound):
    with pytest.raises(ParameterError) as err:
        find_margin(lambda v: 0, base, bound, axis="load")
    assert str(err.value) == (
        f"margins: load: the case's value {base:g} must be below the bound {bound:g} (or, "
        "searching down, above a positive bound)"
    )


@pytest.mark.parametrize("floor", [0.031, 0.3, 0.77])
def test_bisection_downwards_finds_the_smallest_value_held(floor):
    """A floor's friction coefficient: what holds at a value holds at every larger one."""
    calls = []

    def lost(mu):
        calls.append(mu)
        return 0 if mu >= floor else 5

    m = find_margin(lost, 1.0, 0.02, tolerance=0.05, axis="slip")
    assert m.downward and m.lost < floor <= m.held <= 1.05 * m.lost
    assert calls[:2] == [1.0, 0.02] and len(calls) <= 2 + 12
    assert m.as_dict()["downward"] is True


def _case(**changes) -> RunConfig:
    base = {
        "reference": make_trajectory("sine"),
        "rate_hz": 100.0,
        "duration": 6.0,
        "runs": 16,
        "seed": 3,
        "uncertainty": Uncertainty(0.2),
        "disturbance": Disturbance("constant", 0.1),
    }
    return RunConfig(**(base | changes))


def test_each_axis_sets_its_effect():
    case = _case()
    assert AXES["delay"].apply(case, 1.5).effects == PlantEffects(delay=1.5)
    f = AXES["friction"].apply(case, 0.8).effects.friction
    assert f == Friction(coulomb=0.8, static=0.8 * STICTION_RATIO)
    assert AXES["uncertainty"].apply(case, 0.45).uncertainty == Uncertainty(0.45)
    assert AXES["load"].apply(case, 2.0).disturbance == Disturbance("constant", 2.0)
    sensed = _case(sensors=Sensors.default())
    got = AXES["jitter"].apply(sensed, 0.03).sensors
    assert got.fix_timing.jitter == 0.03 and got.gyro and got.pose
    assert AXES["drop"].apply(sensed, 0.4).sensors.fix_timing.drop == 0.4
    # the bounds: the nominal stall torque u_max / k_R (24 V / 2 V/(N m) = 12 N m)
    assert AXES["load"].bound(case) == 12.0
    assert AXES["friction"].bound(case) * STICTION_RATIO == 12.0


@pytest.mark.parametrize(
    "changes, axes, message",
    [
        (
            {"disturbance": Disturbance("sine", 0.1, 1.0)},
            ("load",),
            "margins: the load axis varies a constant load; the case's is sine",
        ),
        (
            {},
            ("jitter",),
            "margins: the jitter axis needs sensors with pose fixes (the case's sensors are exact)",
        ),
        (
            {},
            ("slip?",),
            "margins: unknown effect 'slip?'; the effects are delay, friction, "
            "slip, uncertainty, load, jitter, drop",
        ),  # fmt: skip
        (
            {"uncertainty": Uncertainty({"M": 0.3})},
            ("uncertainty",),
            "margins: the uncertainty axis varies one error for every parameter; the case's "
            "uncertainty must be the same for every parameter",
        ),
        ({"runs": 1}, ("delay",), "margins: the case must be a Monte Carlo (runs of at least 2)"),
        (
            {"effects": PlantEffects(slip=Slip(mu=0.01))},
            ("slip",),
            "margins: slip: the case's value 0.01 must be above the smallest value searched, 0.02",
        ),
        (
            {"effects": PlantEffects(delay=5.0)},
            ("load", "delay"),
            "margins: delay: the case's value 5 must be below the bound 5",
        ),
        (
            {"effects": PlantEffects(slip=Slip(mu=0.6, mu_spread=0.2))},
            ("slip",),
            "margins: the slip axis varies one floor for every vehicle; the case's slip "
            "must have no mu_spread",
        ),
    ],
)
def test_cases_the_axes_cannot_vary_are_refused_before_any_run(changes, axes, message):
    with pytest.raises(ParameterError) as err:
        case_margins(_case(**changes), axes)
    assert str(err.value) == message


@pytest.mark.parametrize("name", ["kanayama"])  # (the plumbing is the controller's own)
def test_a_found_delay_margin_is_held_and_its_bracket_lost(name):
    """The boundary against Monte Carlos run directly through the library's own API, with
    the rule of docs/margins.md: no vehicle lost, none at the limit for 5 % of the run
    after its first second."""
    case = designed_case(_case(), name)
    (row,) = margin_rows(case, ("delay",), tolerance=0.1)
    assert row["controller"] == name and row["sensors"] == "exact"
    opts = case.controller.options

    def lost(delay: float) -> int:
        res = run_montecarlo(
            case.reference,
            runs=16,
            seed=3,
            rate_hz=100.0,
            duration=6.0,
            controller=name,
            uncertainty=Uncertainty(0.2),
            disturbance=Disturbance("constant", 0.1),
            effects=PlantEffects(delay=delay),
            **{k: getattr(opts, k) for k in ("robust",) if hasattr(opts, k)},
        )
        # lost, or more than 5 % of the 5 s after the first second at the limit
        at_limit = np.asarray(res.metrics["saturation_time_after_1s"]) > 0.25
        return int(np.count_nonzero(res.failed | at_limit))

    assert lost(row["held"]) == 0
    if row["lost"] is not None:
        assert lost(row["lost"]) > 0 and row["lost"] <= 1.1 * row["held"]
    else:
        assert row["held"] == 5.0


def _row(controller, held, lost, axis="delay", rate=100.0, sensors="exact", bound=5.0):
    return {
        "controller": controller,
        "rate_hz": rate,
        "sensors": sensors,
        "axis": axis,
        "held": held,
        "lost": lost,
        "bound": bound,
        "base": 0.0,
        "tolerance": 0.05,
        "stall_torque": 12.0,
    }


def test_verdict_shares_first_places_within_the_tolerance_and_at_the_bound():
    rows = [
        _row("a", 2.0, 2.08),
        _row("b", 1.92, 2.0),  # within 5 % of a: a shared first
        _row("c", 1.5, 1.55),
        _row("d", None, 0.0),  # lost at the case's value
        _row("a", 5.0, None, rate=1000.0),  # censored: ties only with another at the bound
        _row("b", 4.9, 5.0, rate=1000.0),
        _row("a", 1.0, 1.04, axis="friction", bound=9.6),  # 1.0 < 10 % of 12 N m
    ]
    v = margins_verdict(rows)
    assert v["groups"]["delay at 100 Hz"] == {"best": ["a", "b"], "held": 2.0, "not_held": ["d"]}
    assert v["groups"]["delay at 1000 Hz"]["best"] == ["a"]
    assert v["firsts"] == {"a": 3, "b": 1, "c": 0, "d": 0}
    rows_smc = [dict(r, controller="discrete") for r in (rows[4], rows[6])]
    t = margins_verdict(rows_smc)["targets"]
    assert t["delay at 1000 Hz"] == {"target": 1.0, "held": 5.0, "met": True}
    assert t["friction at 100 Hz"]["target"] == pytest.approx(1.2)
    assert t["friction at 100 Hz"]["met"] is False


def test_margins_command_writes_its_files(cli, tmp_path):
    out = tmp_path / "m"
    code, stdout, err = cli(
        "margins", "--trajectory", "sine", "--rate", "100", "--controller", "kanayama",
        "--runs", "8", "--duration", "10", "--effects", "delay,load", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == [
        "margins.csv",
        "margins.json",
        "margins.md",
        "margins.png",
    ]
    data = json.loads((out / "margins.json").read_text())
    assert [r["axis"] for r in data["rows"]] == ["delay", "load"]
    # the case as designed: compare's default load, the vehicles given
    assert data["config"]["disturbance"] == {"kind": "constant", "amplitude": 0.1, "frequency": 0.0}
    assert data["config"]["runs"] == 8
    lines = stdout.splitlines()
    assert lines[0].startswith("delay: holds ") and lines[0].endswith(" samples")
    csv = (out / "margins.csv").read_text().splitlines()
    assert csv[0] == (
        "controller,tuning,rate_hz,sensors,axis,base,held,lost,bound,censored,evaluations"
    )
    assert len(csv) == 3 and csv[1].startswith("kanayama,rule,100.0,exact,delay,0.0,")
    md = (out / "margins.md").read_text()
    assert "| kanayama |" in md and "![Margins](margins.png)" in md


@pytest.mark.parametrize(
    "args, message",
    [
        (["--effects", "delay,,load"], "--effects: expected NAME,..., got 'delay,,load'"),
        (
            ["--effects", "grip"],
            "margins: unknown effect 'grip'; the effects are delay, "
            "friction, slip, uncertainty, load, jitter, drop",
        ),  # fmt: skip
        (["--tolerance", "0.9"], "tolerance must be in [0.001, 0.5], got 0.9"),
        (["--tuning", "runs=4"], "--tuning: give --tune TRIALS too"),
        (["--tune", "0"], "--tune: trials must be an integer in [1, 100000], got 0"),
        (
            ["--effects", "jitter"],
            "margins: the jitter axis needs sensors with pose fixes (the case's sensors are exact)",
        ),  # fmt: skip
    ],
)
def test_margins_command_refuses_bad_input(cli, tmp_path, monkeypatch, args, message):
    if "--tuning" in args or "--tune" in args:

        def sized(*_args, **_kwargs):  # sizing the case's gains runs simulations
            raise AssertionError("the case was sized before the tuning's options were checked")

        monkeypatch.setattr("agvsmc.studies.compare.compare_case", sized)
    base = ["margins", "--trajectory", "sine", "--runs", "4", "--duration", "2"]
    code, stdout, err = cli(*base, *args, "--out", tmp_path / "m")
    assert code == 2 and stdout == ""
    assert err == f"agvsmc: error: {message}\n"
    assert not (tmp_path / "m").exists()


def test_the_design_is_the_case_s_not_the_grown_effect_s():
    """The SMC's switching gains are sized for the case (as compare sizes them), and stay
    as they are while an effect grows."""
    case = designed_case(_case(), "discrete")
    grown = AXES["uncertainty"].apply(case, 0.6)
    assert grown.controller == case.controller
    assert dataclasses.replace(grown, uncertainty=case.uncertainty) == case


def test_a_tuned_controller_ranks_beside_the_rule_and_the_targets_stay_the_rule_s():
    rows = [
        _row("discrete", 1.0, 1.04),
        dict(_row("discrete", 3.0, 3.1), tuning="tuned"),  # the tuned SMC holds more
        _row("kanayama", 0.9, 0.95),
    ]
    v = margins_verdict(rows)
    assert v["groups"]["delay at 100 Hz"]["best"] == ["discrete (tuned)"]
    assert v["firsts"] == {"discrete": 0, "discrete (tuned)": 1, "kanayama": 0}
    # the target is the default SMC's, as its rule designs it
    assert v["targets"]["delay at 100 Hz"] == {"target": 1.0, "held": 1.0, "met": True}


def test_the_margins_of_a_tuned_controller_are_those_of_its_tuned_options():
    pytest.importorskip("optuna")
    from agvsmc.studies.cluster import Cluster
    from agvsmc.studies.fair_tuning import FairTuning
    from agvsmc.studies.margins import tuned_case

    rule = designed_case(_case(runs=6, duration=6.0), "kanayama")
    with Cluster(workers=1, processes=False) as cluster:
        tuned, summary = tuned_case(rule, FairTuning(trials=4, runs=6), cluster)
    assert tuned is not None, summary  # (these trials beat the rule on the training vehicles)
    assert summary["training_objective"] < summary["rule_training_objective"]
    options = tuned.controller.options.as_dict()
    for key, value in summary["params"].items():
        # the tuned values are the controller's options (dotted under controller.options.)
        table = options
        *head, last = key.removeprefix("controller.options.").split(".")
        for part in head:
            table = table[part]
        assert table[last] == pytest.approx(value)
    assert tuned.controller != rule.controller
    assert dataclasses.replace(tuned, controller=rule.controller) == rule  # the case is the same
    (found,) = margin_rows(tuned, ["delay"], tolerance=0.2)
    assert found["controller"] == "kanayama" and found["held"] is not None


def test_the_experiment_s_tuning_needs_its_trials():
    from agvsmc.studies.base import EXPERIMENTS

    prepare = EXPERIMENTS["margins"].prepare
    assert prepare(tune=0) == []
    with pytest.raises(ParameterError) as exc:
        prepare(tune=0, tune_runs=10)
    assert str(exc.value) == "margins.tune_runs: give margins.tune too (the trials)"
