"""Each controller owns its options (issue 22, item 1): a new controller with its own
tuning record is one module and a registration, and appears in the Python API, the
command line and its help, configuration files and summary.json, study files, a sweep and
a comparison with no other edit. Files of agvsmc 0.1 still load."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd
import pytest

from agvsmc import ParameterError, make_trajectory, run_montecarlo, simulate
from agvsmc.control import (
    CONTROLLERS,
    ControllerChoice,
    ControlOutput,
    Controller,
    register_controller,
    twin,
)
from agvsmc.plant import VehicleParams
from agvsmc.sim import RunConfig
from agvsmc.validation import POSITIVE, Validated, param

LINE = make_trajectory("line")


class CruiseDesign(NamedTuple):
    k: float
    v_d: float
    u_limit: float


class CruiseMemory(NamedTuple):
    pass


@twin
def cruise_step(d, memory, t, x, xd, yd, hd):
    """The same voltage on both wheels, proportional to the speed error: straight ahead."""
    u = d.k * (d.v_d - x.v)
    if u > d.u_limit:
        u = d.u_limit
    elif u < -d.u_limit:
        u = -d.u_limit
    nan = math.nan
    return ControlOutput(
        u, u, xd[0], yd[0], 0.0, d.v_d, x.X - xd[0], x.Y - yd[0], nan, x.v - d.v_d, nan, nan
    ), memory


@dataclass(frozen=True, kw_only=True)
class CruiseOptions(Validated):
    """The cruise controller's own tuning."""

    label = "controller.options"

    k: float = param(40.0, POSITIVE, "gain on the speed error, V s/m")
    v_d: float = param(1.0, POSITIVE, "cruise speed, m/s")


class CruiseController(Controller):
    """P control of the speed, no steering."""

    Options = CruiseOptions
    kernel_step = staticmethod(cruise_step)

    def __init__(self, reference, *, vehicle=None, rate_hz=1000.0, k=40.0, v_d=1.0):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        self.k, self.v_d = k, v_d
        self._design = CruiseDesign(k, v_d, self.vehicle.u_max)
        self.reset()

    @property
    def design(self):
        return self._design

    def initial_memory(self):
        return CruiseMemory()


@pytest.fixture
def cruise():
    register_controller(
        "cruise", CruiseController, description="P control of the speed", label="cruise control"
    )
    try:
        yield
    finally:
        CONTROLLERS.pop("cruise")


def _held_speed(k: float, v_d: float, vehicle: VehicleParams) -> float:
    """The speed P control holds: at rest in speed the wheels' torque is zero, so the
    voltage is the back-EMF, u = k_e v / r, and u = k (v_d - v)."""
    g = k * vehicle.r / vehicle.k_e
    return v_d * g / (1.0 + g)


def test_the_python_api_takes_a_name_a_table_a_choice_an_instance_or_keywords(cruise):
    heavy = VehicleParams(M=28.0, k_e=0.6)
    expected = _held_speed(10.0, 1.5, heavy)  # 0.75 m/s (not the default's 0.89 of 1)
    runs = [
        simulate(
            LINE,
            controller={"name": "cruise", "options": {"k": 10.0, "v_d": 1.5}},
            vehicle=heavy,
            duration=15.0,
            rate_hz=200.0,
        ),
        simulate(
            LINE,
            controller=ControllerChoice("cruise", CruiseOptions(k=10.0, v_d=1.5)),
            vehicle=heavy,
            duration=15.0,
            rate_hz=200.0,
        ),
        simulate(
            LINE, controller="cruise", k=10.0, v_d=1.5, vehicle=heavy, duration=15.0, rate_hz=200.0
        ),
        simulate(
            LINE,
            controller=CruiseController(LINE, vehicle=heavy, rate_hz=200.0, k=10.0, v_d=1.5),
            duration=15.0,
        ),
    ]
    for r in runs:
        assert r.v[-1] == pytest.approx(expected, rel=1e-9)
        assert r.config["controller"] == {"name": "cruise", "options": {"k": 10.0, "v_d": 1.5}}
        np.testing.assert_array_equal(r.u_left, runs[0].u_left)
    mc = run_montecarlo(LINE, runs=2, controller="cruise", k=10.0, duration=2.0)
    assert mc.config["controller"]["options"]["k"] == 10.0
    with pytest.raises(ParameterError) as err:
        simulate(LINE, controller="cruise", gains=None, law=1)
    assert str(err.value) == "law: the controller cruise does not take it (its options: k, v_d)"
    with pytest.raises(ParameterError) as err:
        simulate(LINE, controller=CruiseController(LINE, rate_hz=200.0), rate_hz=100.0)
    assert str(err.value) == (
        "rate_hz: the controller instance was designed with rate_hz = 200.0, got 100.0"
    )
    with pytest.raises(ParameterError) as err:
        RunConfig(reference=LINE, controller={"name": "cruise", "options": {"k": -1}})
    assert str(err.value) == "controller.options: k must be > 0, got -1"


def test_the_command_line_and_its_help_come_from_the_record(cruise, cli, tmp_path, capsys):
    code, out, err = cli(
        "simulate",
        "--trajectory",
        "line",
        "--controller",
        "cruise",
        "-o",
        "k=10",
        "--option",
        "v_d=1.5",
        "--duration",
        "15",
        "--rate",
        "200",
        "--out",
        tmp_path / "a",
        "--quiet",
    )
    assert (code, err.count("\n")) == (0, 1)  # the warning that the path was lost
    config = json.loads((tmp_path / "a" / "summary.json").read_text())["config"]
    assert config["controller"] == {"name": "cruise", "options": {"k": 10.0, "v_d": 1.5}}
    v = pd.read_csv(tmp_path / "a" / "timeseries.csv")["v"].iloc[-1]
    assert v == pytest.approx(_held_speed(10.0, 1.5, VehicleParams()), rel=1e-9)
    for argv, message in (
        (["-o", "k=-2"], "controller.options: k must be > 0, got -2"),
        (["-o", "gain=3"], "controller.options: unknown key 'gain'; its keys are k, v_d"),
        (["--gain", "kx=2"], "controller.options: unknown key 'gains'; its keys are k, v_d"),
        (["-o", "k=1", "-o", "k=2"], "parameter 'k' given twice"),
    ):
        code, out, err = cli(
            "simulate",
            "--trajectory",
            "line",
            "--controller",
            "cruise",
            *argv,
            "--out",
            tmp_path / "x",
        )
        assert (code, out, err) == (2, "", f"agvsmc: error: {message}\n")
        assert not (tmp_path / "x").exists()
    from agvsmc.cli import main

    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "cruise P control of the speed" in text
    assert "k (-o k=VALUE; controllers cruise): gain on the speed error, V s/m" in text
    assert "v_d (-o v_d=VALUE; controllers cruise): cruise speed, m/s" in text


def test_a_configuration_file_names_the_controller_and_its_options(cruise, cli, tmp_path):
    (tmp_path / "run.toml").write_text(
        "duration = 15.0\nrate_hz = 200.0\n"
        '[reference]\nname = "line"\n'
        '[controller]\nname = "cruise"\n'
        "[controller.options]\nk = 10.0\n"
    )
    code, _, err = cli(
        "simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "a", "--quiet"
    )
    assert code == 0
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert a["config"]["controller"] == {"name": "cruise", "options": {"k": 10.0, "v_d": 1.0}}
    code, _, err = cli(
        "simulate", "--config", tmp_path / "a" / "summary.json", "--out", tmp_path / "b", "--quiet"
    )
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert code == 0 and b == a  # the rerun is the run
    # another controller on the command line: the file's options it does not take go
    code, _, err = cli(
        "simulate",
        "--config",
        tmp_path / "run.toml",
        "--controller",
        "kanayama",
        "--duration",
        "1",
        "--out",
        tmp_path / "c",
        "--quiet",
    )
    c = json.loads((tmp_path / "c" / "summary.json").read_text())["config"]["controller"]
    assert code == 0 and c["name"] == "kanayama" and set(c["options"]) == {"baseline"}


def test_a_sweep_over_its_option_runs_each_cell_with_it(cruise, tmp_path):
    from agvsmc.studies.cluster import Cluster
    from agvsmc.studies.studyfile import load_study
    from agvsmc.studies.sweep import run_sweep

    (tmp_path / "s.toml").write_text(
        '[base]\nreference = {name = "line"}\nduration = 2.0\nrate_hz = 200.0\n'
        'controller = "cruise"\nuncertainty = {rel = {M = 0.2}}\n'
        "[sweep]\nruns = 6\nseed = 3\nchunk = 4\n"
        '[sweep.grid]\n"controller.options.k" = [5.0, 40.0]\n'
    )
    study = load_study(tmp_path / "s.toml")
    assert [c.config.options.k for c in study.cells()] == [5.0, 40.0]
    with Cluster(workers=1, processes=False) as cluster:
        result = run_sweep(study, tmp_path / "o", cluster=cluster)
    runs = result.runs()
    for k in (5.0, 40.0):
        alone = run_montecarlo(
            LINE,
            runs=6,
            seed=3,
            duration=2.0,
            rate_hz=200.0,
            controller="cruise",
            k=k,
            uncertainty=__import__("agvsmc").Uncertainty({"M": 0.2}),
        )
        mine = runs[runs["controller.options.k"] == k]
        np.testing.assert_array_equal(
            mine["position_error_final"], alone.metrics["position_error_final"]
        )


def test_a_comparison_runs_it_by_default_and_the_report_names_it(cruise):
    from agvsmc.report.sections import comparison_section
    from agvsmc.studies.compare import compare_controllers, compared_controllers

    assert compared_controllers()[-1] == "cruise"
    case = RunConfig(reference=LINE, duration=2.0, rate_hz=200.0)
    result = compare_controllers(
        case, controllers=["discrete", "cruise"], design={"k": 10.0, "gains": case.options.gains}
    )
    rows = {r.controller: r for r in result.rows}
    alone = simulate(LINE, controller="cruise", k=10.0, duration=2.0, rate_hz=200.0)
    assert rows["cruise"].late_error == alone.metrics["position_error_late_max"]
    assert "cruise" in comparison_section(result).text
    assert CONTROLLERS["cruise"].label == "cruise control"
    instance = CruiseController(LINE, rate_hz=200.0, k=10.0)
    again = compare_controllers(case, controllers=[instance]).rows[0]
    assert again.late_error == rows["cruise"].late_error


#: A summary.json's config as agvsmc 0.1 wrote it: the controller by name, every
#: controller's options at the top level (defaults for those it does not take).
OLD_SUMMARY = {
    "reference": {"name": "sine", "x": "t", "y": "sin(t)"},
    "controller": "kanayama",
    "law": {
        "name": "improved",
        "params": {"k1": 1.5, "k2": 1.2, "alpha": 1.02, "beta": 0.9, "c1": 1.2, "c2": 1.4},
    },
    "vehicle": VehicleParams().as_dict(),
    "gains": {"kx": 1.0, "ky": 1.0, "c0": 3.0, "c1": 25.0, "c2": 10.0, "v_blend": 0.2},
    "robust": {
        "K_speed": 5290.0,
        "K_attitude": 6620.0,
        "boundary_layer": 1.0,
        "estimate_bandwidth": 0.0,
        "observer_bandwidth": 0.0,
    },
    "baseline": {"position_rate": 2.0},
    "rate_hz": 500.0,
    "duration": 3.0,
    "feedforward": True,
    "x0": [0.0, 0.0, 0.0],
    "plant": None,
    "seed": 0,
    "runs": 1,
}


def test_a_summary_of_agvsmc_0_1_loads_into_the_controller_s_options(tmp_path):
    from agvsmc.control import BaselineOptions, BaselineTuning
    from agvsmc.sim import load_config

    config = RunConfig.from_dict(OLD_SUMMARY)
    assert config.controller == ControllerChoice(
        "kanayama", BaselineOptions(baseline=BaselineTuning(position_rate=2.0))
    )
    (tmp_path / "summary.json").write_text(json.dumps({"config": OLD_SUMMARY}))
    assert load_config(tmp_path / "summary.json") == config
    smc = RunConfig.from_dict(
        {
            **OLD_SUMMARY,
            "controller": "discrete",
            "baseline": {},
            "gains": {"c0": 5.0},
            "feedforward": False,
        }
    )
    assert smc.options.gains.c0 == 5.0 and smc.options.feedforward is False
    # 0.1 wrote all five gains (the paper's) in a summary: they run as they did
    old = RunConfig.from_dict({**OLD_SUMMARY, "controller": "discrete", "baseline": {}})
    d = old.build_controller().design
    assert (d.kx, d.ky, d.c0, d.c1, d.c2) == (1.0, 1.0, 3.0, 25.0, 10.0)
    # the new form and the old keys together: merged key by key (a key in both: refused)
    both = RunConfig.from_dict(
        {
            "reference": {"name": "sine"},
            "gains": {"kx": 2.0},
            "controller": {"name": "discrete", "options": {"gains": {"c0": 4.0}}},
        }
    )
    assert (both.options.gains.kx, both.options.gains.c0) == (2.0, 4.0)
    with pytest.raises(ParameterError) as err:
        RunConfig.from_dict({**OLD_SUMMARY, "gains": {"kx": 2.0}})
    assert str(err.value) == (
        "gains: the controller kanayama does not take it (its options: baseline)"
    )


# --- found by a hostile trial of the options (each failed before its fix) ----------------


def test_an_instance_runs_as_the_registration_that_builds_it_as_it_is():
    from agvsmc.control import SMCController

    for kwargs, name in (
        ({"mode": "continuous", "switching": "sign"}, "continuous-switching"),
        ({"mode": "continuous", "estimator": "eso"}, "continuous-eso"),
        ({"mode": "continuous", "switching": "boundary"}, "continuous-boundary"),
        ({"mode": "discrete", "estimator": "none"}, "discrete-nominal"),
    ):
        mine = simulate(LINE, controller=SMCController(LINE, **kwargs), duration=1.0)
        named = simulate(LINE, controller=name, duration=1.0)
        assert mine.config["controller"]["name"] == name
        np.testing.assert_array_equal(mine.u_left, named.u_left)


def test_options_without_a_controller_name_are_the_default_controller_s(cli, tmp_path):
    config = RunConfig.from_sources(None, {"controller.options.gains.c0": 5.0, "reference": "sine"})
    assert (config.controller.name, config.options.gains.c0) == ("discrete", 5.0)
    (tmp_path / "g.toml").write_text(
        '[reference]\nname = "line"\n[controller.options.gains]\nc0 = 4.0\n'
    )
    code, _, err = cli(
        "simulate",
        "--config",
        tmp_path / "g.toml",
        "--controller",
        "continuous",
        "--duration",
        "0.5",
        "--out",
        tmp_path / "o",
        "--quiet",
    )
    ran = json.loads((tmp_path / "o" / "summary.json").read_text())["config"]["controller"]
    assert code == 0 and ran["name"] == "continuous" and ran["options"]["gains"]["c0"] == 4.0


def test_a_fixed_law_named_in_a_table_or_a_keyword_is_refused_even_as_the_default(cli, tmp_path):
    from agvsmc.laws import ImprovedLaw

    message = (
        "law: the controller smc-sign fixes it (the constant law, k = 1.5); for "
        "another law choose another controller (e.g. continuous-switching)"
    )
    for attempt in (
        lambda: ControllerChoice("smc-sign", {"law": {"name": "improved"}}),
        lambda: simulate(LINE, controller="smc-sign", law=ImprovedLaw(), duration=0.1),
    ):
        with pytest.raises(ParameterError) as err:
            attempt()
        assert str(err.value) == message
    code, out, err = cli(
        "simulate",
        "--trajectory",
        "line",
        "--controller",
        "smc-sign",
        "--law",
        "improved",
        "--out",
        tmp_path / "x",
    )
    assert (code, err) == (2, f"agvsmc: error: {message}\n") and not (tmp_path / "x").exists()
    assert ControllerChoice("smc-sign").options.law.name == "constant"  # not named: fixed


def test_one_setting_named_twice_is_refused(cli, tmp_path):
    from agvsmc.studies.studyfile import StudyFileError, load_study

    with pytest.raises(ParameterError) as err:
        RunConfig.from_dict(
            {
                "reference": {"name": "sine"},
                "gains": {"c0": 6.0},
                "controller": {"name": "discrete", "options": {"gains": {"c0": 5.0}}},
            }
        )
    assert str(err.value) == (
        "gains.c0 is given twice, as gains.c0 = 6.0 and controller.options.gains.c0 = 5.0"
    )
    (tmp_path / "s.toml").write_text(
        '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 2\n'
        '[sweep.grid]\n"gains.kx" = [1.0, 2.0]\n'
        '"controller.options.gains.kx" = [1.0, 2.0]\n'
    )
    with pytest.raises(StudyFileError) as err:
        load_study(tmp_path / "s.toml")
    assert str(err.value).endswith(
        "'controller.options.gains.kx' and 'gains.kx' name the "
        "same setting (controller.options.gains.kx)"
    )
    code, _, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--gain",
        "c0=5",
        "-o",
        "gains.c0=6",
        "--out",
        tmp_path / "x",
    )
    assert (code, err) == (
        2,
        "agvsmc: error: -o gains.c0: gains.c0 is given twice (also by its own flag)\n",
    )


def test_a_new_law_by_its_dotted_name_takes_its_own_parameters(cli, tmp_path):
    code, _, err = cli(
        "simulate",
        "--trajectory",
        "sine",
        "--duration",
        "0.5",
        "-o",
        "law.name=power",
        "--out",
        tmp_path / "a",
        "--quiet",
    )
    law = json.loads((tmp_path / "a" / "summary.json").read_text())["config"]["controller"][
        "options"
    ]["law"]
    from agvsmc.laws import make_law

    assert code == 0 and law == {"name": "power", "params": make_law("power").as_dict()}


def test_a_comparison_records_and_reruns_the_options_that_ran(cli, tmp_path):
    code, _, err = cli(
        "compare",
        "--trajectory",
        "line",
        "--duration",
        "0.5",
        "--runs",
        "2",
        "--controllers",
        "discrete,kanayama",
        "--baseline",
        "position_rate=2",
        "--gain",
        "c0=5",
        "--out",
        tmp_path / "c",
        "--quiet",
    )
    first = json.loads((tmp_path / "c" / "compare.json").read_text())
    ran = {c["name"]: c["options"] for c in first["controllers"]}
    assert code == 0 and ran["discrete"]["gains"]["c0"] == 5.0
    assert ran["kanayama"]["baseline"]["position_rate"] == 2.0
    code, _, err = cli(
        "compare", "--config", tmp_path / "c" / "compare.json", "--out", tmp_path / "d", "--quiet"
    )
    again = json.loads((tmp_path / "d" / "compare.json").read_text())

    def numbers(rows):  # (the compute time per step is measured, not computed)
        return [{k: v for k, v in r.items() if k != "step_time_us"} for r in rows]

    assert code == 0 and numbers(again["rows"]) == numbers(first["rows"])
    code, _, err = cli(
        "compare",
        "--trajectory",
        "line",
        "--runs",
        "2",
        "--controllers",
        "kanayama,lqr",
        "--gain",
        "c0=5",
        "--out",
        tmp_path / "e",
    )
    assert (code, err) == (
        2,
        "agvsmc: error: design: gains: none of the controllers named (kanayama, lqr) takes it\n",
    )


def test_a_compared_instance_must_fit_the_case():
    from agvsmc.control import SMCController
    from agvsmc.studies.compare import compare_controllers

    case = RunConfig(reference=LINE, duration=0.3)
    with pytest.raises(ParameterError) as err:
        compare_controllers(case, controllers=[SMCController(LINE, rate_hz=200.0)])
    assert str(err.value) == (
        "controllers: the discrete instance was designed with rate_hz = 200.0, the case has 1000.0"
    )
    with pytest.raises(ParameterError) as err:
        compare_controllers(case, controllers=[SMCController(make_trajectory("sine"))])
    assert str(err.value) == (
        "controllers: the discrete instance was built for another reference than the case's"
    )


def test_bad_tables_and_overrides_are_parameter_errors():
    from agvsmc.control import Gains

    r = simulate(LINE, gains={"c0": 5.0}, duration=0.1)  # a table for a record option
    assert r.config["controller"]["options"]["gains"] == {**Gains().as_dict(), "c0": 5.0}
    for attempt, message in (
        (
            lambda: RunConfig.from_sources(None, {3: 1}),
            "overrides: a key must be a dotted name, got 3",
        ),
        (
            lambda: RunConfig.from_sources(None, "rate_hz=100"),
            "overrides must be a table of dotted keys, got 'rate_hz=100'",
        ),
        (lambda: RunConfig.from_sources(3, {}), "base must be a RunConfig or a file's path, got 3"),
        (
            lambda: RunConfig.from_sources(None, {"controller.name": None}),
            "controller.name must be a registered controller's name, got None",
        ),
        (
            lambda: RunConfig.from_dict(
                {
                    "reference": {"name": "sine"},
                    "feedforward": False,
                    "controller": {"name": "discrete", "options": []},
                }
            ),
            "configuration: controller.options must be a table, got []",
        ),
    ):
        with pytest.raises(ParameterError) as err:
            attempt()
        assert str(err.value) == message


def test_a_sweep_of_cases_with_different_controllers_draws_and_reports(tmp_path):
    from agvsmc.report.sections import sweep_section
    from agvsmc.studies.cluster import Cluster
    from agvsmc.studies.studyfile import load_study
    from agvsmc.studies.sweep import run_sweep

    (tmp_path / "s.toml").write_text(
        '[base]\nreference = {name = "line"}\nduration = 1.0\nrate_hz = 200.0\n'
        '[sweep]\nruns = 2\nplot = ["gains.kx", "baseline.position_rate"]\n'
        '[[sweep.cases]]\ncontroller = "discrete"\n"gains.kx" = 2.0\n'
        '[[sweep.cases]]\ncontroller = "kanayama"\n"baseline.position_rate" = 2.0\n'
    )
    with Cluster(workers=1, processes=False) as cluster:
        result = run_sweep(load_study(tmp_path / "s.toml"), tmp_path / "o", cluster=cluster)
    cells = result.to_frame()
    assert cells["gains.kx"].tolist()[0] == 2.0 and np.isnan(cells["gains.kx"].tolist()[1])
    section = sweep_section(result, source="s.toml")  # the heat map's axes have a "none"
    assert section.figures["sweep.png"].axes and "kanayama" in section.text


def test_a_sweep_axis_naming_one_controller_twice_is_refused(tmp_path):
    from agvsmc.studies.studyfile import StudyFileError, load_study

    (tmp_path / "s.toml").write_text(
        '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 2\n'
        '[sweep.grid]\ncontroller = ["discrete", "kanayama", '
        '"smc"]\n'
    )
    with pytest.raises(StudyFileError) as err:
        load_study(tmp_path / "s.toml")
    assert str(err.value).endswith(
        "axis 'controller' names the controller 'discrete' twice (discrete, kanayama, smc)"
    )


# --- found by a review of the day's diff (each failed before its fix) --------------------


def test_compare_takes_the_switching_gains_given_and_reruns_with_options(cli, tmp_path):
    code, _, err = cli(
        "compare",
        "--trajectory",
        "circle",
        "--duration",
        "0.5",
        "--runs",
        "2",
        "--controllers",
        "continuous-switching,discrete",
        "--robust",
        "K_speed=100",
        "--robust",
        "K_attitude=200",
        "--out",
        tmp_path / "a",
        "--quiet",
    )
    ran = {
        c["name"]: c["options"]
        for c in json.loads((tmp_path / "a" / "compare.json").read_text())["controllers"]
    }
    robust = ran["continuous-switching"]["robust"]
    assert code == 0 and (robust["K_speed"], robust["K_attitude"]) == (100.0, 200.0)
    code, _, err = cli(
        "compare",
        "--config",
        tmp_path / "a" / "compare.json",
        "--gain",
        "kx=3",
        "--out",
        tmp_path / "b",
        "--quiet",
    )
    again = {
        c["name"]: c["options"]
        for c in json.loads((tmp_path / "b" / "compare.json").read_text())["controllers"]
    }
    assert code == 0 and again["discrete"]["gains"]["kx"] == 3.0
    assert again["continuous-switching"]["robust"]["K_speed"] == 100.0  # as it ran


def test_compare_from_a_file_of_a_controller_with_a_fixed_law_takes_another_law(cli, tmp_path):
    cli(
        "simulate",
        "--trajectory",
        "circle",
        "--controller",
        "smc-sign",
        "--duration",
        "0.5",
        "--out",
        tmp_path / "s",
        "--quiet",
    )
    code, _, err = cli(
        "compare",
        "--config",
        tmp_path / "s" / "summary.json",
        "--controllers",
        "discrete,continuous",
        "--law",
        "power",
        "--runs",
        "1",
        "--out",
        tmp_path / "c",
        "--quiet",
    )
    ran = {
        c["name"]: c["options"]
        for c in json.loads((tmp_path / "c" / "compare.json").read_text())["controllers"]
    }
    assert (code, err) == (0, "") and ran["discrete"]["law"]["name"] == "power"


def test_an_instance_of_a_registration_that_fixes_more_is_named_by_it():
    sign = CONTROLLERS["smc-sign"].build(LINE)
    assert ControllerChoice.of(sign).name == "smc-sign"
    assert (
        ControllerChoice.of(CONTROLLERS["continuous-switching"].build(LINE)).name
        == "continuous-switching"
    )


def test_a_study_names_the_controller_once_and_switches_it_as_the_command_line(tmp_path):
    from agvsmc.studies.studyfile import StudyFileError, load_study

    (tmp_path / "a.toml").write_text(
        '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 2\n'
        '[sweep.grid]\ncontroller = ["discrete", "kanayama"]\n'
        '"controller.name" = ["lqr", "pure-pursuit"]\n'
    )
    with pytest.raises(StudyFileError) as err:
        load_study(tmp_path / "a.toml")
    assert "name the same setting (controller)" in str(err.value)
    (tmp_path / "b.toml").write_text(
        '[base]\nreference = {name = "sine"}\n'
        "[base.gains]\nc0 = 5.0\n[sweep]\nruns = 2\n"
        '[sweep.grid]\ncontroller = ["discrete", "kanayama"]\n'
    )
    smc, baseline = (c.config for c in load_study(tmp_path / "b.toml").cells())
    assert smc.options.gains.c0 == 5.0 and baseline.controller.name == "kanayama"
    assert baseline.options.field_names() == ("baseline",)  # gains not carried to it


def test_a_string_or_flag_axis_is_empty_where_the_controller_has_no_such_option():
    from agvsmc.studies.sweep import _kind

    assert (_kind(["constant", None]), _kind([False, None]), _kind([2.0, None])) == (
        "str",
        "bool",
        "float",
    )
    assert _kind([None, None]) == "json"
