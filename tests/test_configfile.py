"""Configuration files (docs/config.md): TOML and summary.json in RunConfig's schema, the
command line overriding them, exact reruns, and errors that name the file, key and line."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from agvsmc.sim import ConfigFileError, load_config

RUN_TOML = """\
# a route at 100 Hz with a heavier vehicle and a small load
controller = "discrete"
rate_hz = 100.0
duration = 30.0
x0 = [0.0, 0.05, 0.0]

[reference]
name = "l-turn"
v_max = 0.8

[vehicle]
M = 22.0

[disturbance]
kind = "constant"
amplitude = 0.02
"""


def _summary(directory):
    return json.loads((directory / "summary.json").read_text())


def test_a_toml_file_is_the_same_run_as_its_options(cli, tmp_path):
    (tmp_path / "run.toml").write_text(RUN_TOML)
    assert (
        cli("simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "a", "--quiet")[0]
        == 0
    )
    assert (
        cli(
            "simulate",
            "--trajectory",
            "l-turn",
            "--v-max",
            "0.8",
            "--rate",
            "100",
            "--duration",
            "30",
            "--x0",
            "0,0.05,0",
            "--vehicle",
            "M=22",
            "--disturbance",
            "constant:0.02",
            "--out",
            tmp_path / "b",
            "--quiet",
        )[0]
        == 0
    )
    assert _summary(tmp_path / "a") == _summary(tmp_path / "b")


def test_summary_json_reruns_a_run_exactly_and_options_override_it(cli, tmp_path):
    (tmp_path / "run.toml").write_text(RUN_TOML)
    cli("simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "a")
    first = _summary(tmp_path / "a")
    assert cli(
        "simulate", "--config", tmp_path / "a" / "summary.json", "--out", tmp_path / "b", "--quiet"
    ) == (0, "", "")
    again = _summary(tmp_path / "b")
    assert again == first  # every metric, and the configuration
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "a" / "timeseries.csv"),
        pd.read_csv(tmp_path / "b" / "timeseries.csv"),
    )
    cli(
        "simulate",
        "--config",
        tmp_path / "a" / "summary.json",
        "--rate",
        "1000",
        "--vehicle",
        "m=1.5",
        "--out",
        tmp_path / "c",
        "--quiet",
    )
    changed = _summary(tmp_path / "c")["config"]
    assert changed["rate_hz"] == 1000.0
    assert (changed["vehicle"]["M"], changed["vehicle"]["m"]) == (22.0, 1.5)  # merged
    assert changed["reference"] == first["config"]["reference"]


def test_a_monte_carlo_reruns_from_its_summary(cli, tmp_path):
    argv = [
        "--trajectory",
        "sine",
        "--runs",
        "6",
        "--uncertainty",
        "0.2",
        "--disturbance",
        "random:0.1",
        "--noise",
        "voltage=0.05",
        "--seed",
        "3",
        "--duration",
        "2",
    ]
    assert cli("montecarlo", *argv, "--out", tmp_path / "a", "--quiet")[0] == 0
    code, _, _ = cli(
        "montecarlo",
        "--config",
        tmp_path / "a" / "summary.json",
        "--out",
        tmp_path / "b",
        "--quiet",
    )
    assert code == 0 and _summary(tmp_path / "a") == _summary(tmp_path / "b")
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "a" / "runs.parquet"),
        pd.read_parquet(tmp_path / "b" / "runs.parquet"),
    )
    # --distribution alone keeps the file's 20 %
    cli(
        "montecarlo",
        "--config",
        tmp_path / "a" / "summary.json",
        "--distribution",
        "normal",
        "--out",
        tmp_path / "c",
        "--quiet",
    )
    unc = _summary(tmp_path / "c")["config"]["uncertainty"]
    assert unc["distribution"] == "normal" and set(unc["rel"].values()) == {0.2}
    code, out, err = cli(
        "simulate", "--config", tmp_path / "a" / "summary.json", "--out", tmp_path / "d"
    )
    assert (code, err) == (
        2,
        f"agvsmc: error: {tmp_path / 'a' / 'summary.json'}: a Monte "
        f"Carlo configuration (runs = 6); run it as a Monte Carlo (montecarlo, agvsmc "
        f"montecarlo)\n",
    )


SINE = '\n[reference]\nname = "sine"\n'


@pytest.mark.parametrize(
    "text,message",
    [
        ("rate_hz = 5\n" + SINE, "line 1: rate_hz must be in [10, 100000], got 5"),
        ("duration = 3\nfoo = 5\n" + SINE, "line 2: configuration: unknown key 'foo'"),
        ("rate_hz = \n", "invalid TOML: Invalid value (at line 1, column 11)"),
        (
            '[vehicle]\nM = "heavy"\n' + SINE,
            "line 2: vehicle: M must be a real number, got 'heavy'",
        ),
        (
            "[vehicle]\nM = 22\n[plant]\nM = -5\n" + SINE,
            "line 4: plant: M must be in [0.001, 1e+06], got -5",
        ),
        (
            '[reference]\nname = "l-turn"\nspeed = 2\n',
            "line 3: configuration: reference: unknown key 'speed'; choose from a_max, alpha_max, "
            "corner_tolerance, j_max, name, omega_max, v_max",
        ),
        (
            '[law]\nname = "improved"\nprams = {k1 = 2}\n' + SINE,
            "line 3: configuration: law: unknown key 'prams'; choose from name, params",
        ),
        (
            '[reference]\nwaypoints = [["0", "0"], ["1_0", "0"]]\n',
            "line 2: configuration: reference: waypoints must be a list of [x, y] pairs of numbers",
        ),
        ("[reference]\ncsv = 5\n", "line 2: configuration: reference: csv must be a string, got 5"),
        (
            "seed = 1\n",
            "configuration: reference: missing (a table, or --trajectory, --x or "
            "--waypoints on the command line)",
        ),
        ("seed = " + "9" * 5000 + "\n", None),
        ("a = " + "[" * 600 + "]" * 600 + "\n", None),
    ],
)
def test_bad_files_name_the_key_and_the_line(tmp_path, text, message):
    f = tmp_path / "run.toml"
    f.write_text(text)
    if message is None:  # refused in one line, whatever the parser's words
        with pytest.raises(ConfigFileError) as exc:
            load_config(f)
        assert str(exc.value).startswith(f"{f}: ") and "\n" not in str(exc.value)
        return
    with pytest.raises(ConfigFileError) as exc:
        load_config(f)
    assert str(exc.value) == f"{f}: {message}"


def test_cli_config_errors(cli, tmp_path):
    code, out, err = cli("simulate", "--config", tmp_path / "none.toml", "--out", tmp_path / "o")
    assert (code, out) == (2, "") and err.startswith(
        f"agvsmc: error: {tmp_path / 'none.toml'}: cannot read ("
    )
    code, _, err = cli("simulate", "--out", tmp_path / "o")
    assert (code, err) == (
        2,
        "agvsmc: error: one of --trajectory, --x, --waypoints or --config is required\n",
    )
    code, _, err = cli("montecarlo", "--trajectory", "sine", "--out", tmp_path / "o")
    assert (code, err) == (2, "agvsmc: error: --runs is required (or a --config that sets runs)\n")
    (tmp_path / "run.toml").write_text(RUN_TOML)
    code, _, err = cli(
        "simulate", "--config", tmp_path / "run.toml", "--v-max", "2", "--out", tmp_path / "o"
    )
    assert (code, err) == (
        2,
        "agvsmc: error: --v-max: give the reference too (--trajectory, --x or --waypoints)\n",
    )
    assert not (tmp_path / "o").exists()


def test_the_output_options_can_come_from_the_file_too(cli, tmp_path):
    out = tmp_path / "from-file"
    (tmp_path / "run.toml").write_text(
        RUN_TOML.replace("duration = 30.0", "duration = 2.0")
        + f"\n[output]\nout = {str(out)!r}\njson = true\n"
    )
    code, stdout, _ = cli("simulate", "--config", tmp_path / "run.toml")
    assert code == 0 and json.loads(stdout) == _summary(out)
    code, stdout, _ = cli(
        "simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "cli", "--quiet"
    )
    assert (code, stdout) == (0, "")  # the command line's --quiet beats the file's json
    assert (tmp_path / "cli" / "summary.json").exists()
    code, stdout, _ = cli(
        "simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "cli2", "--no-json"
    )
    assert code == 0 and stdout.splitlines()[1].startswith("late error")
    (tmp_path / "bad.toml").write_text('[output]\nout = "x"\ncolour = true\n')
    code, _, err = cli("simulate", "--config", tmp_path / "bad.toml")
    assert (code, err) == (
        2,
        f"agvsmc: error: {tmp_path / 'bad.toml'}: line 3: output: "
        f"unknown key 'colour'; choose from out, json, quiet, strict\n",
    )
    (tmp_path / "bad.toml").write_text("[output]\nstrict = 1\n")
    code, _, err = cli("simulate", "--config", tmp_path / "bad.toml")
    assert (code, err) == (
        2,
        f"agvsmc: error: {tmp_path / 'bad.toml'}: line 2: output: "
        f"strict must be true or false, got 1\n",
    )
    code, _, err = cli("simulate", "--trajectory", "sine")
    assert (code, err) == (
        2,
        "agvsmc: error: --out is required (or out in the [output] table of --config)\n",
    )


def test_not_a_regular_file_and_no_name(tmp_path):
    import os

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigFileError) as exc:
        load_config(fifo)
    assert str(exc.value) == f"{str(fifo)!r}: not a regular file"
    with pytest.raises(ConfigFileError) as exc:
        load_config("")
    assert str(exc.value) == "--config: the file name is empty"


def test_the_command_line_completes_a_file_without_a_reference(cli, tmp_path):
    (tmp_path / "run.toml").write_text("rate_hz = 100.0\nduration = 1.0\n")
    code, _, _ = cli(
        "simulate",
        "--config",
        tmp_path / "run.toml",
        "--trajectory",
        "sine",
        "--out",
        tmp_path / "o",
        "--quiet",
    )
    config = _summary(tmp_path / "o")["config"]
    assert code == 0 and config["reference"]["name"] == "sine" and config["rate_hz"] == 100.0


def test_plant_and_spread_belong_to_their_own_command(cli, tmp_path):
    (tmp_path / "a.toml").write_text("[plant]\nM = 40.0\n" + SINE)
    code, _, err = cli(
        "montecarlo", "--config", tmp_path / "a.toml", "--runs", "2", "--out", tmp_path / "o"
    )
    assert (code, err) == (
        2,
        f"agvsmc: error: {tmp_path / 'a.toml'}: plant: a Monte Carlo "
        f"draws its true vehicles from vehicle and uncertainty; remove plant's vehicle "
        f"parameters (the drive's effects may stay)\n",
    )
    (tmp_path / "b.toml").write_text("x0_spread = [1.0, 1.0]\n" + SINE)
    code, _, err = cli("simulate", "--config", tmp_path / "b.toml", "--out", tmp_path / "o")
    assert (code, err) == (
        2,
        f"agvsmc: error: {tmp_path / 'b.toml'}: x0_spread: only a Monte Carlo spreads the start\n",
    )


def test_a_glued_short_option_overrides_and_a_rerun_changes_design_and_plant(cli, tmp_path):
    cli("simulate", "--trajectory", "sine", "--duration", "1", "--out", tmp_path / "a", "--quiet")
    cli(
        "simulate",
        "--config",
        tmp_path / "a" / "summary.json",
        "-pk1=3",
        "--vehicle",
        "M=30",
        "--out",
        tmp_path / "b",
        "--quiet",
    )
    config = _summary(tmp_path / "b")["config"]
    assert config["controller"]["options"]["law"]["params"]["k1"] == 3.0
    assert config["vehicle"]["M"] == 30.0 and config["plant"] is None  # no hidden mismatch


def test_an_error_stays_on_one_line(cli, tmp_path):
    (tmp_path / "n.toml").write_text(
        '[reference]\nname = "evil\\nagvsmc: error: fake"\nwaypoints = [[0, 0], [0, 0]]\n'
    )
    code, _, err = cli("simulate", "--config", tmp_path / "n.toml", "--out", tmp_path / "o")
    assert code == 2 and err.count("\n") == 1 and "evil\\nagvsmc" in err


OVERFLOW = "duration * rate_hz must be at most 5e+06 samples, got inf"


@pytest.mark.parametrize(
    "command,text,extra,message",
    [
        ("simulate", None, ["--trajectory", "sine", "--duration", "1e308"], OVERFLOW),
        (
            "montecarlo",
            None,
            ["--trajectory", "sine", "--runs", "3", "--duration", "1e308"],
            OVERFLOW,
        ),
        ("simulate", "duration = 1e308\n" + SINE, ["--duration", "1"], "F: line 1: " + OVERFLOW),
        (
            "montecarlo",
            "duration = 1e308\nruns = 2\n" + SINE,
            ["--duration", "1"],
            "F: line 1: " + OVERFLOW,
        ),
        (
            "sweep",
            (
                '[base]\nduration = 1e308\nreference = {name = "sine"}\n[sweep]\nruns = 2\n'
                '[sweep.grid]\n"gains.kx" = [1.0, 2.0]\n'
            ),
            [],
            "F: line 2: base: " + OVERFLOW,
        ),
        (
            "sweep",
            (
                '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 2\n[sweep.grid]\n'
                "duration = [1.0, 1e308]\n"
            ),
            [],
            "F: sweep: cell 1 (duration = 1e+308): " + OVERFLOW,
        ),
    ],
)
def test_a_duration_that_overflows_is_one_line(cli, tmp_path, command, text, extra, message):
    """Issue 21, item 14: 1e308 s at 1000 Hz is inf samples (an OverflowError before)."""
    args = list(extra)
    if text is not None:
        (tmp_path / "f.toml").write_text(text)
        args = (
            [tmp_path / "f.toml"] if command == "sweep" else ["--config", tmp_path / "f.toml"]
        ) + args
    code, out, err = cli(command, *args, "--out", tmp_path / "o")
    expect = f"agvsmc: error: {message.replace('F', str(tmp_path / 'f.toml'))}\n"
    assert (code, out, err) == (2, "", expect)
    assert not (tmp_path / "o").exists()
