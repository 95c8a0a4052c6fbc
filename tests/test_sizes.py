"""Sizes (issue 21, items 11 and 12): a study is sized in vehicle-steps and refused above
CONFIRM_VEHICLE_STEPS without --yes, before anything runs; a grid above MAX_CELLS is
refused before it is expanded; the time series CSV is written in chunks."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from agvsmc.errors import ParameterError
from agvsmc.paths import make_trajectory
from agvsmc.sim import RunConfig, run_single
from agvsmc.sim.config import CONFIRM_VEHICLE_STEPS, size_error
from agvsmc.studies.studyfile import MAX_CELLS, StudyFileError, load_study
from agvsmc.studies.sweep import SweepError, prepare_sweep
from agvsmc.studies.tune import check_tuning

BIG = (
    "the {what} is 5,000,000,000,000 vehicle-steps (vehicles x samples), more than "
    "100,000,000,000: about 5.79 days at 1e+07 vehicle-steps/s; give {yes} to run it"
)


class _Ran(Exception):
    pass


def test_the_size_is_vehicle_steps():
    assert CONFIRM_VEHICLE_STEPS == 10**11 and size_error(10**11, "sweep") is None
    assert size_error(10**11 + 1, "sweep") == (
        "the sweep is 100,000,000,001 vehicle-steps (vehicles x samples), more than "
        "100,000,000,000: about 2.78 h at 1e+07 vehicle-steps/s; give --yes to run it"
    )


def test_one_monte_carlo_of_days_needs_yes(cli, tmp_path, monkeypatch):
    """1e6 vehicles of 50 s at 100 kHz: 5e12 vehicle-steps, but 1e6 vehicle-runs."""
    import agvsmc.sim

    def ran(*args, **kwargs):
        raise _Ran()

    monkeypatch.setattr(agvsmc.sim, "montecarlo", ran)
    argv = [
        "montecarlo",
        "--trajectory",
        "sine",
        "--runs",
        "1000000",
        "--duration",
        "50",
        "--rate",
        "100000",
        "--out",
        tmp_path / "o",
    ]
    code, out, err = cli(*argv)
    assert (code, out, err) == (
        2,
        "",
        "agvsmc: error: " + BIG.format(what="Monte Carlo", yes="--yes") + "\n",
    )
    assert not (tmp_path / "o").exists()
    with pytest.raises(_Ran):  # confirmed: it would run
        cli(*argv, "--yes")


STUDY = """
[base]
reference = {name = "sine"}
rate_hz = 100000.0
duration = 50.0
[sweep]
runs = 1000000
[sweep.grid]
"gains.kx" = [1.0]
[tune]
runs = 1
holdout = 1
[tune.space]
"gains.kx" = {low = 0.5, high = 2.0}
"""


def test_one_cell_of_days_needs_yes(tmp_path):
    (tmp_path / "s.toml").write_text(STUDY)
    study = load_study(tmp_path / "s.toml")
    with pytest.raises(SweepError) as info:
        prepare_sweep(study, tmp_path / "o")
    assert str(info.value) == BIG.format(what="sweep", yes="--yes (yes=True)")
    assert prepare_sweep(study, tmp_path / "o", yes=True).cells[0].config.samples == 5_000_000
    assert not (tmp_path / "o").exists()


def test_a_large_grid_too_big_in_its_first_cells_is_refused_at_them(tmp_path, monkeypatch):
    """100,000 cells of 5e11 vehicle-steps each: refused at the first cell (it took 116 s
    to validate every cell first), saying the size is at least that."""
    from agvsmc.studies.studyfile import Study

    kx = ", ".join(str(0.5 + k / 1000) for k in range(1000))
    ky = ", ".join(str(0.5 + k / 100) for k in range(100))
    text = STUDY.replace("runs = 1000000", "runs = 100000").replace(
        '"gains.kx" = [1.0]', f'"gains.kx" = [{kx}]\n"gains.ky" = [{ky}]'
    )
    (tmp_path / "g.toml").write_text(text)
    study = load_study(tmp_path / "g.toml")
    made = []
    real = Study.config
    monkeypatch.setattr(
        Study, "config", lambda self, *a, **k: made.append(1) or real(self, *a, **k)
    )
    with pytest.raises(SweepError) as info:
        prepare_sweep(study, tmp_path / "o")
    n = len(study.sweep.settings)
    assert n == 100_000 and len(made) == 1
    assert str(info.value) == (
        f"the sweep is at least 500,000,000,000 vehicle-steps (vehicles x samples; its first "
        f"1 of {n:,} cells alone), more than 100,000,000,000: at least about 13.9 h at 1e+07 "
        f"vehicle-steps/s; give --yes (yes=True) to run it"
    )


def test_a_tuning_is_sized_at_its_longest_trial(tmp_path):
    """(trials + 1) * runs + 2 * holdout Monte Carlos of the most samples a trial has: a
    tuned rate and duration multiply."""
    text = STUDY.replace(
        "rate_hz = 100000.0\nduration = 50.0", "rate_hz = 1000.0\nduration = 10.0"
    ).replace("runs = 1\nholdout = 1", "runs = 100000\nholdout = 100000")
    (tmp_path / "t.toml").write_text(text)
    assert check_tuning(load_study(tmp_path / "t.toml"), trials=10) == 10
    # 10 trials: (11 * 1e5 + 2e5) * 1e4 samples = 1.3e10: below the limit; a tuned rate
    # up to 100 kHz and duration up to 20 s make a trial 200 times longer
    (tmp_path / "t2.toml").write_text(
        text.replace(
            '"gains.kx" = {low = 0.5, high = 2.0}',
            "rate_hz = {low = 100.0, high = 100000.0}\nduration = [5.0, 20.0]",
        )
    )
    with pytest.raises(SweepError) as info:
        check_tuning(load_study(tmp_path / "t2.toml"), trials=10)
    assert str(info.value) == (
        "the tuning is 2,600,000,000,000 vehicle-steps (vehicles x samples), more than "
        "100,000,000,000: about 3.01 days at 1e+07 vehicle-steps/s; give --yes (yes=True) "
        "to run it"
    )
    assert check_tuning(load_study(tmp_path / "t2.toml"), trials=10, yes=True) == 10


def test_a_grid_above_max_cells_is_refused_before_it_is_expanded(tmp_path):
    assert MAX_CELLS == 100_000
    values = ", ".join(str(k) for k in range(1, 318))  # 317 * 317 = 100,489 cells
    (tmp_path / "g.toml").write_text(
        '[base]\nreference = {name = "sine"}\n[sweep]\nruns = 1\n[sweep.grid]\n'
        f'"gains.kx" = [{values}]\n"gains.ky" = [{values}]\n'
    )
    with pytest.raises(StudyFileError) as info:
        load_study(tmp_path / "g.toml")
    assert str(info.value) == (
        f"{tmp_path / 'g.toml'}: line 7: sweep.grid: the sweep has more than 100,000 cells"
    )


def _ensemble(n_rec=3, n_t=11):
    from agvsmc.sim.results import COLUMNS, SimulationResult

    rng = np.random.default_rng(1)
    data = rng.standard_normal((n_rec, n_t, len(COLUMNS))) * 10.0 ** rng.integers(
        -300, 300, size=(n_rec, n_t, len(COLUMNS))
    )
    return SimulationResult(
        t=data[0, :, 0],
        data=data,
        metric_table=np.zeros((5, 1)),
        status=np.zeros(5, dtype=np.int64),
        params=np.zeros((5, 9)),
        x0=np.zeros((5, 3)),
        final=np.zeros((5, 7)),
        ensemble=True,
    )


def _whole_table_csv(result) -> bytes:
    """The CSV written here, number by number: each float in Python's shortest form that
    reads back the same (``repr``), ``nan`` for a NaN, the run index as an integer."""
    frame = result.to_frame()
    lines = [",".join(frame.columns)]
    for row in frame.itertuples(index=False):
        lines.append(
            ",".join(
                str(v) if isinstance(v, int) else ("nan" if math.isnan(v) else repr(float(v)))
                for v in row
            )
        )
    return ("\n".join(lines) + "\n").encode("ascii")


class _Writes(io.BytesIO):
    def __init__(self):
        super().__init__()
        self.sizes = []

    def write(self, data):
        self.sizes.append(len(data))
        return super().write(data)


def test_the_csv_is_written_in_chunks_and_does_not_depend_on_them():
    single = run_single(RunConfig(reference=make_trajectory("sine"), duration=0.1))
    for result in (single, _ensemble()):
        whole = _whole_table_csv(result)
        for chunk in (1, 4, 7, 10**6):
            handle = _Writes()
            result.write_csv(handle, chunk=chunk)
            assert handle.getvalue() == whole
            rows = result.data.shape[1]
            assert len(handle.sizes) == 1 + result.data.shape[0] * -(-rows // chunk)
        assert result.csv_bytes() == whole
    with pytest.raises(ParameterError) as info:
        single.write_csv(io.BytesIO(), chunk=0)
    assert str(info.value) == "chunk must be an integer >= 1, got 0"


def test_simulate_streams_its_csv(cli, tmp_path, monkeypatch):
    """The command never holds the CSV whole (csv_bytes is not called) and writes the
    same file."""
    from agvsmc.sim.results import SimulationResult

    code, _, err = cli(
        "simulate", "--trajectory", "sine", "--duration", "0.5", "--out", tmp_path / "a", "--quiet"
    )
    assert code == 0, err

    def whole(self):
        raise AssertionError("the CSV built in memory")

    monkeypatch.setattr(SimulationResult, "csv_bytes", whole)
    code, _, err = cli(
        "simulate", "--trajectory", "sine", "--duration", "0.5", "--out", tmp_path / "b", "--quiet"
    )
    assert code == 0, err
    assert (tmp_path / "b" / "timeseries.csv").read_bytes() == (
        tmp_path / "a" / "timeseries.csv"
    ).read_bytes()


def test_a_csv_cut_short_leaves_the_old_file(tmp_path, monkeypatch):
    from agvsmc.sim import results

    single = run_single(RunConfig(reference=make_trajectory("sine"), duration=0.1))
    path = tmp_path / "ts.csv"
    path.write_bytes(b"old\n")

    def full(handle, *, chunk=0):
        handle.write(b"t,x\n1,2\n")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(results.SimulationResult, "write_csv", lambda self, h: full(h))
    with pytest.raises(OSError):
        single.to_csv(path)
    assert path.read_bytes() == b"old\n" and sorted(p.name for p in tmp_path.iterdir()) == [
        "ts.csv"
    ]
    monkeypatch.undo()
    single.to_csv(path)
    assert path.read_bytes() == single.csv_bytes()
