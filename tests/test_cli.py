"""Command line: ``agvsmc reaching`` and ``agvsmc reproduce`` (in-process, one subprocess)."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from agvsmc.cli import main
from agvsmc.laws import LAWS, make_law

LAW_NAMES = ["constant", "exponential", "power", "quick-power", "double-power", "improved"]
QP = {"k1": 1.5, "k2": 1.2, "beta": 0.9}
DP = {"k1": 1.5, "k2": 1.2, "alpha": 1.02, "beta": 0.9}
IMP = {**DP, "c1": 1.2, "c2": 1.4}
JSON_KEYS = {"law", "params", "s0", "reaching_time", "bound", "time_to"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FILES = {"fig4_reaching.png", "metrics.json", "report.md"}


def qp_time(s0, level=0.0, k1=1.5, k2=1.2, beta=0.9):
    """Quick power closed form: time for |s| to fall from |s0| to level."""
    p = 1.0 - beta
    return math.log((k1 + k2 * abs(s0) ** p) / (k1 + k2 * level**p)) / (k2 * p)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def reaching_json(capsys, *argv):
    code, out, err = run(capsys, "reaching", *argv, "--json")
    assert (code, err) == (0, "")
    assert out.count("\n") == 1
    data = json.loads(out)
    assert set(data) == JSON_KEYS
    return data


# --- agvsmc reaching: values ---------------------------------------------------------


@pytest.mark.parametrize("s0", [10.0, -3.5, 0.2])
def test_quick_power_defaults(capsys, s0):
    d = reaching_json(capsys, "quick-power", "--s0", s0)
    assert d["law"] == "quick-power"
    assert d["params"] == QP
    assert d["s0"] == s0
    assert d["reaching_time"] == pytest.approx(qp_time(s0), rel=1e-12)
    assert d["bound"] == pytest.approx(qp_time(s0), rel=1e-12)  # closed form: bound is exact
    assert d["time_to"] is None


def test_quick_power_override_and_time_to(capsys):
    d = reaching_json(capsys, "quick-power", "--s0", 10, "-p", "k1=2", "--to", 1)
    assert d["params"] == {"k1": 2.0, "k2": 1.2, "beta": 0.9}
    assert d["reaching_time"] == pytest.approx(qp_time(10, k1=2.0), rel=1e-12)
    assert d["time_to"] == pytest.approx(qp_time(10, 1.0, k1=2.0), rel=1e-12)
    d = reaching_json(capsys, "quick-power", "--s0", 4, "--param", "beta=0.5", "-p", "k2=3")
    assert d["params"] == {"k1": 1.5, "k2": 3.0, "beta": 0.5}
    assert d["reaching_time"] == pytest.approx(qp_time(4, k2=3.0, beta=0.5), rel=1e-12)
    assert reaching_json(capsys, "quick_power", "--s0", 10)["law"] == "quick-power"


@pytest.mark.parametrize("extra, k", [([], 1.5), (["-p", "k=4"], 4.0)])
def test_constant(capsys, extra, k):
    d = reaching_json(capsys, "constant", "--s0", -7.5, *extra, "--to", 2)
    assert d["params"] == {"k": k}
    assert d["reaching_time"] == pytest.approx(7.5 / k, rel=1e-14)
    assert d["time_to"] == pytest.approx(5.5 / k, rel=1e-14)


def test_double_power_bound(capsys):
    d = reaching_json(capsys, "double-power", "--s0", 10)
    assert d["params"] == DP
    assert d["bound"] == pytest.approx(1 / (1.5 * 0.02) + 1 / (1.2 * 0.1), rel=1e-12)
    assert 0 < d["reaching_time"] < d["bound"]
    d = reaching_json(capsys, "double-power", "--s0", 10, "-p", "k1=2", "-p", "alpha=1.5")
    assert d["params"] == {**DP, "k1": 2.0, "alpha": 1.5}
    assert d["bound"] == pytest.approx(1 / (2 * 0.5) + 1 / (1.2 * 0.1), rel=1e-12)


@pytest.mark.parametrize(
    "s0, expected",
    [
        (10.0, (1 - 10 ** (1 - 1.02)) / (1.5 * 0.02) + 1 / (1.2 * 0.1)),
        (-10.0, (1 - 10 ** (1 - 1.02)) / (1.5 * 0.02) + 1 / (1.2 * 0.1)),
        (0.5, 1 / (1.2 * 0.1)),
    ],
)
def test_improved_bound(capsys, s0, expected):
    d = reaching_json(capsys, "improved", "--s0", s0)
    assert d["params"] == IMP
    assert d["bound"] == pytest.approx(expected, rel=1e-12)
    assert 0 < d["reaching_time"] < d["bound"]


@pytest.mark.parametrize("name", LAW_NAMES)
def test_every_law_matches_library(capsys, name):
    law = make_law(name)
    d = reaching_json(capsys, name, "--s0", 3, "--to", 0.5)
    assert d["law"] == name
    assert d["params"] == law.as_dict()
    assert list(d["params"]) == list(LAWS[name].parameter_names())
    assert d["reaching_time"] == law.reaching_time(3.0)
    assert d["bound"] == law.reaching_time_bound(3.0)
    assert d["time_to"] == law.time_to(3.0, 0.5)
    assert 0 < d["time_to"] < d["reaching_time"]


def test_text_output(capsys):
    code, out, err = run(capsys, "reaching", "quick-power", "--s0", 10, "-p", "k1=2", "--to", 1)
    assert (code, err) == (0, "")
    lines = out.splitlines()
    assert lines[0].startswith("law            quick-power")
    assert lines[1] == "parameters     k1=2, k2=1.2, beta=0.9"
    assert lines[2] == "s0             10"
    assert lines[3] == f"reaching time  {qp_time(10, k1=2.0):.12g} s"
    assert lines[4].startswith(f"bound          {qp_time(10, k1=2.0):.12g} s")
    assert lines[5] == f"time to 1      {qp_time(10, 1.0, k1=2.0):.12g} s"
    assert "time to" not in run(capsys, "reaching", "constant", "--s0", 3)[1]


def test_help_lists_every_law(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["reaching", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert list(LAWS) == LAW_NAMES
    for name in LAW_NAMES:
        assert f"  {name}: " in out


# --- agvsmc reaching: errors ---------------------------------------------------------

BAD_LAW = (
    "unknown reaching law 'foo'; choose from "
    "constant, exponential, power, quick-power, double-power, improved"
)
QP1 = "quick-power --s0 1 "
REACHING_ERRORS = [
    ("foo --s0 1", BAD_LAW),
    (QP1 + "-p x=1", "quick-power: unknown parameter 'x'; its parameters are k1, k2, beta"),
    ("improved --s0 1 -p alpha=0.9", "improved: alpha must be in (1, 100], got 0.9"),
    (QP1 + "-p beta=1.5", "quick-power: beta must be in (0, 1), got 1.5"),
    (QP1 + "-p k1=-1", "quick-power: k1 must be in [1e-100, 1e+300], got -1"),
    ("improved --s0 10 -p k1=1e-308", "improved: k1 must be in [1e-100, 1e+300], got 1e-308"),
    (QP1 + "-p k1=nan", "quick-power: k1 must be finite, got nan"),
    (QP1 + "-p k1=abc", "argument -p/--param: k1: expected a number, got 'abc'"),
    (QP1 + "-p k1", "argument -p/--param: expected NAME=VALUE, got 'k1'"),
    ("quick-power --s0 inf", "s0 must be finite, got inf"),
    ("quick-power --s0 abc", "argument --s0: expected a number, got 'abc'"),
    ("quick-power --s0 10 --to 20", "level must be in [0, |s0|] = [0, 10], got 20"),
    ("quick-power", "the following arguments are required: --s0"),
    (QP1 + "-p k1=2 -p k1=3", "parameter 'k1' given twice"),
]


@pytest.mark.parametrize("argv, message", REACHING_ERRORS)
@pytest.mark.parametrize("as_json", [False, True])
def test_reaching_errors(capsys, argv, message, as_json):
    code, out, err = run(capsys, "reaching", *argv.split(), *(["--json"] if as_json else []))
    assert code == 2
    assert out == ""
    assert err == f"agvsmc: error: {message}\n"


def test_subprocess_bad_law_exit_code(tmp_path):
    exe = shutil.which("agvsmc", path=os.path.dirname(sys.executable))
    cmd = [exe] if exe else [sys.executable, "-m", "agvsmc.cli"]
    proc = subprocess.run(
        [*cmd, "reaching", "foo", "--s0", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr == f"agvsmc: error: {BAD_LAW}\n"


# --- agvsmc reproduce ----------------------------------------------------------------


def reproduce(capsys, out, *argv):
    code, stdout, err = run(capsys, "reproduce", "--out", out, *argv)
    assert (code, err) == (0, "")
    assert sorted(os.listdir(out)) == sorted(FILES)
    assert sorted(Path(line).name for line in stdout.splitlines()) == sorted(FILES)
    return json.loads((out / "metrics.json").read_text()), (out / "report.md").read_text()


def check_report(report, fig4):
    assert "![Fig 4](fig4_reaching.png)" in report
    lines = report.splitlines()
    assert (
        f"| law | exact reaching time [s] | time to \\|s\\| = {fig4['level']:g} [s] | "
        "bound [s] |" in lines
    )
    for name, v in fig4["laws"].items():
        row = (
            f"| {name} | {v['reaching_time']:.6g} | {v['time_to_level']:.6g} | "
            f"{v['bound']:.6g} ({v['bound_formula']}) |"
        )
        assert row in lines
    assert f"Options: s0 = {fig4['s0']:g}, band = {fig4['band']:g}." in lines


@pytest.mark.parametrize(
    "argv, s0", [(["--only", "fig4"], 10.0), (["--only", "fig4", "--set", "fig4.s0=5"], 5.0)]
)
def test_reproduce(capsys, tmp_path, argv, s0):
    out = tmp_path / "a" / "b"  # parents are created
    metrics, report = reproduce(capsys, out, *argv)
    assert list(metrics) == ["fig4"]
    fig4 = metrics["fig4"]
    assert (fig4["s0"], fig4["band"]) == (s0, 0.01)
    assert fig4["level"] == pytest.approx(s0 / 100, rel=1e-15)
    assert list(fig4["laws"]) == ["quick-power", "double-power", "improved"]
    for name, v in fig4["laws"].items():
        law = make_law(name)
        assert v["params"] == law.as_dict()
        assert v["reaching_time"] == law.reaching_time(s0)
        assert v["bound"] == law.reaching_time_bound(s0)
        assert 0 < v["time_to_level"] < v["reaching_time"]
    qp = fig4["laws"]["quick-power"]
    assert qp["reaching_time"] == pytest.approx(qp_time(s0), rel=1e-12)
    assert qp["time_to_level"] == pytest.approx(qp_time(s0, s0 / 100), rel=1e-12)
    assert fig4["laws"]["double-power"]["bound"] == pytest.approx(
        1 / (1.5 * 0.02) + 1 / (1.2 * 0.1), rel=1e-12
    )
    check_report(report, fig4)
    assert f"s(0) = {s0:g}" in report
    assert f"| quick-power | {qp_time(s0):.6g} |" in report
    assert (out / "fig4_reaching.png").read_bytes().startswith(PNG_SIGNATURE)


REPRODUCE_ERRORS = [
    (
        ["--only", "nope"],
        "unknown experiment 'nope'; choose from fig4, fig5, fig6, sampling, robustness, sensing, compare, arrival, margins",
    ),
    (["--only", ","], "only: no experiment selected"),
    (["--only", "fig4,,fig5"], "--only: expected distinct NAME,..., got 'fig4,,fig5'"),
    (["--only", "fig4,fig4"], "--only: expected distinct NAME,..., got 'fig4,fig4'"),
    (["--set", "fig4.nope=1"], "fig4: unknown option 'nope'; its options are s0, band"),
    (["--set", "fig4.s0=-1"], "fig4: s0 must be in (0, 1e+12], got -1"),
    (["--set", "fig4.s0=0"], "fig4: s0 must be in (0, 1e+12], got 0"),
    (["--set", "fig4.band=1"], "fig4: band must be in (0, 1), got 1"),
    (["--set", "fig4.s0=nan"], "fig4: s0 must be finite, got nan"),
    (["--set", "fig4s0=1"], "--set expects EXPERIMENT.OPTION=VALUE, got 'fig4s0'"),
    (
        ["--set", "fig9.s0=1"],
        "unknown experiment 'fig9'; choose from fig4, fig5, fig6, sampling, robustness, sensing, compare, arrival, margins",
    ),
    (["--only", "fig4", "--set", "fig5.rate=1"], "options given for 'fig5', which is not selected"),
    (["--only", "fig5", "--set", "fig5.rate=1"], "fig5: rate must be in [10, 100000], got 1"),
    (["--set", "fig4.s0=1", "--set", "fig4.s0=2"], "--set fig4.s0 given twice"),
]


@pytest.mark.parametrize("argv, message", REPRODUCE_ERRORS)
@pytest.mark.parametrize("existing", [False, True])
def test_reproduce_errors_write_nothing(capsys, tmp_path, argv, message, existing):
    out = tmp_path / "out"
    if existing:
        out.mkdir()
        (out / "keep.txt").write_text("x")
    code, stdout, err = run(capsys, "reproduce", "--out", out, *argv)
    assert (code, stdout) == (2, "")
    assert err == f"agvsmc: error: {message}\n"
    if existing:
        assert os.listdir(out) == ["keep.txt"]
    else:
        assert not out.exists() or not any(out.iterdir())


def test_reproduce_out_is_a_file(capsys, tmp_path):
    target = tmp_path / "file"
    target.write_text("x")
    code, stdout, err = run(capsys, "reproduce", "--out", target)
    assert (code, stdout) == (2, "")
    assert err == f"agvsmc: error: cannot write output: {target} exists and is not a directory\n"
    assert os.listdir(tmp_path) == ["file"] and target.read_text() == "x"


def test_reproduce_files_are_readable_by_others(capsys, tmp_path):
    old = os.umask(0o022)
    try:
        assert run(capsys, "reproduce", "--only", "fig4", "--out", tmp_path / "o")[0] == 0
    finally:
        os.umask(old)
    assert {oct(p.stat().st_mode & 0o777) for p in (tmp_path / "o").iterdir()} == {"0o644"}


def test_reaching_time_overflow_is_an_error_not_infinity(capsys):
    code, out, err = run(capsys, "reaching", "constant", "--s0", "1e308", "-p", "k=1e-10", "--json")
    assert (code, out) == (2, "")
    assert err == "agvsmc: error: constant: the time from |s| = 1e+308 to 0 overflows float64\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["reaching", "improved", "--s0", "1_0"], "argument --s0: expected a number, got '1_0'"),
        (
            ["reaching", "improved", "--s0", "1", "-p", "k1=0x10"],
            "argument -p/--param: k1: expected a number, got '0x10'",
        ),
        (["reproduce", "--out", ""], "argument --out: must not be empty"),
    ],
)
def test_strict_numbers_and_paths(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert (code, out, err) == (2, "", f"agvsmc: error: {message}\n")


@pytest.mark.parametrize(
    "s0, exact_claim_2",
    [
        (10.0, "the second holds in direction only: the improved law is the fastest, but by 9.0 %"),
        (1e12, "the second holds (the improved law is 32.2 % faster than the better of the two)"),
    ],
)
def test_report_verdicts_follow_the_numbers(capsys, tmp_path, s0, exact_claim_2):
    assert (
        run(capsys, "reproduce", "--only", "fig4", "--out", tmp_path, "--set", f"fig4.s0={s0}")[0]
        == 0
    )
    m = json.loads((tmp_path / "metrics.json").read_text())["fig4"]["laws"]
    best_other = min(m["quick-power"]["reaching_time"], m["double-power"]["reaching_time"])
    gain = (best_other - m["improved"]["reaching_time"]) / best_other
    assert f"{100 * gain:.1f} %" in exact_claim_2
    assert exact_claim_2 in (tmp_path / "report.md").read_text()


def test_values_that_start_with_a_minus_are_values(capsys, tmp_path):
    d = reaching_json(capsys, "improved", "--s0", "-1e3")
    assert d["s0"] == -1000.0
    assert d["reaching_time"] == LAWS["improved"]().reaching_time(-1000.0)
    code, out, err = run(
        capsys,
        "simulate",
        "--trajectory",
        "sine",
        "--x0",
        "-1,0,-.5",
        "--duration",
        "0.1",
        "--out",
        tmp_path,
        "--json",
        "--quiet",
    )
    assert code == 0 and "agvsmc: warning: tracking was lost" in err  # 0.1 s
    assert json.loads(out)["config"]["x0"] == [-1.0, 0.0, -0.5]  # --json wins over --quiet
    code, _, err = run(capsys, "reaching", "improved", "--s0", "-x")
    assert (code, err) == (2, "agvsmc: error: argument --s0: expected one argument\n")


def test_reproduce_refuses_a_directory_where_a_file_goes_before_running(capsys, tmp_path):
    (tmp_path / "fig6_tracking.png").mkdir()
    code, stdout, err = run(capsys, "reproduce", "--only", "fig6", "--out", tmp_path)
    assert (code, stdout) == (2, "")
    assert err == (
        f"agvsmc: error: cannot write output: {tmp_path / 'fig6_tracking.png'} "
        f"exists and is not a regular file\n"
    )
    assert os.listdir(tmp_path) == ["fig6_tracking.png"]
