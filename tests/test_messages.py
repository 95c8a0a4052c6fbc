"""Error messages echo what the user gave cut short and with its control characters
escaped (issue 21): one helper (:func:`agvsmc.validation.echo`), used for file names,
axis values and expressions, and the command line's printer as a last guard."""

from __future__ import annotations

from pathlib import Path

import pytest

from agvsmc.errors import ParameterError
from agvsmc.validation import echo

ESC = "\x1b"


@pytest.mark.parametrize(
    "value,kwargs,shown",
    [
        ("abc", {}, "'abc'"),
        ("abc", {"quote": False}, "abc"),
        (Path("/a/b c"), {"quote": False}, "/a/b c"),  # a path object as its text
        ("a" * 100, {}, "'" + "a" * 80 + "'... (100 characters)"),
        ("a" * 100, {"quote": False}, "a" * 100),  # a file name: whole, to PATH_ECHO_LIMIT
        ("a" * 5000, {"quote": False}, "a" * 4096 + "... (5000 characters)"),
        ("a" * 30, {"limit": 30}, "'" + "a" * 30 + "'"),
        (f"r{ESC}[31m.csv\nx", {"quote": False}, "r\\x1b[31m.csv\\nx"),
        ("\u202eevil\t", {"quote": False}, "\\u202eevil\\t"),
        ("é ok", {"quote": False}, "é ok"),
        ([1] * 1000, {}, "[" + "1, " * 26 + "1... (3000 characters)"),
        (10**400, {}, "1" + "0" * 79 + "... (401 characters)"),
    ],
)
def test_echo_cuts_and_escapes(value, kwargs, shown):
    assert echo(value, **kwargs) == shown


def test_control_characters_in_file_names_are_escaped(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bad = f"r{ESC}[31m.csv"
    (tmp_path / bad).write_text("x,y\n0,0\n1,zz\n")
    for argv, line in [
        (["--waypoints", bad], "r\\x1b[31m.csv: line 3, column y: not a number: 'zz'"),
        (
            ["--waypoints", f"nope{ESC}[2J.csv"],
            "nope\\x1b[2J.csv: cannot read (No such file or directory)",
        ),
        (["--config", "c\nx.toml"], "c\\nx.toml: cannot read (No such file or directory)"),
        (["--config", f"{tmp_path}"], f"'{tmp_path}': not a regular file"),
    ]:
        code, out, err = cli("simulate", *argv, "--out", tmp_path / "o")
        assert (code, out, err) == (2, "", f"agvsmc: error: {line}\n")
    code, out, err = cli("sweep", f"s{ESC}[1m.toml", "--out", tmp_path / "o")
    assert (code, out, err) == (
        2,
        "",
        ("agvsmc: error: s\\x1b[1m.toml: cannot read (No such file or directory)\n"),
    )
    assert not (tmp_path / "o").exists()


def test_a_huge_axis_value_gives_a_short_error_line(tmp_path, cli):
    # a 1 MB axis value was echoed whole, twice: a 2 MB error line
    path = tmp_path / "big.toml"
    path.write_text(
        '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 2\n[sweep.grid]\n'
        '"rate_hz" = ["' + "x" * 10**6 + '"]\n'
    )
    code, out, err = cli("sweep", path, "--out", tmp_path / "o")
    value = "'" + "x" * 80 + "'... (1000000 characters)"
    assert (code, out, err) == (
        2,
        "",
        (
            f"agvsmc: error: {path}: sweep: cell 0 (rate_hz = "
            f"{value}): rate_hz must be a real number, got "
            f"{value}\n"
        ),
    )
    path.write_text(
        '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 2\n[sweep.grid]\n'
        '"rate_hz" = [[' + "1," * 10**5 + "]]\n"
    )
    code, out, err = cli("sweep", path, "--out", tmp_path / "o")
    assert code == 2 and len(err) < 400
    assert err.startswith(f"agvsmc: error: {path}: sweep: cell 0 (rate_hz = [1,1,1,")
    assert "... (200001 characters)): rate_hz must be a real number, got [1, 1, " in err


def test_an_expression_is_echoed_cut_short(cli, tmp_path):
    code, out, err = cli("simulate", "--x", "t+" + "q" * 50, "--y", "t", "--out", tmp_path / "o")
    assert (code, out) == (2, "")
    assert err == (
        "agvsmc: error: --x: name '" + "q" * 30 + "'... (50 characters) at column "
        "3 is not allowed (use numbers, t, pi, e, + - * / ** and "
        + ", ".join(__import__("agvsmc.paths.expressions", fromlist=["x"]).FUNCTIONS)
        + ")\n"
    )


def test_the_command_line_escapes_and_caps_every_error_line(cli, monkeypatch, tmp_path):
    # the last guard, whatever a message holds
    from agvsmc import cli as module

    def hostile(args):
        raise ParameterError(f"x{ESC}[2J\ry\n" + "z" * 5000)

    monkeypatch.setattr(module, "_cmd_simulate", hostile)
    code, out, err = cli("simulate", "--trajectory", "sine", "--out", tmp_path / "o")
    assert (code, out) == (2, "")
    # one word of 13 + 5000 characters once escaped: cut to 80, the line kept short
    assert err == "agvsmc: error: x\\x1b[2J\\ry\\n" + "z" * 67 + "... (5013 characters)\n"
