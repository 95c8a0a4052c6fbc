"""Sweep output under faults (issue 21): the output directory locked against a second
command, cell files checked on resume, cells.parquet never stale after a failed write, the
output checked before any work, and NUL bytes in output paths.

The sweeps run on one in-process worker thread (no start-up), except where a second
process is the point (a concurrent command, a signal, a killed holder).
"""

import errno
import io
import json
import os
import stat
import signal
import socket
import subprocess
import sys
import shutil
import time

import pandas as pd
import pytest
from test_sweep import SMALL  # 4 cells of 30 vehicles, 2 s each

from agvsmc import output
from agvsmc.errors import ParameterError
from agvsmc.output import LOCK_FILE, DirectoryLock, OutputDirectoryError, check_targets
from agvsmc.studies.cluster import Cluster
from agvsmc.studies.studyfile import load_study
from agvsmc.studies.sweep import SweepError, prepare_sweep, run_sweep

STUDY = (
    SMALL.replace("CHUNK", "10")
    + """
[tune]
runs = 8
seed = 3
holdout = 8
trials = 2
[tune.space]
"gains.kx" = {low = 0.3, high = 3.0}
"""
)
#: No Dask scheduler listens here: a command that got as far as its cluster fails on it.
NOWHERE = "tcp://127.0.0.1:9"
HOST = socket.gethostname()


@pytest.fixture(scope="module")
def in_process():
    """One worker thread in this process."""
    with Cluster(workers=1, processes=False) as cluster:
        yield cluster


@pytest.fixture
def study_file(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return path


@pytest.fixture(scope="module")
def clean(tmp_path_factory, in_process):
    """The sweep run once, undisturbed: (runs frame, cells frame)."""
    tmp = tmp_path_factory.mktemp("clean")
    (tmp / "study.toml").write_text(STUDY)
    result = run_sweep(load_study(tmp / "study.toml"), tmp / "out", cluster=in_process)
    assert result.notes == ()
    return result.runs(), result.to_frame()


def _equal_to_clean(result, clean) -> None:
    pd.testing.assert_frame_equal(result.runs(), clean[0])
    pd.testing.assert_frame_equal(result.to_frame(), clean[1])
    pd.testing.assert_frame_equal(pd.read_parquet(result.directory / "cells.parquet"), clean[1])


def _python(code: str, *args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code, *map(str, args)], text=True, **kwargs)


def _agvsmc(*argv) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "agvsmc.cli", *map(str, argv)],
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


HOLDER = (
    "import sys; from agvsmc.output import DirectoryLock\n"
    "lock = DirectoryLock(sys.argv[1], 'sweep').acquire()\n"
    "print('held', flush=True)\n"
    "sys.stdin.read()\n"
    "lock.release()\n"
)


def _wait_for(path, proc, seconds=120.0) -> None:
    deadline = time.monotonic() + seconds
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


def _busy(out, info) -> str:
    return (
        f"{out} is in use by agvsmc {info['command']} (pid {info['pid']} on "
        f"{info['host']}, started {info['started']}); wait for it to end or give "
        f"another --out"
    )


# -- 1. the lock ------------------------------------------------------------------------


def test_a_locked_directory_refuses_sweep_and_tune_naming_who_holds_it(
    tmp_path, cli, study_file, in_process
):
    out = tmp_path / "out"
    holder = _python(HOLDER, out, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline() == "held\n"
        info = json.loads((out / LOCK_FILE).read_text())
        assert (info["command"], info["pid"], info["host"]) == ("sweep", holder.pid, HOST)
        for command in ("sweep", "tune"):  # refused before the (unreachable) cluster
            assert cli(command, study_file, "--out", out, "--scheduler", NOWHERE) == (
                2,
                "",
                f"agvsmc: error: {_busy(out, info)}\n",
            )
        with pytest.raises(OutputDirectoryError) as exc:
            run_sweep(load_study(study_file), out, cluster=in_process)
        assert str(exc.value) == _busy(out, info)
        assert os.listdir(out) == [LOCK_FILE]  # nothing written
    finally:
        holder.communicate("", timeout=60)
    assert holder.returncode == 0 and not out.exists()  # released: the lock and its dir
    with DirectoryLock(out, "sweep") as lock:  # free again
        assert lock.note is None


def test_the_same_study_twice_into_one_out_at_once_one_is_refused(tmp_path, cli, study_file, clean):
    out = tmp_path / "out"
    first = _agvsmc("sweep", study_file, "--out", out, "--workers", "1", "--quiet")
    try:
        _wait_for(out / LOCK_FILE, first)
        info = json.loads((out / LOCK_FILE).read_text())
        code, text, err = cli("sweep", study_file, "--out", out, "--scheduler", NOWHERE)
    finally:
        stdout, stderr = first.communicate(timeout=600)
    assert (code, text, err) == (2, "", f"agvsmc: error: {_busy(out, info)}\n")
    assert info["pid"] == first.pid and info["host"] == HOST
    assert (first.returncode, stdout) == (0, ""), stderr
    assert not (out / LOCK_FILE).exists()
    runs = pd.read_parquet(out / "runs").sort_values(["cell", "vehicle"], kind="stable")
    pd.testing.assert_frame_equal(runs.reset_index(drop=True), clean[0])
    pd.testing.assert_frame_equal(pd.read_parquet(out / "cells.parquet"), clean[1])


def test_a_stale_lock_is_taken_over_with_a_note_one_of_another_host_refused(
    tmp_path, study_file, in_process, clean
):
    out = tmp_path / "out"
    killed = _python(
        HOLDER.replace(
            "sys.stdin.read()", "import os, signal; os.kill(os.getpid(), signal.SIGKILL)"
        ),
        out,
        stdout=subprocess.PIPE,
    )
    assert killed.communicate(timeout=60)[0] == "held\n" and killed.returncode == -9
    info = json.loads((out / LOCK_FILE).read_text())  # left behind, its flock gone
    result = run_sweep(load_study(study_file), out, cluster=in_process)
    assert result.notes == (
        f"{out}: took over the lock of agvsmc sweep (pid {killed.pid} on {HOST}, started "
        f"{info['started']}), which no longer runs",
    )
    _equal_to_clean(result, clean)
    assert LOCK_FILE not in os.listdir(out)
    (out / LOCK_FILE).write_text(json.dumps({**info, "host": "elsewhere"}))
    with pytest.raises(OutputDirectoryError) as exc:
        run_sweep(load_study(study_file), out, cluster=in_process)
    assert str(exc.value) == (
        f"{out} is locked by agvsmc sweep (pid {killed.pid} on elsewhere, started "
        f"{info['started']}), on another host: agvsmc cannot tell whether it still runs; "
        f"if it does not, delete {out / LOCK_FILE}"
    )


def test_the_lock_is_released_on_an_interrupt_and_on_an_error(
    tmp_path, cli, study_file, in_process
):
    out = tmp_path / "out"

    def interrupt(p):
        assert (out / LOCK_FILE).exists()  # held while it runs
        if p.cells_done >= 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(load_study(study_file), out, cluster=in_process, progress=interrupt)
    assert LOCK_FILE not in os.listdir(out) and output._HELD == {}
    other = tmp_path / "other.toml"
    other.write_text(STUDY.replace("seed = 5", "seed = 6"))
    code, _, err = cli("sweep", other, "--out", out, "--scheduler", NOWHERE)
    assert (code, err) == (
        2,
        f"agvsmc: error: {out} holds another sweep (study.json "
        f"differs: other cells, runs or seed); give another --out\n",
    )
    assert LOCK_FILE not in os.listdir(out) and output._HELD == {}
    with pytest.raises(SweepError):
        run_sweep(load_study(other), out, cluster=in_process)
    assert LOCK_FILE not in os.listdir(out)


def test_hostile_lock_files_are_one_line_or_taken_over(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    lock = out / LOCK_FILE
    for content, note in (
        ("garbage {", f"{out}: replaced an unreadable lock file ({lock})"),
        (
            json.dumps({"pid": 10**30, "host": HOST}),
            f"{out}: took over the lock of agvsmc ? (pid {10**30} on {HOST}, started ?), "
            f"which no longer runs",
        ),
    ):
        lock.write_text(content)
        with DirectoryLock(out, "sweep") as held:
            assert held.note == note
        assert os.listdir(out) == []
    lock.write_text(json.dumps({"pid": 1, "host": HOST, "command": "\x1b[2Jx\n"}))
    with pytest.raises(OutputDirectoryError) as exc:  # pid 1 runs: its word is taken
        DirectoryLock(out, "sweep").acquire()
    assert str(exc.value) == (
        f"{out} is locked by agvsmc \\x1b[2Jx\\n (pid 1 on {HOST}, started ?), which still "
        f"runs; if it is not an agvsmc command writing there, delete {lock}"
    )
    lock.unlink()
    lock.mkdir()
    with pytest.raises(OutputDirectoryError) as exc:
        DirectoryLock(out, "sweep").acquire()
    assert str(exc.value) == f"{lock}: cannot create the lock file (Is a directory)"
    lock.rmdir()
    # nested past json's depth: unreadable, taken over (was a RecursionError traceback)
    lock.write_text("[" * 3000 + "]" * 3000)
    with DirectoryLock(out, "sweep") as held:
        assert held.note == f"{out}: replaced an unreadable lock file ({lock})"
    # a symbolic link is never written through (it overwrote the file it points to)
    keep = tmp_path / "keep.txt"
    keep.write_text("keep")
    for target in (keep, tmp_path / "dangling"):
        lock.symlink_to(target)
        with pytest.raises(OutputDirectoryError) as exc:
            DirectoryLock(out, "tune").acquire()
        assert str(exc.value) == f"{lock}: a symbolic link, not agvsmc's lock file; remove it"
        assert lock.is_symlink() and keep.read_text() == "keep"
        lock.unlink()
    assert not (tmp_path / "dangling").exists()
    # a FIFO (or any other file that is not a regular one) is refused and left in place
    os.mkfifo(lock)
    with pytest.raises(OutputDirectoryError) as exc:
        DirectoryLock(out, "sweep").acquire()
    assert str(exc.value) == f"{lock}: not a regular file, not agvsmc's lock file; remove it"
    assert stat.S_ISFIFO(os.lstat(lock).st_mode)
    assert output._HELD == {}


def test_hostile_checksum_lines_and_cell_files(tmp_path, study_file, in_process):
    out = tmp_path / "out"
    study = load_study(study_file)
    run_sweep(study, out, cluster=in_process)
    lines = (out / "cells.jsonl").read_text().splitlines()
    good = json.loads(lines[0])
    with open(out / "cells.jsonl", "a") as fh:
        fh.write("x" * 10000 + "\n")  # longer than any line of ours
        fh.write("[" * 3000 + "]" * 3000 + "\n")  # nested too deeply
        fh.write(json.dumps({**good, "bytes": True, "sha256": "0"}) + "\n")  # not ours
        fh.write(json.dumps({**good, "study": "another"}) + "\n")
        fh.write('{"cell": 1e400}\n\x00\xff\n')
    plan = prepare_sweep(study, out)
    assert (plan.done, plan.notes) == ({0, 1, 2, 3}, ())
    (out / "runs" / "cell-000001.parquet").write_bytes(bytes(3 * 2**20))
    plan = prepare_sweep(study, out)
    written = next(entry["bytes"] for entry in map(json.loads, lines) if entry["cell"] == 1)
    assert plan.notes == (
        f"cell 1: runs/cell-000001.parquet failed its check ({3 * 2**20} "
        f"bytes, where {written} were written); it runs again",
    )
    (out / "runs" / "cell-000002.parquet").unlink()
    (out / "runs" / "cell-000002.parquet").mkdir()
    with pytest.raises(SweepError) as exc:
        prepare_sweep(study, out)
    assert str(exc.value) == (
        f"{out / 'runs' / 'cell-000002.parquet'} exists and is not a regular file; remove it"
    )


@pytest.mark.parametrize(
    "signum, code, message",
    [(signal.SIGINT, 130, "agvsmc: interrupted"), (signal.SIGTERM, 143, "agvsmc: terminated")],
)
def test_a_signal_releases_the_lock(tmp_path, study_file, signum, code, message):
    out = tmp_path / "out"
    proc = _agvsmc("sweep", study_file, "--out", out, "--workers", "1", "--quiet")
    try:
        _wait_for(out / LOCK_FILE, proc)
        time.sleep(0.5)
        proc.send_signal(signum)
    finally:
        _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == code, stderr
    assert message in stderr
    assert not (out / LOCK_FILE).exists()


# -- 2. every cell file checked on resume -----------------------------------------------


def _tamper(path) -> None:
    """Overwrite 7 bytes of a Parquet file so that it still reads, with the same rows,
    cells and vehicles, but other values: only the checksum can tell."""
    data = path.read_bytes()
    before = pd.read_parquet(io.BytesIO(data))
    for offset in range(64, len(data) - 7):  # (the footer, at the end, is the schema)
        changed = bytearray(data)
        changed[offset : offset + 7] = bytes(b ^ 0x5A for b in data[offset : offset + 7])
        try:
            after = pd.read_parquet(io.BytesIO(bytes(changed)))
        except Exception:  # noqa: BLE001, S112 - not readable: try the next place
            continue
        if (
            len(after) == len(before)
            and after[["cell", "vehicle"]].equals(before[["cell", "vehicle"]])
            and not after.equals(before)
        ):
            path.write_bytes(bytes(changed))
            return
    raise AssertionError("no 7 bytes to overwrite silently")


def test_a_copied_cut_or_overwritten_cell_file_is_recomputed(
    tmp_path, study_file, in_process, clean
):
    out = tmp_path / "out"
    study = load_study(study_file)
    run_sweep(study, out, cluster=in_process)
    runs = out / "runs"
    (runs / "cell-000003.parquet").write_bytes((runs / "cell-000000.parquet").read_bytes())
    pd.read_parquet(runs / "cell-000001.parquet").head(10).to_parquet(
        runs / "cell-000001.parquet", index=False
    )
    _tamper(runs / "cell-000002.parquet")
    plan = prepare_sweep(study, out)
    assert plan.done == {0}
    assert plan.notes == (
        "cell 1: runs/cell-000001.parquet failed its check (rows 10, expected 30); it runs again",
        "cell 2: runs/cell-000002.parquet failed its check (its sha256 is not the one "
        "recorded when it was written); it runs again",
        "cell 3: runs/cell-000003.parquet failed its check (its cell column says 0, "
        "expected 3); it runs again",
    )
    progress = []
    result = run_sweep(study, out, cluster=in_process, progress=progress.append)
    assert result.notes == plan.notes
    assert (progress[-1].skipped, progress[-1].vehicles_done) == (1, 3 * 30)
    _equal_to_clean(result, clean)
    again = prepare_sweep(study, out)  # all four pass now
    assert (again.done, again.notes) == ({0, 1, 2, 3}, ())
    # a cell file whose checksum line is lost (cut off, or an older agvsmc's sweep)
    lines = (out / "cells.jsonl").read_text().splitlines()
    (out / "cells.jsonl").write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:20])
    cut = json.loads(lines[-1])["cell"]
    plan = prepare_sweep(study, out)
    assert plan.notes == (
        f"cell {cut}: runs/cell-{cut:06d}.parquet failed its check (no "
        f"checksum is recorded for it in cells.jsonl); it runs again",
    )
    _equal_to_clean(plan.run(in_process), clean)


def test_the_cli_says_which_cells_run_again(tmp_path, cli, study_file, in_process):
    out = tmp_path / "out"
    run_sweep(load_study(study_file), out, cluster=in_process)
    (out / "runs" / "cell-000001.parquet").write_bytes(
        (out / "runs" / "cell-000000.parquet").read_bytes()
    )
    code, _, err = cli("sweep", study_file, "--out", out, "--scheduler", NOWHERE)
    assert code == 2  # the cluster: after the check, which is said first
    assert err.splitlines()[0] == (
        "agvsmc: note: cell 1: runs/cell-000001.parquet failed its check (its cell column "
        "says 0, expected 1); it runs again"
    )


# -- 6. cells.parquet never stale after a failed write ---------------------------------


def test_a_disk_full_mid_sweep_leaves_cells_parquet_not_stale_and_names_the_file(
    tmp_path, monkeypatch, study_file, in_process, clean
):
    out = tmp_path / "out"
    study = load_study(study_file)

    def stop_after_one(p):
        if p.cells_done >= 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(study, out, cluster=in_process, progress=stop_after_one)
    first = sorted(os.listdir(out / "runs"))
    assert len(pd.read_parquet(out / "cells.parquet")) == len(first)
    before = {name: (out / "runs" / name).read_bytes() for name in first}
    real = os.fdopen
    disk = {"full": False}

    def fdopen(fd, *args, **kwargs):  # the disk fills up for the files under out
        if disk["full"] and os.readlink(f"/proc/self/fd/{fd}").startswith(str(out)):
            os.close(fd)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, *args, **kwargs)

    def fill_after_one_more(p):
        if p.cells_done >= len(first) + 1:
            disk["full"] = True

    monkeypatch.setattr(output.os, "fdopen", fdopen)
    with pytest.raises(OSError) as exc:
        run_sweep(study, out, cluster=in_process, progress=fill_after_one_more)
    monkeypatch.setattr(output.os, "fdopen", real)
    files = sorted(os.listdir(out / "runs"))
    assert len(first) < len(files) < 4
    missing = [
        out / "runs" / f"cell-{i:06d}.parquet"
        for i in range(4)
        if f"cell-{i:06d}.parquet" not in files
    ]
    assert str(exc.value) in [
        f"[Errno 28] No space left on device: '{path}'" for path in missing
    ]  # the cell file it could not write
    assert {name: (out / "runs" / name).read_bytes() for name in first} == before
    # cells.parquet could not be written on the full disk: removed rather than stale
    assert not (out / "cells.parquet").exists()
    assert (
        sorted(json.loads(line)["file"] for line in (out / "cells.jsonl").read_text().splitlines())
        == files
    )
    result = run_sweep(study, out, cluster=in_process)  # space again: the rest runs
    assert (result.skipped, result.notes) == (len(files), ())
    _equal_to_clean(result, clean)


def test_a_resume_rewrites_cells_parquet_before_any_cell_runs(tmp_path, study_file, in_process):
    out = tmp_path / "out"
    study = load_study(study_file)
    run_sweep(study, out, cluster=in_process)
    stale = pd.read_parquet(out / "cells.parquet")
    (out / "runs" / "cell-000002.parquet").unlink()
    seen = []

    def look(p):
        if not seen:  # the first progress of the resume, before any cell has run
            seen.append(pd.read_parquet(out / "cells.parquet"))

    run_sweep(study, out, cluster=in_process, progress=look)
    assert seen[0]["cell"].tolist() == [0, 1, 3]
    pd.testing.assert_frame_equal(seen[0], stale.iloc[[0, 1, 3]].reset_index(drop=True))


# -- 13. the output checked before any work ---------------------------------------------


def test_an_output_that_cannot_be_written_fails_before_any_compute(
    tmp_path, cli, study_file, monkeypatch
):
    def computed(*args, **kwargs):
        raise AssertionError("computed before the output was checked")

    monkeypatch.setattr("agvsmc.sim.run_single", computed)
    monkeypatch.setattr("agvsmc.sim.montecarlo", computed)
    monkeypatch.setattr("agvsmc.studies.compare.compare_controllers", computed)
    monkeypatch.setattr("agvsmc.studies.cluster.Cluster", computed)
    commands = [
        ("simulate", "--trajectory", "sine"),
        ("montecarlo", "--trajectory", "sine", "--runs", "10"),
        ("compare", "--trajectory", "sine", "--runs", "10"),
        ("sweep", study_file),
        ("tune", study_file),
    ]
    for argv in commands:
        for out, message in (
            ("/proc/self", "/proc/self: cannot write in it (No such file or directory)"),
            (
                "/proc/self/new/dir",
                "/proc/self/new/dir: cannot create it in /proc/self (No such file or directory)",
            ),
        ):
            assert cli(*argv, "--out", out) == (2, "", f"agvsmc: error: {message}\n"), argv
    with pytest.raises(OutputDirectoryError, match="^/proc/self: cannot write in it"):
        prepare_sweep(load_study(study_file), "/proc/self")
    check_targets(tmp_path / "new" / "dir", ["a.csv"])  # writable: nothing left behind
    assert os.listdir(tmp_path) == ["study.toml"]


# -- 19. a NUL byte in an output path ---------------------------------------------------


def test_a_nul_byte_in_an_output_path_is_one_line_naming_it(tmp_path, cli, study_file, monkeypatch):
    def computed(*args, **kwargs):
        raise AssertionError("computed before the output was checked")

    monkeypatch.setattr("agvsmc.sim.run_single", computed)
    config = tmp_path / "run.toml"
    config.write_text('reference = {name = "sine"}\nduration = 1.0\n[output]\nout = "a\\u0000b"\n')
    assert cli("simulate", "--config", config) == (
        2,
        "",
        f"agvsmc: error: {config}: line 4: output: out must not contain a NUL byte, "
        f"got 'a\\x00b'\n",
    )
    expect = "output directory 'a\\x00b': a path cannot contain a NUL byte"
    assert cli("simulate", "--trajectory", "sine", "--out", "a\0b") == (
        2,
        "",
        f"agvsmc: error: {expect}\n",
    )
    assert cli("sweep", study_file, "--out", "a\0b") == (2, "", f"agvsmc: error: {expect}\n")
    for call in (
        lambda: prepare_sweep(load_study(study_file), "a\0b"),
        lambda: check_targets("a\0b", ["x"]),
        lambda: DirectoryLock("a\0b", "sweep").acquire(),
        lambda: output.write_files("a\0b", {"x": "y"}),
    ):
        with pytest.raises(ParameterError) as exc:
            call()
        assert str(exc.value) == expect


def _snapshot(out):
    return {
        p.relative_to(out).as_posix(): (p.read_bytes() if p.is_file() else None)
        for p in sorted(out.rglob("*"))
    }


def test_a_runs_folder_that_is_not_one_or_holds_foreign_files_is_refused_untouched(
    tmp_path, study_file, in_process
):
    """Refused when the plan is made: before anything is written (the manifest, cells.jsonl
    and cells.parquet were rewritten first, and then the run failed on runs/)."""
    study = load_study(study_file)
    done = tmp_path / "done"
    run_sweep(study, done, cluster=in_process)
    cases = {
        "file": lambda out: (shutil.rmtree(out / "runs"), (out / "runs").write_text("x")),
        "link": lambda out: (
            shutil.move(out / "runs", tmp_path / "elsewhere"),
            (out / "runs").symlink_to(tmp_path / "elsewhere"),
        ),
        "foreign": lambda out: shutil.copy(
            out / "runs" / "cell-000001.parquet", out / "runs" / "cell-000099.parquet"
        ),
        "stray": lambda out: (out / "runs" / "notes.txt").write_text("mine"),
    }
    for case, make in cases.items():
        out = tmp_path / case
        shutil.copytree(done, out)
        make(out)
        before = _snapshot(out)
        with pytest.raises(SweepError) as info:
            prepare_sweep(study, out)
        runs = out / "runs"
        expect = {
            "file": f"{runs} exists and is not a directory; remove it",
            "link": f"{runs} exists and is not a directory; remove it",
            "foreign": f"{runs / 'cell-000099.parquet'} is not a cell file of this sweep "
            f"(cells 0-3): reading {runs} as a dataset would mix it in; remove it",
            "stray": f"{runs / 'notes.txt'} is not a cell file of this sweep (cells 0-3): "
            f"reading {runs} as a dataset would mix it in; remove it",
        }[case]
        assert str(info.value) == expect
        assert _snapshot(out) == before, case
    # a staging file left by a killed run is not a cell, and no reader takes it
    out = tmp_path / "staged"
    shutil.copytree(done, out)
    (out / "runs" / ".cell-000001.parquet.1234.tmp").write_bytes(b"partial")
    assert prepare_sweep(study, out).done == {0, 1, 2, 3}


def test_a_huge_study_record_is_refused_unread(tmp_path, study_file, in_process):
    study = load_study(study_file)
    out = tmp_path / "out"
    run_sweep(study, out, cluster=in_process)
    with open(out / "study.json", "r+b") as fh:  # 3 GB, sparse: nothing is written to disk
        fh.truncate(3 << 30)
    start = time.monotonic()
    with pytest.raises(SweepError) as info:
        prepare_sweep(study, out)
    assert time.monotonic() - start < 5
    assert str(info.value) == (
        f"{out / 'study.json'}: 3,221,225,472 bytes, more than the "
        f"record of a sweep can be (1,048,576); not a sweep's, give "
        f"another --out"
    )


def test_a_lock_that_names_no_host_says_so():
    from agvsmc.output import _describe

    assert _describe({"command": "sweep", "pid": 7, "host": " ", "started": "noon"}) == (
        "agvsmc sweep (pid 7 on ?, started noon)"
    )


def test_a_study_record_nested_too_deeply_is_one_line(tmp_path, study_file, in_process):
    study = load_study(study_file)
    out = tmp_path / "out"
    run_sweep(study, out, cluster=in_process)
    (out / "study.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(SweepError) as info:
        prepare_sweep(study, out)
    assert str(info.value) == (
        f"{out / 'study.json'}: cannot read the sweep it holds (nested too deeply)"
    )
