"""The command line against hostile input and signals: one line, exit 2 (130 on Ctrl-C,
143 on SIGTERM), no traceback, nothing half written."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest

from agvsmc.cli import build_parser, main


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _exe():
    exe = shutil.which("agvsmc", path=os.path.dirname(sys.executable))
    return [exe] if exe else [sys.executable, "-m", "agvsmc.cli"]


@pytest.mark.parametrize(
    "argv,message",
    [
        (["simulate", "--trajectory", "sine", "--dur", "1"], "unrecognized arguments: --dur 1"),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "2", "--noise", "voltage=1,voltage=2"],
            "noise: voltage given twice",
        ),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "2", "--noise", ""],
            "noise: expected NAME=STD with NAME one of voltage, position, heading, speed, "
            "acceleration, yaw_rate, yaw_acceleration; got ''",
        ),
        (
            ["simulate", "--trajectory", "sine", "--rate", "\u0661\u0660\u0660\u0660"],
            "argument --rate: expected a number, got '\u0661\u0660\u0660\u0660'",
        ),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "\u0661\u0660"],
            "argument --runs: expected an integer, got '\u0661\u0660'",
        ),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "2.5"],
            "argument --runs: expected an integer, got '2.5'",
        ),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "2", "--duration", "1e9"],
            "duration * rate_hz must be at most 5e+06 samples, got 1e+12",
        ),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "2", "--x0-spread", "1e308,0"],
            "x0_spread.position must be in [0, 1e+07], got 1e+308",
        ),
        (
            ["montecarlo", "--trajectory", "sine", "--runs", "2", "--disturbance", "sine:1,"],
            "disturbance: expected none, constant:A, sine:A,F or random:A, got 'sine:1,'",
        ),
        (
            ["simulate", "--trajectory", "sine", "--controller", "pid"],
            "unknown controller 'pid'; choose from discrete, discrete-nominal, continuous, "
            "continuous-switching, continuous-boundary, continuous-eso, kanayama, pure-pursuit, "
            "lqr, smc-sign, smc-boundary",
        ),
        (
            ["simulate", "--trajectory", "sine", "--x0", "1e300,0,0"],
            "x0.X must be in [-1e+07, 1e+07] m, got 1e+300",
        ),
        (
            ["reproduce", "--set", "robustness.runs=10.5"],
            "robustness: runs must be an integer, got 10.5",
        ),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(capsys, tmp_path, argv, message):
    out = tmp_path / "o"
    code, stdout, err = run(capsys, *argv, "--out", out)
    assert (code, stdout, err) == (2, "", f"agvsmc: error: {message}\n")
    assert not out.exists()


def test_montecarlo_takes_every_option_simulate_takes(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "montecarlo",
        "--x",
        "t",
        "--y",
        "sin(t)",
        "--runs",
        "2",
        "--duration",
        "0.5",
        "--vehicle",
        "M=22",
        "--gain",
        "c0=4",
        "-p",
        "k1=2",
        "--controller",
        "continuous",
        "--out",
        tmp_path / "m",
        "--json",
    )
    assert code == 0
    config = json.loads(out)["config"]
    options = config["controller"]["options"]
    assert config["vehicle"]["M"] == 22.0 and options["gains"]["c0"] == 4.0
    assert options["law"]["params"]["k1"] == 2.0 and config["controller"]["name"] == "continuous"
    assert config["reference"] == {"name": "custom", "x": "t", "y": "sin(t)"}


def test_help_texts_keep_names_and_descriptions_apart():
    for command in ("reaching", "simulate", "montecarlo", "reproduce"):
        text = build_parser().commands[command].format_help()
        for line in text.splitlines():
            # an option of an epilog table: "  name  description", never "namedescription"
            assert not re.search(
                r"\b(duration|rate|runs|uncertainty|load|seed|s0|band)"
                r"(run|contro|vehic|relat|const|rando|initi|band)",
                line,
            ), line
        assert "durationrun" not in text


def test_json_to_a_full_disk_is_an_error_and_writes_nothing(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    out = tmp_path / "o"
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [
                *_exe(),
                "simulate",
                "--trajectory",
                "line",
                "--duration",
                "0.1",
                "--out",
                str(out),
                "--json",
            ],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            env={**os.environ, "MPLBACKEND": "Agg"},
        )
    assert proc.returncode == 2
    assert proc.stderr == (
        "agvsmc: error: cannot write to standard output: No space left on device\n"
    )
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("extra", [[], ["--json"]])
def test_a_closed_stdout_runs_and_writes_the_files(tmp_path, extra):
    # `agvsmc simulate ... >&-`: file descriptor 1 closed (not /dev/null), so that Python's
    # sys.stdout is None (was: AttributeError 'NoneType' object has no attribute 'write')
    out = tmp_path / "o"
    argv = [
        *_exe(),
        "simulate",
        "--trajectory",
        "line",
        "--duration",
        "0.1",
        "--out",
        str(out),
        *extra,
    ]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        argv,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
        env=env,
        preexec_fn=lambda: os.close(1),
        check=False,
    )
    assert proc.returncode == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "summary.json",
        "timeseries.csv",
        "tracking.png",
    ]
    again = subprocess.run(
        [*argv[: -1 - len(extra)], str(tmp_path / "p"), *extra],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=False,
    )
    assert again.returncode == 0 and again.stdout
    assert proc.stderr == again.stderr  # the warnings, on stderr as always
    assert (out / "summary.json").read_text() == (tmp_path / "p" / "summary.json").read_text()
    assert (out / "timeseries.csv").read_bytes() == (tmp_path / "p" / "timeseries.csv").read_bytes()


def test_a_closed_stdout_and_stderr_still_give_the_exit_code(tmp_path):
    proc = subprocess.run(
        [
            *_exe(),
            "simulate",
            "--trajectory",
            "line",
            "--duration",
            "-1",
            "--out",
            str(tmp_path / "o"),
        ],
        timeout=120,
        env={**os.environ, "MPLBACKEND": "Agg"},
        preexec_fn=lambda: (os.close(1), os.close(2)),
        check=False,
    )
    assert proc.returncode == 2
    assert not (tmp_path / "o").exists()


def _interrupt(argv, sig, tmp_path, wait):
    """Start ``agvsmc argv``, send ``sig`` after ``wait`` s; (code, stderr, seconds to end)."""
    proc = subprocess.Popen(
        [*_exe(), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
        cwd=tmp_path,
    )
    try:
        time.sleep(wait)
        assert proc.poll() is None, "the run ended before the signal"
        sent = time.perf_counter()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        return proc.returncode, err, time.perf_counter() - sent
    finally:
        if proc.poll() is None:  # never leave a runaway job behind
            proc.kill()
            proc.communicate()


@pytest.mark.parametrize(
    "sig,code,line",
    [(signal.SIGINT, 130, "agvsmc: interrupted"), (signal.SIGTERM, 143, "agvsmc: terminated")],
)
def test_a_signal_during_the_compiled_batch_ends_it_at_once(tmp_path, sig, code, line):
    from agvsmc import make_trajectory, run_montecarlo

    run_montecarlo(make_trajectory("sine"), runs=1, duration=0.01)  # the cache is warm
    out = tmp_path / "mc"
    got, err, seconds = _interrupt(
        [
            "montecarlo",
            "--trajectory",
            "sine",
            "--runs",
            "100000",
            "--duration",
            "20",
            "--out",
            str(out),
        ],
        sig,
        tmp_path,
        4.0,
    )
    assert (got, err) == (code, f"{line}\n")
    assert seconds < 15.0  # the whole job would take minutes
    assert not out.exists()


def test_ctrl_c_during_a_single_run(tmp_path):
    out = tmp_path / "s"
    got, err, _ = _interrupt(
        [
            "simulate",
            "--trajectory",
            "sine",
            "--duration",
            "1000",
            "--rate",
            "1000",
            "--out",
            str(out),
        ],
        signal.SIGINT,
        tmp_path,
        3.0,
    )
    assert (got, err) == (130, "agvsmc: interrupted\n")
    assert not out.exists()


def test_python_dash_m_runs_the_command_line():
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "agvsmc", "simulate", "--rate", "5"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert (done.returncode, done.stdout, done.stderr) == (
        2,
        "",
        "agvsmc: error: --out is required (or out in the [output] table of --config)\n",
    )


def test_version_is_the_installed_distributions():
    import subprocess
    import sys
    from importlib.metadata import version

    done = subprocess.run(
        [sys.executable, "-m", "agvsmc", "--version"], capture_output=True, text=True, timeout=60
    )
    assert (done.returncode, done.stdout, done.stderr) == (0, f"agvsmc {version('agvsmc')}\n", "")
    assert version("agvsmc") == "0.4.0"  # (pyproject.toml; CHANGELOG.md says the same)
