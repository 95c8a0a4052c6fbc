"""The examples of README.md and docs/*.md run (issue 22, item 5).

Each markdown file's examples run in document order in one fresh Python process (this file,
run as a script), in a temporary working directory, with ``MPLBACKEND=Agg``:

- every ```python block is executed, the file's blocks sharing one namespace; a block that
  shows ``>>>`` prompts is a doctest (the standard :mod:`doctest`, with ELLIPSIS and
  NORMALIZE_WHITESPACE), its printed output compared;
- every ``$ agvsmc ...`` line of a ```console or ```sh block is run in-process
  (``agvsmc.cli.main``); where output is shown below it, the printed lines are compared
  (doctest's output checker with ELLIPSIS: ``...`` in the docs matches anything), else
  the command must exit with 0;
- a ```toml (or ```csv) block whose first line is ``# NAME: ...`` is the file NAME: it is
  written into the working directory before the examples run (``FILES`` lists the other
  files an example names).

A fresh process per file: the docs register a controller and a compiled twin
(docs/controller.md), which must not leak into the other tests of a pytest worker.

What does not run as written is listed here, each with its reason:

- ``SHORTENED``: long studies run in a shortened form (fewer vehicles or trials), each
  replacement checked to occur in the docs as often as stated;
- ``SHORT_RUNS``: the ``simulate``, ``montecarlo`` and ``compare`` commands (the docs show
  no output for them) run for ``RUN_FOR`` seconds of simulated time;
- ``SLOW``: the sweeps and tunings (each starts a Dask LocalCluster) run only in the slow
  tests (``make bench``), shortened; ``make test`` skips them;
- ``NOT_RUN``: console commands that are not run at all;
- ``MARKED``: blocks the markdown marks ``<!-- examples: skip: REASON -->`` (on the line
  before the fence), for blocks that cannot run here (none today);
- ``PLACEHOLDERS``: the names the docs leave to the reader (``running()``,
  ``read_state()``, ``write_voltages()``, the sensor readings of a real-time loop),
  given here by a simulated vehicle: the nominal plant at 1 kHz, 300 samples a loop.

Not examples: TOML and CSV blocks without a file name, and console lines with another
prompt (``host-a$ dask scheduler``, ``you$ agvsmc ...``: commands on other hosts).
"""

from __future__ import annotations

import contextlib
import doctest
import io
import math
import os
import re
import shlex
import subprocess
import sys
import time
import traceback
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKDOWN = ["README.md"] + sorted(f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md"))

#: Replacements in a markdown file's text before its examples run: (old, new, how often
#: old occurs in the file). Each shortens a study that takes more than a few seconds.
SHORTENED: dict[str, list[tuple[str, str, int]]] = {
    # a Monte Carlo of 10,000 vehicles (20 s at 1 kHz, 20 s to run): 100 vehicles
    "README.md": [
        ("runs=10_000", "runs=100", 1),
        # a tuned comparison of 20 trials on 50 vehicles per controller: 2 trials on 3
        ("--tune 20 --out cmp-tuned", "--tune 2 --tuning runs=3 --out cmp-tuned", 1),
        # a tuning of 60 trials on 200 + 1,000 vehicles: 2 trials
        (
            "tune examples/heavy-vehicle.toml --out heavy",
            "tune examples/heavy-vehicle.toml --trials 2 --out heavy",
            1,
        ),
    ],
    # a comparison on 1,000 vehicles: 50
    # and its tuning of 20 trials on 50 vehicles per controller: 2 trials on 3
    "docs/baselines.md": [
        ("runs=1000", "runs=50", 1),
        ("FairTuning(trials=20)", "FairTuning(trials=2, runs=3)", 1),
    ],
    "docs/sweeps.md": [
        # gains.toml: 16 cells of 500 vehicles: 20 vehicles each
        ("runs = 500 ", "runs = 20 ", 1),
        (
            "tune examples/heavy-vehicle.toml --out results/heavy-vehicle",
            "tune examples/heavy-vehicle.toml --trials 2 --out results/heavy-vehicle",
            1,
        ),
        ("trials=20)", "trials=2)", 1),
    ],
}

#: The console commands of these subcommands show no output in the docs; they run for
#: (``margins``: each of its Monte Carlo runs)
#: RUN_FOR seconds (``--duration`` appended, which wins over the command's and a file's):
#: what is checked is that the command as written is accepted, runs and exits with 0.
#: (As written they take 1 to 30 s each, 40 s in all.)
SHORT_RUNS = ("simulate", "montecarlo", "compare", "margins")
RUN_FOR = "1"

#: Examples that run only in the slow tests (``make bench``), shortened as above: each
#: starts a Dask LocalCluster (3 to 5 s) and runs a sweep or a tuning on it. A key is a
#: command, or a text that one ```python block of the file holds.
SLOW: dict[tuple[str, str], str] = {
    ("README.md", "agvsmc sweep gains.toml --out sweep"): "a sweep",
    ("README.md", "agvsmc tune examples/heavy-vehicle.toml --trials 2 --out heavy"): "a tuning",
    ("docs/sweeps.md", "agvsmc sweep gains.toml --out results/gains"): "a sweep",
    (
        "docs/sweeps.md",
        "agvsmc tune examples/heavy-vehicle.toml --trials 2 --out results/heavy-vehicle",
    ): "a tuning",
    ("docs/sweeps.md", 'pd.read_parquet("results/gains/runs")'): "reads the sweep's output",
    ("docs/sweeps.md", "with Cluster(workers=2) as cluster:"): "a sweep and a tuning",
    (
        "README.md",
        "agvsmc compare --trajectory sine --controllers discrete,kanayama --rate 100 "
        "--tune 2 --tuning runs=3 --out cmp-tuned",
    ): "a tuned comparison",
    ("docs/baselines.md", "tuned = tune_controllers(case,"): "a tuned comparison",
}

#: Console commands that are not run, by file and command (as written, comment dropped).
NOT_RUN: dict[tuple[str, str], str] = {
    (
        "README.md",
        "agvsmc reproduce --out results",
    ): "every experiment, minutes; `make reproduce` runs it, and the slow tests share a "
    "full run (`reproduce --only fig4` below is run)",
    (
        "README.md",
        "agvsmc sweep gains.toml --scheduler tcp://host-a:8786 --out sweep",
    ): "needs a Dask scheduler on host-a (the same sweep on a LocalCluster is run in the "
    "slow tests)",
    (
        "docs/sweeps.md",
        "agvsmc tune examples/heavy-vehicle.toml --trials 200 --scheduler "
        "tcp://10.0.0.5:8786 --out results/heavy-200",
    ): "needs a Dask scheduler at 10.0.0.5 (the same tuning on a LocalCluster is run in "
    "the slow tests)",
}

#: Blocks the markdown marks to be skipped, by file and the fence's line: the reason.
MARKED: dict[tuple[str, int], str] = {}

#: Files the examples of a markdown file name, from the repository or a named block of
#: another markdown file ("FILE#NAME").
FILES: dict[str, dict[str, str]] = {
    "README.md": {
        "run.toml": "docs/config.md#run.toml",
        "route.csv": "tests/data/route.csv",
        "gains.toml": "docs/sweeps.md#gains.toml",
        "examples/heavy-vehicle.toml": "examples/heavy-vehicle.toml",
    },
    "docs/sweeps.md": {"examples/heavy-vehicle.toml": "examples/heavy-vehicle.toml"},
}

#: Files whose examples use the placeholders of a real-time loop.
PLACEHOLDERS = {"README.md", "docs/estimation.md"}

_FENCE = re.compile(r"^( *)```\s*([\w+-]*)")
_MARK = re.compile(r"<!--\s*examples:\s*skip:\s*(.*?)\s*-->")
_PROMPT = re.compile(r"^\$ (agvsmc\b.*)")
_NAMED = re.compile(r"^#\s*([\w./-]+\.(?:toml|csv|json))\b")
_CONSOLE = ("console", "sh", "shell", "bash")


class Block:
    """A fenced block: its file, the fence's line (1-based), language, text and the reason
    of a skip marker before it."""

    def __init__(self, path: str, line: int, lang: str, text: str, skip: str | None):
        self.path, self.line, self.lang, self.text, self.skip = path, line, lang, text, skip

    @property
    def name(self) -> str | None:
        """The file this block is (``# NAME: ...`` on its first line), if any."""
        m = _NAMED.match(self.text)
        return m.group(1) if m and self.lang in ("toml", "csv", "") else None


class Example:
    """A ```python block, or one ``$ agvsmc ...`` command of a console block with the
    output shown below it (up to a blank line or the next prompt)."""

    def __init__(self, block: Block, line: int, *, argv: list[str] | None = None, shown: str = ""):
        self.path, self.block, self.line, self.argv, self.shown = (
            block.path,
            block,
            line,
            argv,
            shown,
        )
        self.command = None if argv is None else shlex.join(argv)

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"

    def matches(self, key: str) -> bool:
        """Whether a key of SLOW or NOT_RUN names this example."""
        return key == self.command if self.argv is not None else key in self.block.text

    def reason_not_run(self, slow: bool) -> str | None:
        if self.block.skip is not None:
            return f"marked in the markdown: {self.block.skip}"
        for (path, key), reason in NOT_RUN.items():
            if path == self.path and self.matches(key):
                return reason
        for (path, key), reason in SLOW.items():
            if not slow and path == self.path and self.matches(key):
                return f"slow ({reason}): runs in the slow tests, make bench"
        return None

    def run_argv(self) -> list[str]:
        """The arguments after ``agvsmc`` as run (RUN_FOR appended where it applies)."""
        argv = self.argv[1:]
        if argv[0] in SHORT_RUNS and not self.shown:
            argv += ["--duration", RUN_FOR]
        return argv


def markdown_text(path: str) -> str:
    """The text of a markdown file with its ``SHORTENED`` replacements made."""
    text = (ROOT / path).read_text(encoding="utf-8")
    for old, new, count in SHORTENED.get(path, []):
        found = text.count(old)
        if found != count:
            raise AssertionError(f"{path}: SHORTENED expects {old!r} {count} times, found {found}")
        text = text.replace(old, new)
    return text


def blocks(path: str) -> list[Block]:
    """The fenced blocks of a markdown file (SHORTENED), in order."""
    lines = markdown_text(path).splitlines()
    out, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang, start = m.group(1), m.group(2).lower(), i
        body = []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i][len(indent) :] if lines[i].startswith(indent) else lines[i])
            i += 1
        before = next((ln for ln in reversed(lines[:start]) if ln.strip()), "")
        mark = _MARK.search(before)
        out.append(
            Block(path, start + 1, lang, "\n".join(body) + "\n", mark.group(1) if mark else None)
        )
        i += 1
    return out


def examples(path: str) -> list[Example]:
    """The examples of a markdown file, in order."""
    out = []
    for b in blocks(path):
        if b.lang == "python":
            out.append(Example(b, b.line))
            continue
        if b.lang not in _CONSOLE:
            continue
        lines, i = b.text.splitlines(), 0
        while i < len(lines):
            m = _PROMPT.match(lines[i])
            if not m:
                i += 1
                continue
            line, command = b.line + 1 + i, m.group(1)
            while command.endswith("\\") and i + 1 < len(lines):
                i += 1
                command = command[:-1] + " " + lines[i].strip()
            shown = []
            i += 1
            while i < len(lines) and lines[i].strip() and not _PROMPT.match(lines[i]):
                shown.append(lines[i])
                i += 1
            out.append(
                Example(
                    b,
                    line,
                    argv=shlex.split(command, comments=True),
                    shown="".join(s + "\n" for s in shown),
                )
            )
    return out


def named_file(source: str) -> str:
    """The text of ``FILE#NAME`` (a named block of a markdown file) or of a repository
    file."""
    path, _, name = source.partition("#")
    if not name:
        return (ROOT / path).read_text(encoding="utf-8")
    for b in blocks(path):
        if b.name == name:
            return b.text
    raise AssertionError(f"{path} has no block named {name}")


# --- the placeholders of a real-time loop -----------------------------------------------


def placeholders(namespace: dict, samples: int = 300) -> None:
    """Define the docs' placeholders in ``namespace``: a simulated vehicle (the nominal
    plant at 1 kHz) that ``write_voltages`` drives and ``read_state``, ``read_sensors``
    (and the names estimation.md's loop reads) report; ``running()`` is true for
    ``samples`` samples, then false once, and the vehicle starts again at rest at the
    origin."""
    from agvsmc.plant import DiscretePlant, VehicleParams

    params = VehicleParams()
    plant = DiscretePlant.from_params(params, 1e-3)
    sim = {"k": 0, "state": (0.0,) * 7, "phi": (0.0, 0.0), "written": 0}

    def read_sensors():
        X, Y, theta, v, _, omega, _ = sim["state"]
        k = sim["k"]
        fix = k % 50 == 0  # a pose fix every 50 ms, with no delay
        return (sim["phi"][0], sim["phi"][1], omega, math.nan, math.nan, fix, k, X, Y, theta)

    def running():
        if sim["k"] >= samples:
            assert sim["written"] == samples, "a loop did not write its voltages"
            sim.update(k=0, state=(0.0,) * 7, phi=(0.0, 0.0), written=0)
            return False
        names = (
            "phi_left",
            "phi_right",
            "gyro",
            "torque_left",
            "torque_right",
            "fix_arrived",
            "fix_sample",
            "fix_x",
            "fix_y",
            "fix_theta",
        )
        namespace.update(zip(names, read_sensors()))
        return True

    def read_state():
        return sim["state"]

    def write_voltages(u_left, u_right):
        assert all(isinstance(u, float) and abs(u) <= params.u_max for u in (u_left, u_right))
        state = plant.step(sim["state"], u_left, u_right)
        half = 0.5 * params.l * state[5]
        sim["phi"] = (
            sim["phi"][0] + 1e-3 * (state[3] - half) / params.r,  # to first order
            sim["phi"][1] + 1e-3 * (state[3] + half) / params.r,
        )
        sim.update(k=sim["k"] + 1, state=state, written=sim["written"] + 1)

    namespace.update(
        running=running,
        read_state=read_state,
        write_voltages=write_voltages,
        read_sensors=read_sensors,
    )


# --- running one file's examples (in the process this file starts) -----------------------


def run_command(argv: list[str]) -> tuple[int, str, str]:
    """``agvsmc ARGV`` in-process: (exit code, stdout, stderr)."""
    from agvsmc.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def shown_differs(shown: str, out: str) -> str | None:
    """How the printed ``out`` differs from the ``shown`` output (``...`` in it matches
    anything), or None."""
    checker = doctest.OutputChecker()
    if checker.check_output(shown, out, doctest.ELLIPSIS):
        return None
    return checker.output_difference(doctest.Example("", shown), out, doctest.ELLIPSIS)


def run_python(example: Example, namespace: dict) -> tuple[bool, str]:
    """Execute a ```python block in ``namespace`` (a doctest if it shows ``>>>``)."""
    text, path, line = example.block.text, example.path, example.line
    if re.search(r"^\s*>>> ", text, re.M):
        test = doctest.DocTestParser().get_doctest(text, namespace, example.where, path, line)
        report = io.StringIO()
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        result = runner.run(test, out=report.write, clear_globs=False)
        print(report.getvalue(), end="")
        return result.failed == 0, f"doctest of {result.attempted} examples"
    try:  # the markdown's line numbers in a traceback
        exec(compile("\n" * line + text, path, "exec"), namespace)
    except Exception:  # noqa: BLE001 - reported with the markdown's line
        traceback.print_exc(file=sys.stdout)
        return False, "python block"
    return True, "python block"


def run_examples(path: str, slow: bool) -> int:
    """Run the examples of ``path`` in the current directory (the SLOW ones with
    ``slow``); print a line for each and the failures; return the number of failures."""
    for name, source in FILES.get(path, {}).items():
        Path(name).parent.mkdir(parents=True, exist_ok=True)
        Path(name).write_text(named_file(source), encoding="utf-8")
    for b in blocks(path):
        if b.name:
            Path(b.name).parent.mkdir(parents=True, exist_ok=True)
            Path(b.name).write_text(b.text, encoding="utf-8")
    module = types.ModuleType("docs_example")  # the examples' namespace, as a module
    sys.modules[module.__name__] = module
    if path in PLACEHOLDERS:
        placeholders(module.__dict__)
    failures, python_failed = 0, False
    for ex in examples(path):
        reason = ex.reason_not_run(slow)
        if reason is not None:
            print(f"{ex.where}: not run: {ex.command or 'python block'} ({reason})")
            continue
        t0 = time.perf_counter()
        if ex.argv is None:
            if python_failed:
                print(f"{ex.where}: not run (an earlier block failed)")
                continue
            ok, what = run_python(ex, module.__dict__)
            python_failed |= not ok
        else:
            argv = ex.run_argv()
            code, out, err = run_command(argv)
            problems = [] if code == 0 else [f"exit code {code}"]
            if ex.shown and (diff := shown_differs(ex.shown, out)):
                problems.append("output differs:\n" + diff)
            ok, what = not problems, "agvsmc " + shlex.join(argv)
            if problems:
                print("\n".join(problems) + ("\nstderr:\n" + err if err else ""))
        print(f"{ex.where}: {what}: {'ok' if ok else 'FAILED'} ({time.perf_counter() - t0:.2f} s)")
        failures += not ok
    return failures


# --- the tests ---------------------------------------------------------------------------

import pytest  # noqa: E402 - (the examples' process needs none of pytest)


def _runs(path: str, slow: bool) -> bool:
    return any(ex.reason_not_run(slow) is None for ex in examples(path))


def _run_file(path: str, tmp_path: Path, slow: bool = False) -> None:
    import agvsmc

    env = {**os.environ, "MPLBACKEND": "Agg"}
    where = str(Path(agvsmc.__file__).resolve().parents[1])  # the agvsmc this test imports
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [where, env.get("PYTHONPATH")]))
    # warnings are errors, as in the rest of the suite (pyproject.toml)
    argv = [sys.executable, "-W", "error", __file__, path] + (["--slow"] if slow else [])
    proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    print(proc.stdout)
    assert proc.returncode == 0, f"{path}: examples failed\n{proc.stdout}\n{proc.stderr}"


@pytest.mark.parametrize("path", [p for p in MARKDOWN if _runs(p, slow=False)])
def test_examples_of(path, tmp_path):
    _run_file(path, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted({p for p, _ in SLOW}))
def test_examples_with_the_slow_ones_of(path, tmp_path):
    _run_file(path, tmp_path, slow=True)


def test_the_lists_name_what_the_docs_hold():
    """A listed replacement, command, block, skip marker or file that the docs no longer
    hold fails here."""
    found = {path: examples(path) for path in MARKDOWN}  # (checks SHORTENED's counts)
    marked = {
        (b.path, b.line): b.skip for path in MARKDOWN for b in blocks(path) if b.skip is not None
    }
    assert marked == MARKED
    for path, key in list(NOT_RUN) + list(SLOW):
        assert sum(ex.matches(key) for ex in found[path]) == 1, (path, key)
    for files in FILES.values():
        for source in files.values():
            assert named_file(source)


def test_a_changed_digit_of_a_shown_output_fails():
    """The comparison can fail: the first shown output, with one digit changed."""
    ex = next(ex for ex in examples("README.md") if re.search(r"\d", ex.shown))
    code, out, _ = run_command(ex.run_argv())
    assert code == 0 and shown_differs(ex.shown, out) is None
    planted = re.sub(r"\d", lambda m: str((int(m.group()) + 1) % 10), ex.shown[::-1], count=1)[
        ::-1
    ]  # its last digit
    assert shown_differs(planted, out) is not None


if __name__ == "__main__":
    sys.exit(1 if run_examples(sys.argv[1], slow="--slow" in sys.argv[2:]) else 0)
