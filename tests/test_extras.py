"""A light core: numpy, scipy, numba, matplotlib and pandas. Each optional dependency is
blocked here, as if it were not installed, and the commands that need it say which
``pip install`` brings it; the rest works without it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from agvsmc._extras import EXTRAS, MissingExtraError, check, require

OPTIONAL = ("sympy", "pyarrow", "dask", "distributed", "optuna", "control", "gymnasium")

# A finder ahead of every other that refuses the optional modules, then the command.
_BLOCKED = textwrap.dedent("""
    import sys
    BLOCKED = set(sys.argv[1].split(","))

    class Refuse:
        @staticmethod
        def find_spec(name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, Refuse)
    mode = sys.argv[2]
    if mode == "cli":
        from agvsmc.cli import main
        code = main(sys.argv[3:])
        print("LOADED", sorted(m for m in BLOCKED if m in sys.modules), file=sys.stderr)
        sys.exit(code)
    exec(sys.argv[3])
""")


def _without(modules, *argv, mode="cli", cwd=None):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-c", _BLOCKED, ",".join(modules), mode, *argv],
        capture_output=True,
        text=True,
        timeout=240,
        env=env,
        cwd=cwd,
    )
    return proc.returncode, proc.stdout, proc.stderr


def test_a_single_run_and_a_monte_carlo_need_nothing_optional(tmp_path):
    code, out, err = _without(
        OPTIONAL,
        "simulate",
        "--trajectory",
        "figure-eight",
        "--duration",
        "2",
        "--rate",
        "200",
        "--out",
        tmp_path / "s",
    )
    assert code == 0, err
    assert err.splitlines()[-1] == "LOADED []"
    assert {"timeseries.csv", "summary.json", "tracking.png"} <= set(os.listdir(tmp_path / "s"))
    header, first = (tmp_path / "s" / "timeseries.csv").read_text().splitlines()[:2]
    assert header.startswith("t,x,y,theta,") and first.startswith("0.0,0.0,0.0,")
    code, out, err = _without(
        OPTIONAL,
        "import math\n"
        "from agvsmc import make_trajectory, run_montecarlo, Uncertainty\n"
        "r = run_montecarlo(make_trajectory('sine'), runs=3, seed=2,\n"
        "    duration=1.0, uncertainty=Uncertainty(0.2))\n"
        "frame = r.runs_frame()\n"
        "assert len(frame) == 3 and math.isfinite(frame['position_error_rms'][0])\n"
        "print(sorted(m for m in BLOCKED if m in sys.modules))",
        mode="python",
    )
    assert (code, out.strip()) == (0, "[]"), err


@pytest.mark.parametrize(
    "argv, missing, message",
    [
        (
            ["simulate", "--x", "t", "--y", "sin(2*t)"],
            ("sympy",),
            "a path given by expressions (--x, --y) needs sympy, which is not installed: "
            "pip install 'agvsmc[expressions]'",
        ),
        (
            ["montecarlo", "--runs", "4"],
            ("pyarrow",),
            "agvsmc montecarlo (its runs.parquet) needs pyarrow, which is not installed: "
            "pip install 'agvsmc[parquet]'",
        ),
        (
            ["sweep", "STUDY"],
            ("distributed",),
            "agvsmc sweep needs distributed, which is not installed: pip install 'agvsmc[studies]'",
        ),
        (
            ["tune", "TUNE"],
            ("optuna",),
            "agvsmc tune needs optuna, which is not installed: pip install 'agvsmc[studies]'",
        ),
        (
            ["compare", "--trajectory", "sine", "--tune", "2"],
            ("optuna",),
            "agvsmc compare --tune needs optuna, which is not installed: "
            "pip install 'agvsmc[studies]'",
        ),
        (  # before the first experiment runs (compare runs last)
            ["reproduce", "--set", "compare.tune=1"],
            ("optuna",),
            "reproduce --set compare.tune needs optuna, which is not installed: "
            "pip install 'agvsmc[studies]'",
        ),
    ],
)
def test_a_command_that_needs_an_extra_names_its_pip_install(tmp_path, argv, missing, message):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    study = tmp_path / "s.toml"
    study.write_text(
        '[base]\nreference = {name = "sine"}\nduration = 1.0\n'
        '[sweep]\nruns = 2\n[sweep.grid]\n"gains.kx" = [1.0, 2.0]\n'
    )
    tune = os.path.join(root, "examples", "heavy-vehicle.toml")
    argv = [{"STUDY": str(study), "TUNE": tune}.get(a, a) for a in argv]
    out_dir = tmp_path / "out"
    code, out, err = _without(missing, *argv, "--out", out_dir)
    assert (code, out) == (2, "")
    assert err.splitlines()[0] == f"agvsmc: error: {message}"
    assert not out_dir.exists()  # refused before anything ran or was written


def test_require_and_check_name_the_extra():
    assert require("json", "none", "x") is json
    with pytest.raises(
        MissingExtraError,
        match=r"^tuning needs nosuchmodule_42, which is "
        r"not installed: pip install 'agvsmc\[studies\]'$",
    ):
        require("nosuchmodule_42", "studies", "tuning")
    check((), "nothing")  # nothing to check: passes
    assert issubclass(MissingExtraError, ImportError)
    assert set(EXTRAS) == set(OPTIONAL)


def test_every_optional_dependency_is_an_extra_and_none_is_core():
    import tomllib

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)["project"]
    core = {d.split(">")[0].split("[")[0] for d in project["dependencies"]}
    assert core == {"numpy", "scipy", "matplotlib", "pandas", "numba"}
    extras = project["optional-dependencies"]
    for module, (package, extra) in EXTRAS.items():
        assert any(d.startswith(package + ">=") for d in extras[extra]), module
