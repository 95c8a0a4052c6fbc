"""A cluster that fails (issue 21, items 7-10): an address that is not a Dask scheduler or
never answers, a cluster that loses every worker, Ctrl-C and SIGTERM, and more workers
than the memory holds. Each ends in one line within its documented time.

Everything with Dask processes runs in subprocesses of their own session, killed as a
group at the end of the test, so that a test that fails leaves nothing running.
"""

import contextlib
import json
import os
from types import SimpleNamespace
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from agvsmc.studies.cluster import (
    CONNECT_TIMEOUT,
    NO_WORKERS_TIMEOUT,
    WORKER_MEMORY,
    Cluster,
    ClusterError,
    check_local_workers,
)

STUDY = """
[base]
reference = {name = "sine"}
rate_hz = 1000.0
duration = 5.0
uncertainty = {rel = {M = 0.2, J_z = 0.2}}

[sweep]
runs = RUNS
seed = 1
chunk = 20
[sweep.grid]
"gains.kx" = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
"""


@contextlib.contextmanager
def _server(answer):
    """A TCP server on 127.0.0.1 calling ``answer(connection)`` for each client (and
    holding the connection open); yields its ``tcp://`` address."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(8)
    listener.settimeout(0.1)
    held, stop = [], threading.Event()

    def serve():
        while not stop.is_set():
            try:
                connection, _ = listener.accept()
            except (TimeoutError, OSError):
                continue
            held.append(connection)
            with contextlib.suppress(OSError):
                answer(connection)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    finally:
        stop.set()
        thread.join(5)
        listener.close()
        for connection in held:
            connection.close()


def _popen(argv, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("AGVSMC_DASK_LOG", None)
    return subprocess.Popen(
        [str(a) for a in argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env,
        **kwargs,
    )


def _end(proc: subprocess.Popen) -> None:
    """Kill the process group of ``proc`` (whatever it left running) and reap it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(Exception):
        proc.communicate(timeout=30)


def _group_alive(pgid: int) -> list:
    """The processes still in process group ``pgid``."""
    alive = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError):
                if os.getpgid(int(entry)) == pgid:
                    alive.append(int(entry))
    return alive


def _wait(predicate, seconds: float, what: str) -> None:
    end = time.monotonic() + seconds
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _cells_done(out) -> int:
    path = out / "cells.jsonl"
    return len(path.read_text().splitlines()) if path.exists() else 0


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """A Dask scheduler in a process of its own: (address, the scheduler file)."""
    where = tmp_path_factory.mktemp("scheduler")
    info = where / "scheduler.json"
    proc = _popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            info,
        ]
    )
    try:
        _wait(lambda: info.exists() and info.stat().st_size > 0, 60, "the scheduler")
        time.sleep(0.2)  # (written in one go, but let it settle)
        yield json.loads(info.read_text())["address"], info
    finally:
        _end(proc)


# -- 7. an address that is not a scheduler, or never answers ----------------------------


def test_a_wrong_protocol_is_not_a_dask_scheduler_at_once():
    def http(connection):
        connection.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")

    for answer, said in (
        (http, "it answered 'HTTP/1.1 400 Bad Request\\r\\nContent-Length: 0\\r\\n\\r\\n'"),
        (lambda c: c.close(), "it closed the connection without a greeting"),
        (lambda c: c.sendall(b"\x10" + b"\x00" * 7 + b"x" * 16), "it answered '" + "x" * 16 + "'"),
    ):
        with _server(answer) as address:
            start = time.monotonic()
            with pytest.raises(ClusterError) as info:
                Cluster(address, timeout=5.0)
            assert time.monotonic() - start < 2.0
            assert str(info.value) == f"{address} is not a Dask scheduler: {said}"


def _connect_in_a_process(tmp_path, address: str, timeout: float):
    """``Cluster(address, timeout=timeout)`` in a process of its own (Dask's client leaves
    threads behind when it fails): (seconds taken, the ClusterError's message)."""
    proc = _script(
        tmp_path,
        f"""
        import json, time
        from agvsmc.studies.cluster import Cluster, ClusterError

        start = time.monotonic()
        try:
            Cluster({address!r}, timeout={timeout!r})
            message = None
        except ClusterError as exc:
            message = str(exc)
        print(json.dumps([time.monotonic() - start, message]))
        """,
    )
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert proc.returncode == 0 and err == "", err
    return json.loads(out)


def test_every_stage_of_reaching_a_scheduler_keeps_one_deadline(tmp_path, scheduler):
    address, _ = scheduler
    host, port = address.removeprefix("tcp://").rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        greeting = b""  # a real scheduler's greeting: its 8-byte length, then the rest
        while len(greeting) < 8 or len(greeting) < 8 + int.from_bytes(greeting[:8], "little"):
            greeting += sock.recv(65536)
    assert b"pickle-protocol" in greeting
    # silent; greets, and then never answers the client
    for answer, expect in (
        (
            lambda c: None,
            "{address} is not a Dask scheduler: it accepted "
            "the connection and sent nothing within 2 s",
        ),
        (
            lambda c: c.sendall(greeting),
            "cannot reach the Dask scheduler at {address} (gave up after 2 s: ",
        ),
    ):
        with _server(answer) as fake:
            elapsed, message = _connect_in_a_process(tmp_path, fake, 2.0)
        assert 1.9 < elapsed < 3.5
        assert message.startswith(expect.format(address=fake))
    # answers, and has no worker
    elapsed, message = _connect_in_a_process(tmp_path, address, 2.0)
    assert 1.9 < elapsed < 3.5
    assert message == f"the Dask scheduler at {address} has no worker (none joined within 2 s)"


@pytest.fixture(scope="module", autouse=True)
def silent_sweep(tmp_path_factory):
    """``agvsmc sweep`` against an address that accepts and never answers, started with the
    module (its 10 s wait overlaps the other tests): ``result()`` waits for it and gives
    ``(returncode, stdout, stderr, seconds, out, address)``."""
    where = tmp_path_factory.mktemp("silent")
    study = where / "s.toml"
    study.write_text(STUDY.replace("RUNS", "20"))
    with _server(lambda c: None) as address:
        start = time.monotonic()
        proc = _popen(
            [sys.executable, "-m", "agvsmc", "sweep", study, "--out", where / "o",
             "--scheduler", address]
        )  # fmt: skip
        done: list = []

        def result():
            if not done:
                out, err = proc.communicate(timeout=60)
                done.append((proc.returncode, out, err, time.monotonic() - start))
            return (*done[0], where / "o", address)

        try:
            yield SimpleNamespace(result=result)
        finally:
            _end(proc)


def test_the_command_gives_up_on_a_silent_address_after_10_s(silent_sweep):
    assert CONNECT_TIMEOUT == 10.0  # the figure docs/sweeps.md gives
    code, out, err, elapsed, where, address = silent_sweep.result()
    assert (code, out, err) == (
        2,
        "",
        f"agvsmc: error: {address} is not a Dask scheduler: it accepted the "
        f"connection and sent nothing within 10 s\n",
    )
    assert 9.5 < elapsed < 20
    assert not where.exists()


# -- 8. every worker gone ---------------------------------------------------------------


def test_a_cluster_that_loses_its_workers_stops_in_one_line_keeping_the_cells(tmp_path, scheduler):
    address, info = scheduler
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("RUNS", "200"))
    out = tmp_path / "o"
    worker = _popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_worker",
            "--scheduler-file",
            info,
            "--nthreads",
            "1",
            "--no-nanny",
            "--no-dashboard",
        ]
    )
    sweep = None
    try:
        sweep = _popen(
            [
                sys.executable,
                "-m",
                "agvsmc",
                "sweep",
                study,
                "--out",
                out,
                "--scheduler",
                address,
                "--quiet",
                "--no-workers-timeout",
                "2",
            ]
        )
        _wait(lambda: _cells_done(out) >= 1 or sweep.poll() is not None, 120, "the first cell")
        assert sweep.poll() is None, sweep.communicate()
        os.killpg(worker.pid, signal.SIGKILL)  # the cluster's only worker
        killed = time.monotonic()
        outs, err = sweep.communicate(timeout=60)
        elapsed = time.monotonic() - killed
    finally:
        _end(worker)
        if sweep is not None:
            _end(sweep)
    assert (sweep.returncode, outs, err) == (
        2,
        "",
        f"agvsmc: error: no Dask workers for 2 s (the scheduler has none: "
        f"{address}); stopped, the finished work is kept\n",
    )
    assert 2.0 < elapsed < 15.0  # 2 s, after the scheduler's news (every 2 s) and a poll
    import pandas as pd

    kept = pd.read_parquet(out / "cells.parquet")
    assert len(kept) == _cells_done(out) >= 1  # the finished cells, with their rows
    assert (kept["runs"] == 200).all()


def test_the_no_workers_timeout_is_checked():
    assert NO_WORKERS_TIMEOUT == 60.0
    for bad in (0, -1, float("nan"), float("inf"), "soon", True):
        with pytest.raises(
            ClusterError,
            match=r"^no_workers_timeout must be a number of "
            r"seconds in \(0, 1e9\), got ",
        ):
            Cluster("tcp://127.0.0.1:9", no_workers_timeout=bad)


def test_the_command_refuses_a_bad_no_workers_timeout(tmp_path, cli):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("RUNS", "20"))
    code, out, err = cli("sweep", study, "--out", tmp_path / "o", "--no-workers-timeout", "nan")
    assert (code, out, err) == (
        2,
        "",
        "agvsmc: error: no_workers_timeout must be a number of seconds in (0, 1e9), got nan\n",
    )


# -- 9. Ctrl-C and SIGTERM: one line, always ---------------------------------------------


@pytest.mark.parametrize(
    "signum, code, line",
    [(signal.SIGINT, 130, "agvsmc: interrupted\n"), (signal.SIGTERM, 143, "agvsmc: terminated\n")],
)
def test_a_signal_to_the_whole_process_group_ends_in_one_line(tmp_path, signum, code, line):
    """A Ctrl-C at a terminal reaches every process of the group: the LocalCluster's
    workers too. Only the command answers it, and nothing is left running."""
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("RUNS", "400"))
    out = tmp_path / "o"
    proc = _popen(
        [sys.executable, "-m", "agvsmc", "sweep", study, "--out", out, "--workers", "2", "--quiet"]
    )
    try:
        _wait(lambda: _cells_done(out) >= 1 or proc.poll() is not None, 120, "the first cell")
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signum)
        outs, err = proc.communicate(timeout=60)
        _wait(lambda: not _group_alive(proc.pid), 15, "the workers to end")
    finally:
        _end(proc)
    assert (proc.returncode, outs, err) == (code, "", line)


def _script(tmp_path, text: str) -> subprocess.Popen:
    path = tmp_path / "script.py"
    path.write_text(textwrap.dedent(text))
    return _popen([sys.executable, path], cwd=tmp_path)


def test_dask_logs_stay_quiet_in_the_workers_unless_asked_for(tmp_path):
    """A worker's error log (the heartbeat tracebacks of a loaded machine) is not printed
    by default; with a level (AGVSMC_DASK_LOG), it is."""
    results = {}
    for level in ("None", "logging.WARNING"):
        proc = _script(
            tmp_path,
            f"""
            import logging
            from agvsmc.studies.cluster import Cluster

            def shout():
                logging.getLogger("distributed.worker").error("heartbeat failed")

            if __name__ == "__main__":
                kwargs = {{}} if {level} is None else {{"log_level": {level}}}
                with Cluster(workers=1, **kwargs) as cluster:
                    cluster.client.run(shout)
                print("done")
            """,
        )
        try:
            results[level] = proc.communicate(timeout=120)
        finally:
            _end(proc)
        assert proc.returncode == 0, results[level]
    assert results["None"] == ("done\n", "")
    assert "heartbeat failed" in results["logging.WARNING"][1]


def test_a_signal_the_library_swallowed_still_stops_the_command(tmp_path):
    """A Ctrl-C that lands in a finaliser (Dask has several) is 'ignored' by Python; the
    command sends it again, and it ends in one line."""
    proc = _script(
        tmp_path,
        """
        import sys, time
        import agvsmc.cli as cli

        class Finalised:
            def __del__(self):
                raise KeyboardInterrupt

        def command(args):
            Finalised()  # dropped at once: its KeyboardInterrupt cannot be raised
            end = time.monotonic() + 20
            while time.monotonic() < end:
                pass
            return 0

        cli._cmd_reaching = command
        sys.argv = ["agvsmc", "reaching", "improved", "--s0", "1"]
        cli.console()
        """,
    )
    start = time.monotonic()
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert (proc.returncode, out, err) == (130, "", "agvsmc: interrupted\n")
    assert time.monotonic() - start < 15


@pytest.mark.parametrize(
    "when, code, line",
    [
        ("import", 130, "agvsmc: interrupted\n"),  # Ctrl-C while the library loads
        ("import-term", 143, "agvsmc: terminated\n"),
        ("after", 143, "agvsmc: terminated\n"),  # SIGTERM as the command returns
        ("script", 130, "agvsmc: interrupted\n"),
    ],
)  # between the script's import and its call
def test_a_signal_before_or_after_the_command_is_one_line(tmp_path, when, code, line):
    proc = _script(
        tmp_path,
        f"""
        import os, signal, sys, time
        when = {when!r}

        class Stop:
            def find_spec(self, name, path=None, target=None):
                if name == "agvsmc.cli":
                    if when == "import":
                        raise KeyboardInterrupt
                    os.kill(os.getpid(), signal.SIGTERM)
                    time.sleep(20)
                return None

        if when == "script":  # what pip's agvsmc script does: import, then call
            sys.argv = ["/some/bin/agvsmc", "reaching"]
            from agvsmc.__main__ import console
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(20)
        if when != "after":
            sys.meta_path.insert(0, Stop())
        else:
            import agvsmc.cli as cli
            from agvsmc import _program

            def main():
                # main's handler is still ours when the signal comes
                signal.signal(signal.SIGTERM, _program.on_sigterm)
                os.kill(os.getpid(), signal.SIGTERM)
                return 0

            cli.main = main
        from agvsmc.__main__ import console
        console()
        """,
    )
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert (proc.returncode, out, err) == (code, "", line)


# -- 10. more workers than the memory holds -----------------------------------------------


def test_more_workers_than_the_memory_holds_are_refused_with_the_estimate():
    assert WORKER_MEMORY == 300e6
    check_local_workers(80, available=24e9)  # 24.0 GB: exactly 80 fit
    with pytest.raises(ClusterError) as info:
        check_local_workers(256, available=24e9)
    assert str(info.value) == (
        "256 worker processes need about 76.8 GB (about 300 MB "
        "each), and 24.0 GB of memory is available: give at most "
        "80 workers"
    )
    with pytest.raises(ClusterError, match="give at most 1 workers"):
        check_local_workers(2, available=1e6)


def test_the_command_refuses_too_many_workers_before_starting_any(tmp_path, cli):
    import psutil

    if psutil.virtual_memory().available > 256 * WORKER_MEMORY:
        pytest.skip("this machine holds 256 workers")
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("RUNS", "20"))
    start = time.monotonic()
    code, out, err = cli("sweep", study, "--out", tmp_path / "o", "--workers", "256")
    assert time.monotonic() - start < 10
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(
        "agvsmc: error: 256 worker processes need about 76.8 GB (about 300 MB each), and "
    )
    assert not (tmp_path / "o").exists()


def test_a_bad_dask_log_level_is_refused_before_anything(tmp_path, cli, monkeypatch):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.replace("RUNS", "20"))
    monkeypatch.setenv("AGVSMC_DASK_LOG", "loud")
    code, out, err = cli("sweep", study, "--out", tmp_path / "o")
    assert (code, out, err) == (
        2,
        "",
        "agvsmc: error: AGVSMC_DASK_LOG: expected a log level (WARNING, INFO, DEBUG), got 'loud'\n",
    )
    assert not (tmp_path / "o").exists()


def test_a_signal_wrapped_in_another_error_is_still_the_signal():
    """Dask re-raises an interrupted wait as an error of its own: the command looks for the
    Ctrl-C or SIGTERM behind it (the cause, the context, and theirs)."""
    from agvsmc._program import Terminated
    from agvsmc._program import signal_code as _signal_code

    def wrapped(inner, via):
        try:
            try:
                raise inner
            except BaseException as exc:
                if via == "cause":
                    raise RuntimeError("wait failed") from exc
                raise OSError("closed")
        except Exception as outer:  # noqa: BLE001
            return outer

    assert _signal_code(wrapped(KeyboardInterrupt(), "context")) == 130
    assert _signal_code(wrapped(Terminated(), "cause")) == 143
    assert _signal_code(wrapped(ValueError("bad"), "cause")) is None
    looped = RuntimeError("a")
    looped.__context__ = OSError("b")
    looped.__context__.__context__ = looped  # a cycle ends the walk
    assert _signal_code(looped) is None


def test_a_port_out_of_range_is_not_an_address():
    with pytest.raises(ClusterError) as info:
        Cluster("tcp://127.0.0.1:99999", timeout=2.0)
    assert str(info.value) == (
        "--scheduler: 'tcp://127.0.0.1:99999' is not a scheduler "
        "address (port 99999 is out of range (1-65535))"
    )
    for port in ("+80", "\u0668\u0667", " 80"):  # int() would take them
        with pytest.raises(ClusterError) as info:
            Cluster(f"tcp://127.0.0.1:{port}", timeout=2.0)
        assert str(info.value).endswith(f"(port {port!r} is not a number of ASCII digits)")


def test_a_scheduler_that_dies_mid_sweep_is_one_line_keeping_the_cells(tmp_path):
    info = tmp_path / "scheduler.json"
    scheduler = _popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            info,
        ]
    )
    worker = sweep = None
    try:
        _wait(lambda: info.exists() and info.stat().st_size > 0, 60, "the scheduler")
        time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        worker = _popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                "--scheduler-file",
                info,
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
            ]
        )
        study = tmp_path / "s.toml"
        study.write_text(STUDY.replace("RUNS", "200"))
        out = tmp_path / "o"
        sweep = _popen(
            [
                sys.executable,
                "-m",
                "agvsmc",
                "sweep",
                study,
                "--out",
                out,
                "--scheduler",
                address,
                "--quiet",
            ]
        )
        _wait(lambda: _cells_done(out) >= 1 or sweep.poll() is not None, 120, "the first cell")
        assert sweep.poll() is None, sweep.communicate()
        os.killpg(scheduler.pid, signal.SIGKILL)
        outs, err = sweep.communicate(timeout=90)
    finally:
        for proc in (sweep, worker, scheduler):
            if proc is not None:
                _end(proc)
    assert (sweep.returncode, outs, err) == (
        2,
        "",
        f"agvsmc: error: lost the Dask scheduler at {address}; stopped, the finished "
        f"work is kept\n",
    )
    import pandas as pd

    assert len(pd.read_parquet(out / "cells.parquet")) == _cells_done(out) >= 1


def test_a_printed_line_shows_control_characters_escaped(capsys):
    from agvsmc._program import emit as _emit

    _emit("see x\x1b[31mred/sweep.md\tok\nnext \x07line\u2028\n")
    assert capsys.readouterr().out == "see x\\x1b[31mred/sweep.md\tok\nnext \\x07line\\u2028\n"
    _emit("right-to-left \u202e, C1 \x85, DEL \x7f, ok: \u00b0 \u00b1\n")
    assert capsys.readouterr().out == (
        "right-to-left \\u202e, C1 \\x85, DEL \\x7f, ok: \u00b0 \u00b1\n"
    )


def test_importing_the_package_loads_no_numerics():
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, agvsmc; print(sorted(m for m "
            "in ('numpy', 'numba', 'distributed', 'agvsmc.sim') if m in "
            "sys.modules)); print(agvsmc.simulate.__module__)",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (done.returncode, done.stdout, done.stderr) == (0, "[]\nagvsmc.sim.simulate\n", "")


@pytest.mark.parametrize(
    "signum, code, line",
    [(signal.SIGINT, 130, "agvsmc: interrupted\n"), (signal.SIGTERM, 143, "agvsmc: terminated\n")],
)
def test_the_agvsmc_script_answers_a_signal_before_it_imports_agvsmc(tmp_path, signum, code, line):
    """The installed program is a script of its own (scripts/agvsmc): a signal while it
    imports agvsmc, its first import, is one line."""
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "agvsmc"
    installed = Path(sys.executable).parent / "agvsmc"
    assert installed.read_text().splitlines()[1:] == script.read_text().splitlines()[1:]
    proc = _script(
        tmp_path,
        f"""
        import os, runpy, sys, time

        class Stop:
            def find_spec(self, name, path=None, target=None):
                if name == "agvsmc.__main__":
                    os.kill(os.getpid(), {int(signum)})
                    time.sleep(20)
                return None

        sys.meta_path.insert(0, Stop())
        sys.argv = [{str(script)!r}, "--version"]
        runpy.run_path({str(script)!r}, run_name="__main__")
        """,
    )
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert (proc.returncode, out, err) == (code, "", line)


def test_a_sweep_runs_through_the_installed_program(tmp_path):
    """The LocalCluster's worker processes start by "spawn", which runs the program's main
    file again in each: the script must do nothing there."""
    from pathlib import Path

    study = tmp_path / "s.toml"
    study.write_text(
        STUDY.replace("RUNS", "20").replace(
            '"gains.kx" = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]', '"gains.kx" = [0.5, 1.0]'
        )
    )
    proc = _popen(
        [
            Path(sys.executable).parent / "agvsmc",
            "sweep",
            study,
            "--out",
            tmp_path / "o",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    try:
        out, err = proc.communicate(timeout=180)
    finally:
        _end(proc)
    assert (proc.returncode, out, err) == (0, "", "")
    assert len((tmp_path / "o" / "cells.jsonl").read_text().splitlines()) == 2


def test_an_error_raised_while_a_signal_was_handled_is_the_signal(tmp_path):
    """Dask's CommClosedError is an OSError: raised as a Ctrl-C is handled, the command
    ends as interrupted, not as an output error."""
    proc = _script(
        tmp_path,
        """
        import sys
        import agvsmc.cli as cli

        def command(args):
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt:
                raise OSError("connection closed")

        cli._cmd_reaching = command
        sys.argv = ["agvsmc", "reaching", "improved", "--s0", "1"]
        cli.console()
        """,
    )
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        _end(proc)
    assert (proc.returncode, out, err) == (130, "", "agvsmc: interrupted\n")


def test_the_worker_count_is_what_the_client_last_heard_without_a_call():
    from types import SimpleNamespace

    cluster = Cluster.__new__(Cluster)  # (no cluster: the client below has no methods)
    cluster.client = SimpleNamespace(status="running", _scheduler_identity={"n_workers": 3})
    assert cluster._workers() == 3
    cluster.client.status = "closed"
    assert cluster._workers() == -1


def test_the_default_worker_count_fits_the_memory(monkeypatch):
    import psutil

    from agvsmc.studies import cluster as module

    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    monkeypatch.setattr(psutil, "virtual_memory", lambda: SimpleNamespace(available=1.0e9))
    assert module._default_workers(True) == 3  # 1 GB at 300 MB each, not 64
    assert module._default_workers(False) == 64  # threads of this process
    monkeypatch.setattr(psutil, "virtual_memory", lambda: SimpleNamespace(available=1e6))
    assert module._default_workers(True) == 1


def test_a_broken_fetch_is_the_scheduler_lost_only_when_it_no_longer_greets(scheduler, monkeypatch):
    # The scheduler killed while a result is fetched: the fetch fails with Dask's
    # CommClosedError before the client has noticed (CI saw this as "a task failed"),
    # and the dying process may still accept a connection (seen 3 times in 25 under load).
    from distributed.comm.core import CommClosedError

    from agvsmc.studies import cluster as module

    monkeypatch.setattr(module, "_GONE_TIMEOUT", 0.5)
    broken = CommClosedError("in <TCP ConnectionPool.gather>: Stream is closed")

    def cluster(address):
        probe = object.__new__(Cluster)
        probe.address = address
        probe.client = SimpleNamespace(status="running", _scheduler_identity={"n_workers": 1})
        return probe

    with socket.socket() as closed:
        closed.bind(("127.0.0.1", 0))  # bound, never listening: refused
        gone = f"tcp://127.0.0.1:{closed.getsockname()[1]}"
        assert cluster(gone)._scheduler_gone(broken)
        assert not cluster(gone)._scheduler_gone(ValueError("the task's own error"))
    with _server(lambda connection: None) as dying:  # accepts, never greets
        start = time.monotonic()
        assert cluster(dying)._scheduler_gone(broken)
        assert 0.4 <= time.monotonic() - start <= 3.0
    alive = cluster(scheduler[0])
    assert not alive._scheduler_gone(broken)  # it greets: the task's error stands
    alive.client.status = "closed"  # the client has seen it go
    assert alive._scheduler_gone(ValueError("any"))
