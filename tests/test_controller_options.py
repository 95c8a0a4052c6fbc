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
from agvsmc.control import (CONTROLLERS, ControllerChoice, ControlOutput, Controller,
                            register_controller, twin)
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
    return ControlOutput(u, u, xd[0], yd[0], 0.0, d.v_d, x.X - xd[0], x.Y - yd[0], nan,
                         x.v - d.v_d, nan, nan), memory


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
    register_controller("cruise", CruiseController, description="P control of the speed",
                        label="cruise control")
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
        simulate(LINE, controller={"name": "cruise", "options": {"k": 10.0, "v_d": 1.5}},
                 vehicle=heavy, duration=15.0, rate_hz=200.0),
        simulate(LINE, controller=ControllerChoice("cruise", CruiseOptions(k=10.0, v_d=1.5)),
                 vehicle=heavy, duration=15.0, rate_hz=200.0),
        simulate(LINE, controller="cruise", k=10.0, v_d=1.5, vehicle=heavy, duration=15.0,
                 rate_hz=200.0),
        simulate(LINE, controller=CruiseController(LINE, vehicle=heavy, rate_hz=200.0,
                                                   k=10.0, v_d=1.5), duration=15.0),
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
    assert str(err.value) == ("rate_hz: the controller instance was designed with rate_hz = "
                              "200.0, got 100.0")
    with pytest.raises(ParameterError) as err:
        RunConfig(reference=LINE, controller={"name": "cruise", "options": {"k": -1}})
    assert str(err.value) == "controller.options: k must be > 0, got -1"


def test_the_command_line_and_its_help_come_from_the_record(cruise, cli, tmp_path, capsys):
    code, out, err = cli("simulate", "--trajectory", "line", "--controller", "cruise",
                         "-o", "k=10", "--option", "v_d=1.5", "--duration", "15",
                         "--rate", "200", "--out", tmp_path / "a", "--quiet")
    assert (code, err.count("\n")) == (0, 1)  # the warning that the path was lost
    config = json.loads((tmp_path / "a" / "summary.json").read_text())["config"]
    assert config["controller"] == {"name": "cruise", "options": {"k": 10.0, "v_d": 1.5}}
    v = pd.read_csv(tmp_path / "a" / "timeseries.csv")["v"].iloc[-1]
    assert v == pytest.approx(_held_speed(10.0, 1.5, VehicleParams()), rel=1e-9)
    for argv, message in (
            (["-o", "k=-2"], "controller.options: k must be > 0, got -2"),
            (["-o", "gain=3"], "controller.options: unknown key 'gain'; its keys are k, v_d"),
            (["--gain", "kx=2"], "controller.options: unknown key 'gains'; its keys are k, "
                                 "v_d"),
            (["-o", "k=1", "-o", "k=2"], "parameter 'k' given twice")):
        code, out, err = cli("simulate", "--trajectory", "line", "--controller", "cruise",
                             *argv, "--out", tmp_path / "x")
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
    (tmp_path / "run.toml").write_text('duration = 15.0\nrate_hz = 200.0\n'
                                       '[reference]\nname = "line"\n'
                                       '[controller]\nname = "cruise"\n'
                                       '[controller.options]\nk = 10.0\n')
    code, _, err = cli("simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "a",
                       "--quiet")
    assert code == 0
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert a["config"]["controller"] == {"name": "cruise", "options": {"k": 10.0, "v_d": 1.0}}
    code, _, err = cli("simulate", "--config", tmp_path / "a" / "summary.json", "--out",
                       tmp_path / "b", "--quiet")
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert code == 0 and b == a  # the rerun is the run
    # another controller on the command line: the file's options it does not take go
    code, _, err = cli("simulate", "--config", tmp_path / "run.toml", "--controller",
                       "kanayama", "--duration", "1", "--out", tmp_path / "c", "--quiet")
    c = json.loads((tmp_path / "c" / "summary.json").read_text())["config"]["controller"]
    assert code == 0 and c["name"] == "kanayama" and set(c["options"]) == {"baseline"}


def test_a_sweep_over_its_option_runs_each_cell_with_it(cruise, tmp_path):
    from agvsmc.studies.cluster import Cluster
    from agvsmc.studies.studyfile import load_study
    from agvsmc.studies.sweep import run_sweep

    (tmp_path / "s.toml").write_text(
        '[base]\nreference = {name = "line"}\nduration = 2.0\nrate_hz = 200.0\n'
        'controller = "cruise"\nuncertainty = {rel = {M = 0.2}}\n'
        '[sweep]\nruns = 6\nseed = 3\nchunk = 4\n'
        '[sweep.grid]\n"controller.options.k" = [5.0, 40.0]\n')
    study = load_study(tmp_path / "s.toml")
    assert [c.config.options.k for c in study.cells()] == [5.0, 40.0]
    with Cluster(workers=1, processes=False) as cluster:
        result = run_sweep(study, tmp_path / "o", cluster=cluster)
    runs = result.runs()
    for k in (5.0, 40.0):
        alone = run_montecarlo(LINE, runs=6, seed=3, duration=2.0, rate_hz=200.0,
                               controller="cruise", k=k,
                               uncertainty=__import__("agvsmc").Uncertainty({"M": 0.2}))
        mine = runs[runs["controller.options.k"] == k]
        np.testing.assert_array_equal(mine["position_error_final"],
                                      alone.metrics["position_error_final"])


def test_a_comparison_runs_it_by_default_and_the_report_names_it(cruise):
    from agvsmc.report.sections import comparison_section
    from agvsmc.studies.compare import compare_controllers, compared_controllers

    assert compared_controllers()[-1] == "cruise"
    case = RunConfig(reference=LINE, duration=2.0, rate_hz=200.0)
    result = compare_controllers(case, controllers=["discrete", "cruise"],
                                 design={"k": 10.0, "gains": case.options.gains})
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
    "reference": {"name": "sine", "x": "t", "y": "sin(t)"}, "controller": "kanayama",
    "law": {"name": "improved", "params": {"k1": 1.5, "k2": 1.2, "alpha": 1.02, "beta": 0.9,
                                           "c1": 1.2, "c2": 1.4}},
    "vehicle": VehicleParams().as_dict(),
    "gains": {"kx": 1.0, "ky": 1.0, "c0": 3.0, "c1": 25.0, "c2": 10.0, "v_blend": 0.2},
    "robust": {"K_speed": 5290.0, "K_attitude": 6620.0, "boundary_layer": 1.0,
               "estimate_bandwidth": 0.0, "observer_bandwidth": 0.0},
    "baseline": {"position_rate": 2.0},
    "rate_hz": 500.0, "duration": 3.0, "feedforward": True, "x0": [0.0, 0.0, 0.0],
    "plant": None, "seed": 0, "runs": 1}


def test_a_summary_of_agvsmc_0_1_loads_into_the_controller_s_options(tmp_path):
    from agvsmc.control import BaselineOptions, BaselineTuning
    from agvsmc.sim import load_config

    config = RunConfig.from_dict(OLD_SUMMARY)
    assert config.controller == ControllerChoice(
        "kanayama", BaselineOptions(baseline=BaselineTuning(position_rate=2.0)))
    (tmp_path / "summary.json").write_text(json.dumps({"config": OLD_SUMMARY}))
    assert load_config(tmp_path / "summary.json") == config
    smc = RunConfig.from_dict({**OLD_SUMMARY, "controller": "discrete", "baseline": {},
                               "gains": {"c0": 5.0}, "feedforward": False})
    assert smc.options.gains.c0 == 5.0 and smc.options.feedforward is False
    # the new form and the old keys together: the old keys win, key by key
    both = RunConfig.from_dict({"reference": {"name": "sine"}, "gains": {"kx": 2.0},
                                "controller": {"name": "discrete", "options": {
                                    "gains": {"kx": 9.0, "c0": 4.0}}}})
    assert (both.options.gains.kx, both.options.gains.c0) == (2.0, 4.0)
    with pytest.raises(ParameterError) as err:
        RunConfig.from_dict({**OLD_SUMMARY, "gains": {"kx": 2.0}})
    assert str(err.value) == ("gains: the controller kanayama does not take it (its options: "
                              "baseline)")
