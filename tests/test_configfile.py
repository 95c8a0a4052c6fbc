"""Configuration files (docs/config.md): TOML and summary.json in RunConfig's schema, the
command line overriding them, exact reruns, and errors that name the file, key and line."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from agvsmc.cli import main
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


def _cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _summary(directory):
    return json.loads((directory / "summary.json").read_text())


def test_a_toml_file_is_the_same_run_as_its_options(capsys, tmp_path):
    (tmp_path / "run.toml").write_text(RUN_TOML)
    assert _cli(capsys, "simulate", "--config", tmp_path / "run.toml", "--out",
                tmp_path / "a", "--quiet")[0] == 0
    assert _cli(capsys, "simulate", "--trajectory", "l-turn", "--v-max", "0.8", "--rate", "100",
                "--duration", "30", "--x0", "0,0.05,0", "--vehicle", "M=22",
                "--disturbance", "constant:0.02", "--out", tmp_path / "b", "--quiet")[0] == 0
    assert _summary(tmp_path / "a") == _summary(tmp_path / "b")


def test_summary_json_reruns_a_run_exactly_and_options_override_it(capsys, tmp_path):
    (tmp_path / "run.toml").write_text(RUN_TOML)
    _cli(capsys, "simulate", "--config", tmp_path / "run.toml", "--out", tmp_path / "a")
    first = _summary(tmp_path / "a")
    assert _cli(capsys, "simulate", "--config", tmp_path / "a" / "summary.json", "--out",
                tmp_path / "b", "--quiet") == (0, "", "")
    again = _summary(tmp_path / "b")
    assert again == first  # every metric, and the configuration
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "a" / "timeseries.csv"),
                                  pd.read_csv(tmp_path / "b" / "timeseries.csv"))
    _cli(capsys, "simulate", "--config", tmp_path / "a" / "summary.json", "--rate", "1000",
         "--vehicle", "m=1.5", "--out", tmp_path / "c", "--quiet")
    changed = _summary(tmp_path / "c")["config"]
    assert changed["rate_hz"] == 1000.0
    assert (changed["vehicle"]["M"], changed["vehicle"]["m"]) == (22.0, 1.5)  # merged
    assert changed["reference"] == first["config"]["reference"]


def test_a_monte_carlo_reruns_from_its_summary(capsys, tmp_path):
    argv = ["--trajectory", "sine", "--runs", "6", "--uncertainty", "0.2", "--disturbance",
            "random:0.1", "--noise", "voltage=0.05", "--seed", "3", "--duration", "2"]
    assert _cli(capsys, "montecarlo", *argv, "--out", tmp_path / "a", "--quiet")[0] == 0
    code, _, _ = _cli(capsys, "montecarlo", "--config", tmp_path / "a" / "summary.json",
                      "--out", tmp_path / "b", "--quiet")
    assert code == 0 and _summary(tmp_path / "a") == _summary(tmp_path / "b")
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "a" / "runs.parquet"),
                                  pd.read_parquet(tmp_path / "b" / "runs.parquet"))
    # --distribution alone keeps the file's 20 %
    _cli(capsys, "montecarlo", "--config", tmp_path / "a" / "summary.json", "--distribution",
         "normal", "--out", tmp_path / "c", "--quiet")
    unc = _summary(tmp_path / "c")["config"]["uncertainty"]
    assert unc["distribution"] == "normal" and set(unc["rel"].values()) == {0.2}
    code, out, err = _cli(capsys, "simulate", "--config", tmp_path / "a" / "summary.json",
                          "--out", tmp_path / "d")
    assert (code, err) == (2, f"agvsmc: error: {tmp_path / 'a' / 'summary.json'}: a Monte "
                              f"Carlo configuration (runs = 6); run it with agvsmc montecarlo\n")


@pytest.mark.parametrize("text,message", [
    ("rate_hz = 5\n", "line 1: rate_hz must be in [10, 100000], got 5"),
    ("duration = 3\nfoo = 5\n", "line 2: configuration: unknown key 'foo'"),
    ("rate_hz = \n", "invalid TOML: Invalid value (at line 1, column 11)"),
    ("[vehicle]\nM = \"heavy\"\n", "line 2: vehicle: M must be a real number, got 'heavy'"),
    ("[reference]\nname = \"l-turn\"\nspeed = 2\n",
     "line 3: configuration: reference: unknown key 'speed' of a waypoint route"),
])
def test_bad_files_name_the_key_and_the_line(tmp_path, text, message):
    f = tmp_path / "run.toml"
    f.write_text(text)
    with pytest.raises(ConfigFileError) as exc:
        load_config(f)
    assert str(exc.value) == f"{f}: {message}"


def test_cli_config_errors(capsys, tmp_path):
    code, out, err = _cli(capsys, "simulate", "--config", tmp_path / "none.toml", "--out",
                          tmp_path / "o")
    assert (code, out) == (2, "") and err.startswith(
        f"agvsmc: error: {tmp_path / 'none.toml'}: cannot read (")
    code, _, err = _cli(capsys, "simulate", "--out", tmp_path / "o")
    assert (code, err) == (2, "agvsmc: error: one of --trajectory, --x, --waypoints or "
                              "--config is required\n")
    code, _, err = _cli(capsys, "montecarlo", "--trajectory", "sine", "--out", tmp_path / "o")
    assert (code, err) == (2, "agvsmc: error: --runs is required (or a --config that sets "
                              "runs)\n")
    (tmp_path / "run.toml").write_text(RUN_TOML)
    code, _, err = _cli(capsys, "simulate", "--config", tmp_path / "run.toml", "--v-max", "2",
                        "--out", tmp_path / "o")
    assert (code, err) == (2, "agvsmc: error: --v-max: give the reference too (--trajectory, "
                              "--x or --waypoints)\n")
    assert not (tmp_path / "o").exists()


def test_the_output_options_can_come_from_the_file_too(capsys, tmp_path):
    out = tmp_path / "from-file"
    (tmp_path / "run.toml").write_text(RUN_TOML.replace("duration = 30.0", "duration = 2.0")
                                       + f"\n[output]\nout = {str(out)!r}\njson = true\n")
    code, stdout, _ = _cli(capsys, "simulate", "--config", tmp_path / "run.toml")
    assert code == 0 and json.loads(stdout) == _summary(out)
    code, stdout, _ = _cli(capsys, "simulate", "--config", tmp_path / "run.toml", "--out",
                           tmp_path / "cli", "--quiet")
    assert code == 0 and (tmp_path / "cli" / "summary.json").exists()
    assert json.loads(stdout) == _summary(tmp_path / "cli")  # json from the file wins
    (tmp_path / "bad.toml").write_text("[output]\nout = \"x\"\ncolour = true\n")
    code, _, err = _cli(capsys, "simulate", "--config", tmp_path / "bad.toml")
    assert (code, err) == (2, f"agvsmc: error: {tmp_path / 'bad.toml'}: line 3: output: "
                              f"unknown key 'colour'; choose from out, json, quiet, strict\n")
    (tmp_path / "bad.toml").write_text("[output]\nstrict = 1\n")
    code, _, err = _cli(capsys, "simulate", "--config", tmp_path / "bad.toml")
    assert (code, err) == (2, f"agvsmc: error: {tmp_path / 'bad.toml'}: line 2: output: "
                              f"strict must be true or false, got 1\n")
    code, _, err = _cli(capsys, "simulate", "--trajectory", "sine")
    assert (code, err) == (2, "agvsmc: error: --out is required (or out in the [output] table "
                              "of --config)\n")
