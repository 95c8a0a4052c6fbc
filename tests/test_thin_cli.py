"""The command line as a thin shell (issue 22, item 2): what it used to hold lives in the
library, where Python users get the same rules and messages."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

import agvsmc
from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.sim import Disturbance, Noise, RunConfig
from agvsmc.validation import parse_assignment, parse_integer, parse_numbers, parse_real

SRC = Path(agvsmc.__file__).parent


def test_cli_py_is_parsing_and_printing_under_400_lines_with_no_private_attributes():
    text = (SRC / "cli.py").read_text()
    assert len(text.splitlines()) < 400
    for name in ("cli.py", "cli_parser.py"):
        tree = ast.parse((SRC / name).read_text())
        private = [
            f"{name}:{node.lineno}: .{node.attr}"
            for node in ast.walk(tree)
            if isinstance(node, ast.Attribute)
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ]
        assert private == []


def test_the_text_parsers_read_what_is_typed_and_name_what_is_wrong():
    assert parse_assignment(" k = 2.5e-1 ") == ("k", 0.25)
    assert parse_assignment("method=raw", words=True) == ("method", "raw")
    assert parse_real("-.5") == -0.5
    assert parse_integer(" +12 ") == 12
    assert parse_numbers("1,-2,3e0", 3, "X,Y,THETA") == (1.0, -2.0, 3.0)
    for call, message in (
        (lambda: parse_assignment("k"), "expected NAME=VALUE, got 'k'"),
        (lambda: parse_assignment("=1"), "expected NAME=VALUE, got '=1'"),
        (lambda: parse_assignment("k=fast"), "k: expected a number, got 'fast'"),
        (
            lambda: parse_assignment("k=1 2", words=True),
            "k: expected a number or a word, got '1 2'",
        ),
        (lambda: parse_real("0x10"), "expected a number, got '0x10'"),
        (lambda: parse_integer("1.0"), "expected an integer, got '1.0'"),
        (lambda: parse_integer("9" * 31), f"expected an integer, got '{'9' * 31}'"),
        (lambda: parse_numbers("1,2", 3, "X,Y,THETA"), "expected X,Y,THETA, got '1,2'"),
    ):
        with pytest.raises(ParameterError) as exc:
            call()
        assert str(exc.value) == message


def _file(tmp_path, body: str) -> Path:
    path = tmp_path / f"run{len(list(tmp_path.iterdir()))}.toml"
    path.write_text('reference = {name = "sine"}\n' + body)
    return path


def test_a_configuration_is_checked_against_what_it_is_for(tmp_path):
    many = _file(tmp_path, "runs = 6\n")
    assert RunConfig.from_sources(many, ensemble=True).runs == 6
    with pytest.raises(ParameterError) as exc:
        RunConfig.from_sources(many, ensemble=False)
    assert str(exc.value) == (
        f"{many}: a Monte Carlo configuration (runs = 6); run it as a Monte Carlo "
        f"(montecarlo, agvsmc montecarlo)"
    )
    spread = _file(tmp_path, "x0_spread = [0.1, 0.0]\n")
    with pytest.raises(ParameterError, match=r": x0_spread: only a Monte Carlo spreads"):
        RunConfig.from_sources(spread, ensemble=False)
    plant = _file(tmp_path, "[plant]\nM = 12.0\n")
    assert RunConfig.from_sources(plant, ensemble=False).plant.M == 12.0
    with pytest.raises(ParameterError, match=r": plant: a Monte Carlo draws its true vehicles"):
        RunConfig.from_sources(plant, ensemble=True)
    assert RunConfig.from_sources(many).runs == 6  # (None: either)


def test_estimator_tuning_with_exact_sensors_is_refused_even_at_its_default():
    ref = make_trajectory("sine")
    for sensors in (None, "exact"):
        over = {"estimator.odometry_noise": 0.1} | ({"sensors": sensors} if sensors else {})
        with pytest.raises(ParameterError, match=r"^estimator: the sensors are exact"):
            RunConfig.from_sources(None, over, reference=ref)
    default = RunConfig.from_sources(None, {"sensors": "default"}, reference=ref)
    tuned = RunConfig.from_sources(
        None, {"sensors": "default", "estimator.odometry_noise": 0.1}, reference=ref
    )
    assert tuned.estimator.odometry_noise == 0.1 != default.estimator.odometry_noise


def test_loads_and_noise_take_the_command_line_form_in_files_and_overrides(tmp_path):
    path = _file(tmp_path, 'disturbance = "sine:0.2,1.5"\nnoise = "voltage=0.05,heading=0.01"\n')
    config = RunConfig.from_sources(path)
    assert config.disturbance == Disturbance(kind="sine", amplitude=0.2, frequency=1.5)
    assert config.noise == Noise(voltage=0.05, heading=0.01)
    config = RunConfig.from_sources(path, {"disturbance": "constant:-0.1"})
    assert config.disturbance == Disturbance(kind="constant", amplitude=-0.1)
    with pytest.raises(ParameterError, match="disturbance"):
        RunConfig.from_sources(path, {"disturbance": "gusty:1"})


def test_a_comparison_takes_each_option_whole_from_the_case():
    from agvsmc.studies.compare import design_options

    case = RunConfig.from_sources(
        None,
        {"controller.options.gains.c0": 7.0, "controller.options.gains.kx": 2.0},
        reference=make_trajectory("sine"),
    )
    design = design_options(case, {"controller.options.gains.kx": 3.0})
    assert (design["gains"].c0, design["gains"].kx) == (7.0, 3.0)  # the case's c0 kept
    design = design_options(case, {"controller.options.baseline.position_rate": 2.0})
    assert design["baseline"].position_rate == 2.0
    with pytest.raises(ParameterError) as exc:
        design_options(case, {"controller.options.warp": 1.0})
    assert str(exc.value) == "controller.options.warp: no controller has this option"
    with pytest.raises(ParameterError, match=r"^rate_hz: not a controller's option"):
        design_options(case, {"rate_hz": 100.0})


def test_a_comparison_file_gives_its_controllers_and_any_other_file_none(tmp_path):
    from agvsmc.studies.compare import controllers_from_file

    ran = tmp_path / "compare.json"
    ran.write_text(
        json.dumps(
            {"controllers": [{"name": "kanayama", "options": {"baseline": {"position_rate": 4}}}]}
        )
    )
    (choice,) = controllers_from_file(ran)
    assert choice.name == "kanayama" and choice.options.baseline.position_rate == 4.0
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"controller": "discrete"}))
    assert controllers_from_file(summary) is None
    assert controllers_from_file(tmp_path / "run.toml") is None
    assert controllers_from_file(tmp_path / "missing.json") is None


def test_the_cluster_checks_its_workers_before_it_starts_anything():
    pytest.importorskip("distributed")
    from agvsmc.studies.cluster import Cluster, ClusterError

    for workers in (0, 257, 2.0, True):
        with pytest.raises(ClusterError) as exc:
            Cluster(workers=workers)
        assert str(exc.value) == f"workers must be an integer in [1, 256], got {workers!r}"
    with pytest.raises(ClusterError) as exc:
        Cluster("tcp://127.0.0.1:9", workers=2)
    assert str(exc.value) == "workers: the workers of a scheduler are the cluster's own"


def test_the_reaching_summary_is_the_closed_form():
    from agvsmc.laws import make_law
    from agvsmc.report.runs import reaching_summary

    # ds/dt = -k sgn(s): |s| falls at k per second, so s0 = 3 reaches 0 after 3 / 1.5 = 2 s
    # and |s| = 1 after 2 / 1.5 s
    table, text = reaching_summary(make_law("constant", k=1.5), 3.0, 1.0)
    assert table["reaching_time"] == pytest.approx(2.0, rel=1e-12)
    assert table["time_to"] == pytest.approx(2.0 / 1.5, rel=1e-12)
    assert "reaching time  2 s\n" in text
    assert text.endswith(f"time to 1      {2.0 / 1.5:.12g} s\n")


def test_a_summary_that_cannot_be_printed_leaves_no_file(tmp_path):
    from agvsmc.output import stage_files

    out = tmp_path / "o"
    staged = stage_files(out, {"a.txt": "new"})

    def fail() -> None:
        raise OSError("pipe closed")

    with pytest.raises(OSError):
        staged.commit_after(fail)
    assert not out.exists() or list(out.iterdir()) == []
    staged = stage_files(out, {"a.txt": "new"})
    assert staged.commit_after(lambda: None) == [out / "a.txt"]
    assert (out / "a.txt").read_text() == "new"


def test_a_run_s_files_are_its_summary_figure_and_series(tmp_path):
    from agvsmc.report.files import RUN_FILES, run_files
    from agvsmc.report.runs import run_summary
    from agvsmc.sim import run_single

    result = run_single(
        RunConfig.from_sources(None, {"duration": 0.2}, reference=make_trajectory("line"))
    )
    outputs = run_files(result)
    assert set(outputs.files) | set(outputs.writers) == set(RUN_FILES)
    assert json.loads(outputs.summary) == json.loads(outputs.files["summary.json"])
    assert json.loads(outputs.summary)["config"]["duration"] == 0.2
    assert outputs.files["tracking.png"][:8] == b"\x89PNG\r\n\x1a\n"
    assert outputs.text == run_summary(result)


def test_a_law_by_its_flag_is_the_whole_law_and_a_comparison_names_it_first(cli, tmp_path):
    code, out, err = cli(
        "simulate", "--trajectory", "line", "--law", "improved", "-o", "law.params.k1=2",
        "--out", tmp_path / "a",
    )  # fmt: skip
    assert (code, err) == (
        2,
        "agvsmc: error: -o law.params.k1: law is given twice (also by its own flag)\n",
    )
    from agvsmc.studies.compare import design_options

    case = RunConfig.from_sources(None, {}, reference=make_trajectory("line"))
    # the parameters of the law named, whatever the order they come in
    over = {"controller.options.law.params.k": 2.0, "controller.options.law.name": "constant"}
    law = design_options(case, over)["law"]
    assert (law.name, law.k) == ("constant", 2.0)


def test_a_study_command_refuses_bad_cluster_options_before_it_writes(cli, tmp_path):
    pytest.importorskip("distributed")
    study = tmp_path / "s.toml"
    study.write_text(
        '[base]\nreference = {name = "line"}\nduration = 0.5\n'
        '[sweep]\nruns = 2\n[sweep.grid]\n"gains.kx" = [1.0, 2.0]\n'
    )
    for extra, message in (
        (["--workers", "0"], "workers must be an integer in [1, 256], got 0"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "workers: the workers of a "
         "scheduler are the cluster's own"),
    ):  # fmt: skip
        code, out, err = cli("sweep", study, "--out", tmp_path / "o", *extra)
        assert (code, out, err) == (2, "", f"agvsmc: error: {message}\n")
        assert not (tmp_path / "o").exists()


def test_compare_without_a_file_runs_the_defaults_its_help_states(tmp_path):
    from agvsmc.cli import _config
    from agvsmc.cli_parser import parse_command_line

    args = parse_command_line(["compare", "--trajectory", "sine", "--out", str(tmp_path / "c")])
    config = _config(args, montecarlo=True, design=False)
    assert config.runs == 1000  # "--runs ... (default 1000)", "--uncertainty ... (default 0.2)"
    assert set(config.uncertainty.relative().values()) == {0.2}
    assert config.uncertainty.distribution == "uniform"


def test_dask_is_quiet_unless_asked(monkeypatch):
    pytest.importorskip("distributed")
    import logging

    from agvsmc.studies.cluster import DASK_LOG, dask_log_level

    monkeypatch.delenv(DASK_LOG, raising=False)
    assert dask_log_level() > logging.CRITICAL
    assert logging.getLogger("distributed.worker").getEffectiveLevel() > logging.CRITICAL
    monkeypatch.setenv(DASK_LOG, "info")
    assert dask_log_level() == logging.INFO == logging.getLogger("distributed").level


def test_a_vector_of_the_wrong_length_is_named_on_the_command_line(cli, tmp_path):
    with pytest.raises(ParameterError, match=r"^expected X,Y,THETA, got '1,2,3,4'$"):
        parse_numbers("1,2,3,4", 3, "X,Y,THETA")
    code, out, err = cli("simulate", "--trajectory", "sine", "--x0", "1,2,3,4", "--out", tmp_path)
    assert (code, err) == (2, "agvsmc: error: argument --x0: expected X,Y,THETA, got '1,2,3,4'\n")


def test_reaching_level_zero_is_the_reaching_time(cli):
    code, out, err = cli("reaching", "constant", "--s0", "3", "--to", "0", "-p", "k=1.5", "--json")
    table = json.loads(out)
    assert code == 0 and table["time_to"] == pytest.approx(2.0, rel=1e-12) == table["reaching_time"]


def test_a_rerun_of_mixed_controllers_gives_each_only_the_options_it_takes():
    from agvsmc.control import ControllerChoice
    from agvsmc.studies.compare import prepare_comparison

    case = RunConfig.from_sources(
        None, {"runs": 2, "duration": 0.5}, reference=make_trajectory("sine")
    )
    ran = [ControllerChoice.of(n) for n in ("discrete", "kanayama", "smc-sign")]
    config, controllers, design = prepare_comparison(case, [], {"feedforward": False}, ran=ran)
    assert [c.name for c in controllers] == ["discrete", "kanayama", "smc-sign"]
    assert [getattr(c.options, "feedforward", None) for c in controllers] == [False, None, False]
    assert set(design) == {"robust"}  # sized for smc-sign's switching term (docs/robust.md)


def test_a_json_configuration_with_a_key_given_twice_is_refused(cli, tmp_path):
    path = tmp_path / "summary.json"
    path.write_text('{"config": {"reference": {"name": "sine"}, "rate_hz": 100, "rate_hz": 200}}')
    code, out, err = cli("simulate", "--config", path, "--out", tmp_path / "o")
    assert (code, out) == (2, "")
    assert err == f"agvsmc: error: {path}: invalid JSON: the key 'rate_hz' is given twice\n"
    assert not (tmp_path / "o").exists()


def test_a_printed_line_cuts_long_values_and_keeps_the_reason(cli, tmp_path):
    from agvsmc._program import one_line

    name = "c" * 300
    assert one_line(f"unknown trajectory '{name}'; choose from a") == (
        f"unknown trajectory '{'c' * 80}'... (300 characters); choose from a"
    )
    text = "it's 'short' and " + "x" * 100 + " isn't quoted"  # apostrophes pair nothing
    assert one_line(text) == text
    path = tmp_path / ("d" * 2000)
    code, out, err = cli("simulate", "--config", path, "--out", tmp_path / "o")
    assert code == 2 and len(err) < 1000
    assert err.endswith(" characters): cannot read (No such file or directory)\n")
