"""Sweeps and tuning on Dask (issue 13): the study file, bit-identical rows whatever the
workers and chunks, a killed worker, resuming, tuning, and bad input.

The clusters are small on purpose (CI has two cores): one LocalCluster of two worker
processes for the whole module, and in-process workers where the number of processes
does not matter.
"""

import math
import os
import signal
import threading
import time

import numpy as np
import pandas as pd
import pytest

from agvsmc.sim import RunConfig, load_config, montecarlo
from agvsmc.sim.configfile import dump_toml
from agvsmc.studies.cluster import Cluster, ClusterError
from agvsmc.studies.studyfile import Objective, StudyFileError, load_study, parse_study
from agvsmc.studies.sweep import SweepError, run_sweep, statistic, with_derived
from agvsmc.studies.tune import check_tuning, evaluate, tune

SMALL = """
[base]
reference = {name = "sine"}
rate_hz = 100.0
duration = 2.0
uncertainty = {rel = {M = 0.2, J_z = 0.2, k_e = 0.1}}
disturbance = {kind = "constant", amplitude = 0.1}
x0_spread = [0.01, 0.01]

[sweep]
runs = 30
seed = 5
chunk = CHUNK
[sweep.grid]
"gains.kx" = [0.5, 2.0]
"law.name" = ["improved", "exponential"]
"""


def _write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def two_workers():
    with Cluster(workers=2) as cluster:
        yield cluster


@pytest.fixture(scope="module")
def one_thread():
    """One worker thread in this process (no start-up; the kernels are already here)."""
    with Cluster(workers=1, processes=False) as cluster:
        yield cluster


def _cases_study(tmp_path, chunk):
    text = (
        SMALL.replace("CHUNK", str(chunk)).replace(
            '"gains.kx" = [0.5, 2.0]\n"law.name" = ["improved", "exponential"]',
            "rate_hz = [100.0, 200.0]",
        )
        + """
[[sweep.cases]]
controller = "discrete"
"gains.kx" = 2.0
[[sweep.cases]]
controller = "kanayama"
"""
    )
    return load_study(_write(tmp_path, text, f"cases{chunk}.toml"))


def test_rows_are_those_of_montecarlo_whatever_the_workers_and_chunks(
    tmp_path, two_workers, one_thread
):
    a = run_sweep(_cases_study(tmp_path, 7), tmp_path / "a", cluster=one_thread)
    b = run_sweep(_cases_study(tmp_path, 16), tmp_path / "b", cluster=two_workers)
    runs_a, runs_b = a.runs(), b.runs()
    pd.testing.assert_frame_equal(runs_a, runs_b)  # bit for bit
    pd.testing.assert_frame_equal(a.to_frame(), b.to_frame())
    assert len(runs_a) == 4 * 30
    study = _cases_study(tmp_path, 7)
    for cell in study.cells():  # each cell's rows are montecarlo's on its configuration
        mine = runs_a[runs_a["cell"] == cell.index].reset_index(drop=True)
        ref = with_derived(montecarlo(cell.config).runs_frame())
        pd.testing.assert_frame_equal(mine[list(ref.columns)], ref)
    # the axis columns: the cases' keys, then the grid's; a case without a key has the
    # configuration's value there, NaN where its controller has no such option (kanayama
    # has no gains)
    assert list(runs_a.columns[:4]) == ["cell", "controller", "gains.kx", "rate_hz"]
    cells = a.to_frame()
    assert cells[["controller", "rate_hz"]].values.tolist() == [
        ["discrete", 100.0],
        ["discrete", 200.0],
        ["kanayama", 100.0],
        ["kanayama", 200.0],
    ]
    assert cells["gains.kx"].tolist()[:2] == [2.0, 2.0]
    assert np.isnan(cells["gains.kx"].tolist()[2:]).all()
    # cells.parquet is what the runs give
    first = runs_a[runs_a["cell"] == 0]
    assert cells.loc[0, "objective"] == statistic(first, Objective())
    assert cells.loc[0, "position_error_late_max_q50"] == pytest.approx(
        np.median(first["position_error_late_max"]), rel=0, abs=0
    )
    best = a.best
    assert best["objective"] == cells["objective"].min()


def test_a_worker_killed_in_a_task_loses_and_duplicates_nothing(tmp_path, two_workers):
    text = (
        SMALL.replace("CHUNK", "50")
        .replace("duration = 2.0", "duration = 20.0")
        .replace("rate_hz = 100.0", "rate_hz = 1000.0")
        .replace("runs = 30", "runs = 300")
        .replace(
            '"gains.kx" = [0.5, 2.0]\n"law.name" = ["improved", "exponential"]',
            '"gains.kx" = [1.0]',
        )
    )
    study = load_study(_write(tmp_path, text))
    client = two_workers.client
    pids = client.run(os.getpid)
    box = {}
    thread = threading.Thread(
        target=lambda: box.setdefault(
            "result", run_sweep(study, tmp_path / "k", cluster=two_workers)
        )
    )
    thread.start()
    killed = None
    deadline = time.monotonic() + 60
    while killed is None and time.monotonic() < deadline and thread.is_alive():
        busy = client.run(lambda dask_worker: len(dask_worker.state.executing))
        for address, n in busy.items():
            if n:
                time.sleep(0.1)  # well inside the task (each takes about a second)
                os.kill(pids[address], signal.SIGKILL)
                killed = address
                break
        time.sleep(0.02)
    thread.join(120)
    assert killed is not None, "no task was seen running"
    runs = box["result"].runs()
    assert runs["vehicle"].tolist() == list(range(300))  # each vehicle exactly once
    ref = with_derived(montecarlo(study.cells()[0].config).runs_frame())
    pd.testing.assert_frame_equal(runs[list(ref.columns)], ref)
    two_workers.client.wait_for_workers(2, timeout=60)  # the nanny restarted it


def test_a_rerun_resumes_and_an_interrupt_keeps_the_complete_cells(tmp_path, one_thread):
    study = load_study(_write(tmp_path, SMALL.replace("CHUNK", "10")))
    out = tmp_path / "r"
    seen = []

    def stop_after_one(p):
        seen.append(p)
        if p.cells_done >= 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(study, out, cluster=one_thread, progress=stop_after_one)
    files = sorted(os.listdir(out / "runs"))
    assert 1 <= len(files) < 4
    assert len(pd.read_parquet(out / "cells.parquet")) == len(files)
    progress = []
    done = run_sweep(study, out, cluster=one_thread, progress=progress.append)
    assert progress[-1].skipped == len(files)
    assert progress[-1].vehicles_done == 30 * (4 - len(files))  # only the rest ran
    fresh = run_sweep(study, tmp_path / "f", cluster=one_thread)
    pd.testing.assert_frame_equal(done.runs(), fresh.runs())
    pd.testing.assert_frame_equal(done.to_frame(), fresh.to_frame())
    other = load_study(
        _write(tmp_path, SMALL.replace("CHUNK", "10").replace("seed = 5", "seed = 6"), "other.toml")
    )
    with pytest.raises(SweepError, match=r"holds another sweep \(study.json differs"):
        run_sweep(other, out, cluster=one_thread)


#: The tuning studies below start from the paper's gains (the rule's, the default, beat
#: every trial of their spaces: no trial would be the best one).
TUNE = """
[base]
reference = {name = "sine"}
rate_hz = 100.0
duration = 4.0
uncertainty = {rel = {M = 0.2}}
[tune]
runs = 16
seed = 3
holdout = 24
batch = 3
chunk = 8
[tune.space]
"gains.kx" = {low = 0.3, high = 3.0, log = true}
"gains.c0" = {low = 1, high = 9}
"law.name" = ["improved", "exponential"]
[[tune.constraints]]
metric = "chattering"
max = 1e6
[base.controller]
name = "discrete"
options = {gains = {preset = "paper"}}
"""


def test_tuning_is_reproducible_and_its_best_toml_runs(tmp_path, one_thread, two_workers):
    study = load_study(_write(tmp_path, TUNE))
    a = tune(study, cluster=one_thread, trials=7)
    b = tune(study, cluster=two_workers, trials=7)
    cols = [c for c in a.trials.columns if c != "seconds"]
    pd.testing.assert_frame_equal(a.trials[cols], b.trials[cols])
    assert a.trials["gains.c0"].map(type).eq(int).all()  # integer bounds: an integer
    assert a.trials["law.name"].isin(["improved", "exponential"]).all()
    best = a.trials[a.trials["best"]].iloc[0]
    assert best["value"] == a.trials.loc[a.trials["feasible"], "value"].min()
    # the value is the objective on the tuning vehicles, computed again here
    cfg = study.config(a.best_params, runs=16, seed=3)
    frame = with_derived(montecarlo(cfg).runs_frame())
    assert best["value"] == statistic(frame, Objective())
    # held out: new vehicles (seed 4, the default seed + 1), for the best and the defaults
    held = study.config(a.best_params, runs=24, seed=4)
    assert a.holdout["tuned"] == evaluate(
        with_derived(montecarlo(held).runs_frame()), Objective(), study.tune.constraints
    )
    defaults = study.config({}, runs=24, seed=4)  # the [base] defaults, on those vehicles
    assert a.holdout["defaults"] == evaluate(
        with_derived(montecarlo(defaults).runs_frame()), Objective(), study.tune.constraints
    )
    path = tmp_path / "best.toml"
    path.write_text(a.best_toml())
    loaded = load_config(path)
    expect = a.best_config.as_dict()
    got = loaded.as_dict()
    for key in ("runs", "seed", "x0_spread", "plant"):
        expect.pop(key, None), got.pop(key, None)
    assert got == expect
    assert loaded.options.gains.kx == a.best_params["gains.kx"]


def test_statistics_count_a_diverged_vehicle_as_the_worst():
    frame = pd.DataFrame(
        {
            "m": [1.0, 2.0, 3.0, np.nan, 9.0],
            "diverged": [False, False, False, False, True],
            "failed": [False, False, True, False, True],
        }
    )
    # values 1, 2, 3, inf (the NaN is undefined, left out)
    assert statistic(frame, Objective("m", "q50")) == 2.5
    assert statistic(frame, Objective("m", "q25")) == 1.75
    assert statistic(frame, Objective("m", "q95")) == math.inf
    assert statistic(frame, Objective("m", "mean")) == math.inf
    assert statistic(frame, Objective("failures", "share")) == 0.4
    ok = frame.iloc[:3]
    ev = evaluate(
        ok, Objective("m", "q50"), (Objective("m", "mean", 1.5, 10.0), Objective("m", "q05", 1.0))
    )
    # penalty 10 * (2 - 1.5) = 5 on top of the median 2; q05 = 1.1 > 1: infeasible
    assert (ev.value, ev.objective, ev.feasible) == (7.0, 2.0, False)
    assert ev.constraints == (2.0, pytest.approx(1.1))


@pytest.mark.parametrize(
    "config",
    [
        {"reference": {"name": "l-turn", "v_max": 0.7}, "controller": "kanayama"},
        {
            "reference": {"name": "custom", "x": "t", "y": "0.5*sin(t)"},
            "law": {"name": "exponential"},
            "sensors": {"exact": False, "gyro": True},
            "disturbance": {"kind": "sine", "amplitude": 0.1, "frequency": 0.5},
        },
        {"reference": {"setpoint": {"v_d": 1.0, "theta_d": 0.5}}, "rate_hz": 250.0},
    ],
)
def test_dump_toml_reads_back_to_the_same_configuration(tmp_path, config):
    c = RunConfig.from_dict(config)
    path = _write(tmp_path, dump_toml(c.as_dict()), "c.toml")
    assert load_config(path).as_dict() == c.as_dict()


@pytest.mark.parametrize(
    "edit,message",
    [
        (
            ('"gains.kx" = [0.5, 2.0]', '"gainz.kx" = [0.5, 2.0]'),
            "study.toml: sweep: cell 0 (gainz.kx = 0.5, law.name = 'improved'): configuration: "
            "unknown key 'gainz'",
        ),
        (
            ('"gains.kx" = [0.5, 2.0]', '"gains.kx" = []'),
            "study.toml: line 15: sweep.grid: axis 'gains.kx' is empty: give it at least one value",
        ),
        (
            ("chunk = CHUNK", "chunk = 0"),
            "study.toml: line 13: sweep: chunk must be an integer in [1, 1000000], got 0",
        ),
        (
            ("runs = 30", "runs = 30\ncolour = 1"),
            "study.toml: line 12: sweep: unknown key 'colour'; choose from runs, seed, chunk, "
            "objective, plot, grid, cases",
        ),
        (
            ('"law.name" = ["improved", "exponential"]', "seed = [1, 2]"),
            "study.toml: line 16: sweep.grid: seed is set by the sweep ([sweep] runs and seed), "
            "not an axis",
        ),
        (
            ('"gains.kx" = [0.5, 2.0]\n', '"gains.kx" = [0.5, 2.0]\n"rate_hz" = [5.0]\n'),
            "study.toml: sweep: cell 0 (gains.kx = 0.5, rate_hz = 5, law.name = 'improved'): "
            "rate_hz must be in [10, 100000], got 5",
        ),
    ],
)
def test_bad_study_files_are_one_line_naming_the_key(tmp_path, edit, message):
    path = _write(tmp_path, SMALL.replace(*edit).replace("CHUNK", "10"))
    with pytest.raises(StudyFileError) as info:
        load_study(path).cells()
    assert str(info.value) == message.replace("study.toml", str(path))


def test_bad_tuning_files(tmp_path):
    def error(text):
        with pytest.raises(StudyFileError) as info:
            parse_study(__import__("tomllib").loads(text), text, name="t.toml")
        return str(info.value)

    assert error(TUNE.replace("low = 0.3, high = 3.0", "low = 3.0, high = 0.3")) == (
        "t.toml: line 14: tune.space: gains.kx: low and high must be finite numbers with "
        "low < high, got 3.0 and 0.3"
    )
    assert error(TUNE.replace('metric = "chattering"', 'metric = "chatter"')) == (
        "t.toml: line 18: tune.constraints: metric must be one of "
        + ", ".join(__import__("agvsmc.studies.studyfile", fromlist=["x"])._METRICS)
        + ", got 'chatter'"
    )
    assert error(TUNE.replace("seed = 3", "seed = 3\nholdout_seed = 3")) == (
        "t.toml: line 10: tune: holdout_seed must differ from seed (the held-out vehicles "
        "are new ones)"
    )


def test_cli_sweep_and_tune_write_their_files(tmp_path, cli, two_workers):
    study = _write(tmp_path, SMALL.replace("CHUNK", "15") + "[tune]" + TUNE.split("[tune]", 1)[1])
    code, out, err = cli("sweep", study, "--out", tmp_path / "s", "--workers", "1")
    assert code == 0, err
    assert sorted(os.listdir(tmp_path / "s")) == [
        "cells.jsonl",
        "cells.parquet",
        "runs",
        "study.json",
        "sweep.md",
        "sweep.png",
    ]
    cells = pd.read_parquet(tmp_path / "s" / "cells.parquet")
    best = cells.loc[cells["objective"].idxmin()]
    assert out.startswith(f"4 cells (0 already done); best cell {best['cell']} ")
    text = (tmp_path / "s" / "sweep.md").read_text()
    assert f"Best cell: {best['cell']} (" in text
    code, out, err = cli(
        "sweep", study, "--out", tmp_path / "s", "--quiet", "--scheduler", two_workers.address
    )
    assert (code, out) == (0, "")
    code, out, err = cli(
        "tune", study, "--trials", "3", "--out", tmp_path / "t", "--scheduler", two_workers.address
    )
    assert code == 0, err
    assert sorted(os.listdir(tmp_path / "t")) == [
        "best.toml",
        "trials.parquet",
        "tuning.md",
        "tuning.png",
    ]
    trials = pd.read_parquet(tmp_path / "t" / "trials.parquet")
    assert len(trials) == 3 and trials["best"].sum() == 1
    code, out, err = cli(
        "simulate", "--config", tmp_path / "t" / "best.toml", "--out", tmp_path / "sim", "--quiet"
    )
    assert code == 0, err


def _blocker(tmp_path):
    """A worker preload that makes agvsmc impossible to import (a worker without it)."""
    path = tmp_path / "no_agvsmc.py"
    path.write_text(
        "import sys\n"
        "class _Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'agvsmc' or name.startswith('agvsmc.'):\n"
        "            raise ModuleNotFoundError(f\"No module named '{name}'\")\n"
        "for name in [m for m in sys.modules if m == 'agvsmc' or m.startswith('agvsmc.')]:\n"
        "    del sys.modules[name]\n"
        "sys.meta_path.insert(0, _Block())\n"
    )
    return str(path)


def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, cli):
    from distributed import LocalCluster

    good = _write(tmp_path, SMALL.replace("CHUNK", "10"))
    cases = [
        (
            SMALL.replace("CHUNK", "10").replace('"gains.kx"', '"gainz.kx"'),
            [],
            "sweep: cell 0 (gainz.kx = 0.5, law.name = 'improved'): configuration: unknown "
            "key 'gainz'",
        ),
        (
            SMALL.replace("CHUNK", "10").replace("[0.5, 2.0]", "[]"),
            [],
            "line 15: sweep.grid: axis 'gains.kx' is empty: give it at least one value",
        ),
        (
            SMALL.replace("CHUNK", "10")
            .replace("runs = 30", "runs = 1000000")
            .replace("[0.5, 2.0]", "[" + ", ".join(str(0.5 + k / 1000) for k in range(501)) + "]"),
            [],
            None,
        ),
    ]
    for j, (text, extra, message) in enumerate(cases):
        path = _write(tmp_path, text, f"bad{j}.toml")
        code, out, err = cli("sweep", path, "--out", tmp_path / "o", *extra)
        expect = (
            f"agvsmc: error: {path}: {message}\n"
            if message
            # 1,002 cells of 2e8 vehicle-steps: refused at the 501st
            else "agvsmc: error: the sweep is at least 100,200,000,000 vehicle-steps "
            "(vehicles x samples; its first 501 of 1,002 cells alone), more than "
            "100,000,000,000: at least about 2.78 h at 1e+07 vehicle-steps/s; give "
            "--yes (yes=True) to run it\n"
        )
        assert (code, out, err) == (2, "", expect)
        assert not (tmp_path / "o").exists()
    start = time.monotonic()
    code, out, err = cli("sweep", good, "--out", tmp_path / "o", "--scheduler", "tcp://127.0.0.1:9")
    assert time.monotonic() - start < 10.0
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(
        "agvsmc: error: cannot reach the Dask scheduler at tcp://127.0.0.1:9 (gave up after "
    )
    assert not (tmp_path / "o").exists()
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        dashboard_address=":0",
        preload=[_blocker(tmp_path)],
        silence_logs=50,
    ) as bare:
        code, out, err = cli(
            "tune", good, "--out", tmp_path / "o", "--scheduler", bare.scheduler_address
        )
        assert code == 2 and "no [tune] table" in err  # the file first
        code, out, err = cli(
            "sweep", good, "--out", tmp_path / "o", "--scheduler", bare.scheduler_address
        )
    worker = err.split("the Dask worker ", 1)[-1].split(" ", 1)[0]
    assert (code, out, err) == (
        2,
        "",
        f"agvsmc: error: the Dask worker {worker} cannot "
        f"import agvsmc (ModuleNotFoundError: No module "
        f"named 'agvsmc'); install agvsmc 0.4.0 there\n",
    )
    assert not (tmp_path / "o").exists()
    with pytest.raises(ClusterError, match="--workers|workers must be"):
        Cluster(workers=0)


def test_a_sweep_where_every_vehicle_diverges_still_reports(tmp_path, cli, two_workers):
    path = _write(tmp_path, SMALL.replace("CHUNK", "15").replace("[0.5, 2.0]", "[1e308]"))
    code, out, err = cli("sweep", path, "--out", tmp_path / "d", "--scheduler", two_workers.address)
    assert (code, out) == (0, "")
    assert err.splitlines()[-1] == (
        f"agvsmc: warning: no cell has a finite position_error_late_max q95 (vehicles "
        f"diverged); see {tmp_path / 'd' / 'sweep.md'}"
    )
    assert err.splitlines()[-2].startswith("agvsmc: sweep: cells 2/2, vehicles 60/60, ")
    cells = pd.read_parquet(tmp_path / "d" / "cells.parquet")
    assert (cells["diverged"] == 30).all() and np.isinf(cells["objective"]).all()
    assert (
        "No cell has a finite position_error_late_max q95: in every cell, vehicles "
        "diverged where the statistic falls."
    ) in (tmp_path / "d" / "sweep.md").read_text()


ONE = """
[base]
reference = {name = "sine"}
rate_hz = 100.0
duration = 0.5
"""


def test_one_vehicle_per_cell_or_trial_with_no_uncertainty_runs(tmp_path, cli, two_workers):
    """Issue 21, item 15: runs = 1 and no uncertainty (summary.json had no runs)."""
    path = _write(
        tmp_path,
        ONE + '[sweep]\nruns = 1\n[sweep.grid]\n"gains.kx" = [1.0, 2.0]\n'
        "[tune]\nruns = 1\nholdout = 1\n[tune.space]\n"
        '"gains.kx" = {low = 0.5, high = 2.0}\n',
    )
    code, out, err = cli(
        "sweep", path, "--out", tmp_path / "s", "--scheduler", two_workers.address, "--quiet"
    )
    assert (code, out) == (0, ""), err
    cells = pd.read_parquet(tmp_path / "s" / "cells.parquet")
    assert cells["runs"].tolist() == [1, 1] and cells["gains.kx"].tolist() == [1.0, 2.0]
    alone = montecarlo(load_study(path).cells()[1].config).runs_frame()
    assert cells["position_error_late_max_q95"][1] == alone["position_error_late_max"][0]
    code, out, err = cli(
        "tune",
        path,
        "--trials",
        "2",
        "--out",
        tmp_path / "t",
        "--scheduler",
        two_workers.address,
        "--quiet",
    )
    assert (code, out) == (0, ""), err
    assert len(pd.read_parquet(tmp_path / "t" / "trials.parquet")) == 2


def test_an_axis_of_the_initial_pose_names_its_parts(tmp_path):
    """Issue 21, item 16: an axis "x0" (or "vehicle") is a column of the vehicles' rows:
    refused before any cell runs; its parts can be swept."""
    for axis, parts in (
        ("x0", ("its parts x0.X, x0.Y, x0.theta (x0 is the column of each vehicle's initial X)")),
        (
            "vehicle",
            (
                "its parameters vehicle.M, vehicle.J_z, ... (vehicle is "
                "the column of each vehicle's number)"
            ),
        ),
    ):
        value = "[[0, 0, 0], [0.1, 0, 0]]" if axis == "x0" else "[{M = 20.0}, {M = 30.0}]"
        path = _write(tmp_path, ONE + f'[sweep]\nruns = 2\n[sweep.grid]\n"{axis}" = {value}\n')
        with pytest.raises(StudyFileError) as info:
            load_study(path)
        assert str(info.value) == (
            f"{path}: line 9: sweep.grid: axis {axis!r} would be a "
            f"column of the vehicles' rows; sweep {parts}"
        )
    path = _write(
        tmp_path,
        ONE + "x0 = [0.0, 0.2, 0.0]\nx0_spread = [0.01, 0.0]\n[sweep]\n"
        'runs = 2\n[sweep.grid]\n"x0.theta" = [0.0, 0.1]\n'
        '"x0_spread.heading" = [0.0, 0.3]\n',
    )
    cells = load_study(path).cells()
    assert [(c.config.x0, c.config.x0_spread) for c in cells] == [
        ((0.0, 0.2, 0.0), (0.01, 0.0)),
        ((0.0, 0.2, 0.0), (0.01, 0.3)),
        ((0.0, 0.2, 0.1), (0.01, 0.0)),
        ((0.0, 0.2, 0.1), (0.01, 0.3)),
    ]
    assert load_study(
        _write(
            tmp_path,
            ONE.replace("duration", "x0 = [1, 2, 3]\nduration")
            + '[sweep]\nruns = 2\n[sweep.grid]\n"x0.Y" = [5.0]\n',
        )
    ).cells()[0].config.x0 == (1.0, 5.0, 3.0)


def test_a_boolean_axis_and_the_summary_line(tmp_path, cli, two_workers):
    """Issue 21, item 17: numpy's bool (and the other scalars) in the summary line."""
    from agvsmc.studies.studyfile import describe

    assert describe(
        {"feedforward": np.bool_(False), "gains.c0": np.int64(3), "rate_hz": np.float64(100.0)}
    ) == ("feedforward = false, gains.c0 = 3, rate_hz = 100")
    path = _write(
        tmp_path,
        ONE + "[sweep]\nruns = 2\n[sweep.grid]\n"
        'feedforward = [true, false]\n"x0.theta" = [0.0, 0.1]\n',
    )
    code, out, err = cli("sweep", path, "--out", tmp_path / "s", "--scheduler", two_workers.address)
    assert code == 0, err
    cells = pd.read_parquet(tmp_path / "s" / "cells.parquet")
    best = cells.loc[cells["objective"].idxmin()]
    assert out == (
        f"4 cells (0 already done); best cell {best['cell']} (feedforward = "
        f"{'true' if best['feedforward'] else 'false'}, x0.theta = "
        f"{best['x0.theta']:g}): position_error_late_max q95 = "
        f"{best['objective']:.4g}; see {tmp_path / 's' / 'sweep.md'}\n"
    )


def _tune_error(text, name="t.toml"):
    with pytest.raises(StudyFileError) as info:
        parse_study(__import__("tomllib").loads(text), text, name=name)
    return str(info.value)


BIG = "1" + "0" * 400  # beyond int64 and the float range
SHOWN = "1" + "0" * 79 + "... (401 characters)"


@pytest.mark.parametrize(
    "edit,message",
    [
        # the seed the user wrote, not the holdout_seed derived from it
        (
            ("seed = 3", "seed = 9223372036854775808"),
            (
                "line 9: tune: seed must be an integer in [0, 9223372036854775807], got "
                "9223372036854775808"
            ),
        ),
        (
            ('"gains.c0" = {low = 1, high = 9}', "runs = {low = 1, high = 9}"),
            (
                "line 15: tune.space: runs is set by the tuning ([tune] runs, seed, holdout and "
                "holdout_seed), not a parameter to tune"
            ),
        ),
        # beyond int64 or exact floats: refused at parse, not an OverflowError (or a failure
        # writing trials.parquet after the whole tuning)
        (
            ("low = 1, high = 9", f"low = 1, high = {BIG}"),
            (
                f"line 15: tune.space: gains.c0: low and high must be finite numbers with low < high, "
                f"got 1 and {SHOWN}"
            ),
        ),
        (
            ("low = 0.3, high = 3.0", f"low = 0.3, high = {BIG}"),
            (
                f"line 14: tune.space: gains.kx: low and high must be finite numbers with low < high, "
                f"got 0.3 and {SHOWN}"
            ),
        ),
        (
            ("low = 1, high = 9", "low = 1, high = 100000000000000000000000"),
            (
                "line 15: tune.space: gains.c0: integer bounds must be within +-2**53 "
                "(9007199254740992), got 1 and 100000000000000000000000 (write a float, such as "
                "1e23, for a real range)"
            ),
        ),
        (
            ('"law.name" = ["improved", "exponential"]', f'"law.name" = [1, {BIG}]'),
            (
                f"line 16: tune.space: law.name: an integer choice must be within +-2**53 "
                f"(9007199254740992), got {SHOWN}"
            ),
        ),
        (
            ("max = 1e6", f"max = {BIG}"),
            f"line 19: tune.constraints: max must be a finite number, got {SHOWN}",
        ),
        (
            ("max = 1e6", f"max = 1e6\npenalty = {BIG}"),
            f"line 20: tune.constraints: penalty must be a finite number >= 0, got {SHOWN}",
        ),
    ],
)
def test_tuning_files_name_what_the_user_wrote(edit, message):
    assert _tune_error(TUNE.replace(*edit)) == "t.toml: " + message


def test_the_largest_seeds_are_those_a_run_takes():
    tomllib = __import__("tomllib")
    text = TUNE.replace("seed = 3", "seed = 9223372036854775807")
    spec = parse_study(tomllib.loads(text), text, name="t.toml").tune
    assert (spec.seed, spec.holdout_seed) == (2**63 - 1, 2**63 - 2)  # seed + 1 is not
    text = SMALL.replace("CHUNK", "10").replace("seed = 5", "seed = 9223372036854775807")
    assert parse_study(tomllib.loads(text), text, name="s.toml").sweep.seed == 2**63 - 1
    # [sweep] seed = 2**63 passed the sweep's own check and failed in every cell
    text = SMALL.replace("CHUNK", "10").replace("seed = 5", "seed = 9223372036854775808")
    assert _tune_error(text, "s.toml") == (
        "s.toml: line 12: sweep: seed must be an integer in [0, 9223372036854775807], got "
        "9223372036854775808"
    )


def test_a_failed_task_names_its_cell(tmp_path, one_thread, monkeypatch):
    from agvsmc.studies import cluster as cluster_module

    real = cluster_module.run_chunk

    def flaky(config, lo, hi):
        if config["controller"]["options"]["gains"]["kx"] == 2.0 and lo > 0:
            raise RuntimeError("boom\nsecond line")
        return real(config, lo, hi)

    monkeypatch.setattr(cluster_module, "run_chunk", flaky)
    study = load_study(_write(tmp_path, SMALL.replace("CHUNK", "10")))
    with pytest.raises(ClusterError) as info:
        run_sweep(study, tmp_path / "o", cluster=one_thread)
    assert str(info.value) in (
        f"cell {i} (gains.kx = 2, law.name = '{law}'): a task of vehicles {lo}-{lo + 9} "
        f"failed: boom"
        for i, law in ((2, "improved"), (3, "exponential"))
        for lo in (10, 20)
    )


def test_a_tuning_never_returns_worse_than_its_defaults(tmp_path, one_thread):
    """A space of gains far worse than the defaults (a speed surface 300 to 3000 times
    slower than the paper's 3 1/s: the speed error barely decays): no trial beats them,
    and the defaults are the result."""
    text = TUNE.replace(
        '"gains.kx" = {low = 0.3, high = 3.0, log = true}\n"gains.c0" = {low = 1, high = 9}',
        '"gains.c0" = {low = 0.001, high = 0.01, log = true}',
    ).replace('"law.name" = ["improved", "exponential"]\n', "")
    text = text.replace("runs = 16", "runs = 4").replace("holdout = 24", "holdout = 4")
    study = load_study(_write(tmp_path, text))
    result = tune(study, cluster=one_thread, trials=3)
    assert result.best_is_default and not result.trials["best"].any()
    assert (result.trials["value"] > result.default_value).all()  # every trial worse
    assert result.best_value == result.default_value
    assert result.best_config == result.default_config
    assert result.holdout["tuned"] == result.holdout["defaults"]
    # the defaults as a Monte Carlo of their own, on the held-out vehicles (seed 3 + 1)
    held = with_derived(montecarlo(study.config({}, runs=4, seed=4)).runs_frame())
    assert result.holdout["defaults"].value == statistic(held, Objective())
    assert "# tuned: the defaults (no trial beat them" in result.best_toml()
    assert result.best_params == {"gains.c0": 3.0}  # the paper preset's, as it runs


def test_a_tuning_without_constraints_does_not_blame_them(tmp_path, one_thread):
    text = (
        TUNE.split("[[tune.constraints]]")[0]
        .replace(
            '"gains.kx" = {low = 0.3, high = 3.0, log = true}',
            '"gains.kx" = {low = 1e307, high = 1e308}',
        )
        # the defaults no better (a tuning returns them where no trial beats them)
        .replace("duration = 4.0", "duration = 0.5\ngains = {kx = 1e307}")
    )
    text = text.replace("runs = 16", "runs = 2").replace("holdout = 24", "holdout = 2")
    study = load_study(_write(tmp_path, text))
    with pytest.raises(Exception) as info:
        tune(study, cluster=one_thread, trials=2)
    assert str(info.value) == (
        "no trial of 2 has a finite objective (each was refused, or "
        "its position_error_late_max q95 is not finite); change "
        "tune.space"
    )


def test_a_last_chunk_of_one_vehicle_and_noisy_cells_are_montecarlos(tmp_path, one_thread):
    """31 vehicles in chunks of 10: the last chunk holds vehicle 30 alone. With noise and
    sensors the rows are still each cell's montecarlo (seeds per vehicle, not per chunk)."""
    text = (
        SMALL.replace("CHUNK", "10")
        .replace("runs = 30", "runs = 31")
        .replace(
            "x0_spread = [0.01, 0.01]",
            "x0_spread = [0.01, 0.01]\nnoise = {voltage = 0.05}\n"
            "sensors = {exact = false, encoder_counts = 2048.0, gyro = true}",
        )
    )
    study = load_study(_write(tmp_path, text, "noisy.toml"))
    result = run_sweep(study, tmp_path / "n", cluster=one_thread)
    runs = result.runs()
    for cell in study.cells():
        mine = runs[runs["cell"] == cell.index].reset_index(drop=True)
        assert mine["vehicle"].tolist() == list(range(31))
        ref = with_derived(montecarlo(cell.config).runs_frame())
        pd.testing.assert_frame_equal(mine[list(ref.columns)], ref)
    assert (result.to_frame()["runs"] == 31).all()


def test_the_two_wheel_metrics_are_the_mean_and_the_worst_of_the_wheels():
    frame = pd.DataFrame(
        {
            "chattering_left": [2.0, 10.0],
            "chattering_right": [4.0, 0.0],
            "saturation_time_left": [0.5, 0.0],
            "saturation_time_right": [0.1, 0.3],
        }
    )
    got = with_derived(frame)
    assert got["chattering"].tolist() == [3.0, 5.0]  # the mean of the wheels' V/s
    assert got["saturation_time"].tolist() == [0.5, 0.3]  # the longer of the two


def test_the_summary_line_escapes_the_directory_it_names(tmp_path, cli, two_workers):
    """A --out with a line break, an ANSI escape and a right-to-left override: the summary
    is one line, and shows them escaped."""
    study = _write(tmp_path, SMALL.replace("CHUNK", "10"))
    out = tmp_path / "a\nb\x1b[31m\u202ec"
    code, printed, err = cli("sweep", study, "--out", out, "--scheduler", two_workers.address)
    assert code == 0 and "\x1b" not in err and "\u202e" not in err  # (progress lines)
    assert printed.count("\n") == 1
    assert printed.endswith(f"; see {tmp_path}/a\\nb\\x1b[31m\\u202ec/sweep.md\n")


def test_a_tuning_space_whose_values_cannot_run_together_is_refused(tmp_path, cli):
    text = TUNE.replace(
        '"law.name" = ["improved", "exponential"]',
        '"law.name" = ["improved", "power"]\n"law.params.k1" = {low = 1.0, high = 2.0}',
    )
    path = _write(tmp_path, text)
    code, out, err = cli("tune", path, "--out", tmp_path / "o", "--trials", "2")
    assert (code, out) == (2, "")
    assert err == (
        f"agvsmc: error: {path}: tune.space: these values cannot run together (gains.kx = "
        f"0.3, gains.c0 = 1, law.name = 'power', law.params.k1 = 1): power: unknown parameter "
        f"'k1'; its parameters are k, beta\n"
    )
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("laws", ['["improved", "power"]', '["power", "improved"]'])
def test_a_large_tuning_space_is_checked_for_every_value_of_every_choice(tmp_path, laws):
    """578 combinations of choices (more than are tried together): each value of each
    choice still runs once, so the power law's missing k1 is found in either order."""
    seventeen = "[" + ", ".join(str(0.5 + 0.1 * i) for i in range(17)) + "]"
    text = TUNE.replace(
        '"gains.kx" = {low = 0.3, high = 3.0, log = true}\n"gains.c0" = {low = 1, high = 9}',
        f'"gains.kx" = {seventeen}\n"gains.ky" = {seventeen}',
    ).replace(
        '"law.name" = ["improved", "exponential"]',
        f'"law.name" = {laws}\n"law.params.k1" = {{low = 1.0, high = 2.0}}',
    )
    study = load_study(_write(tmp_path, text))
    with pytest.raises(StudyFileError, match=r"cannot run together \(.*law.name = 'power'"):
        check_tuning(study, trials=2)
