"""Monte Carlo vehicles in chunks on a Dask cluster: the engine of sweeps and tuning.

A task runs vehicles ``lo:hi`` of one configuration's Monte Carlo with the compiled batch
engine (:func:`agvsmc.sim.run_vehicles`, one thread), on vehicles drawn by
:func:`agvsmc.sim.draw_vehicles`: vehicle ``i`` is the same whichever chunk it falls in,
so the rows do not depend on the chunk size, the number of workers or the order in which
tasks complete. Tasks are pure and keyed by what they compute: a task lost with a killed
worker is run again by the scheduler, and its result is taken once.

:class:`Cluster` opens a ``LocalCluster`` (one single-threaded worker process per core) or
connects to a scheduler, and checks that the workers run this agvsmc before any work.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import logging
import math
import os
import queue
import signal
import socket
import struct
import time
from typing import Any, Callable, Iterable, NamedTuple

import numpy as np

from .._extras import DASK_LOG
from ..errors import AgvsmcError
from ..validation import echo
from ..sim.results import EnsembleResult, SimulationResult

__all__ = [
    "Cluster",
    "ClusterError",
    "Chunk",
    "ChunkResult",
    "run_chunk",
    "chunks_of",
    "assemble",
    "CONNECT_TIMEOUT",
    "NO_WORKERS_TIMEOUT",
    "WORKER_MEMORY",
    "config_key",
    "check_local_workers",
    "check_cluster",
    "dask_log_level",
    "DASK_LOG",
]

#: Seconds, in all, to reach a scheduler, read its Dask greeting, register with it, see a
#: worker and check the workers' agvsmc: one deadline for every stage.
CONNECT_TIMEOUT = 10.0

#: Seconds without a worker, while tasks wait, before a study stops (the finished cells
#: and trials are kept).
NO_WORKERS_TIMEOUT = 60.0

#: Memory of one LocalCluster worker process, bytes: measured 240 MB resident after a
#: sweep's chunks (the interpreter, numpy, numba, Dask and one controller's compiled batch
#: engine), about 280 MB with several controllers' engines.
WORKER_MEMORY = 300e6

#: Seconds between checks of a running map (a finished task, the workers, the scheduler).
_POLL = 0.5

#: Longest greeting a scheduler sends (its handshake is a few hundred bytes).
_GONE_TIMEOUT = 2.0  # s, for the scheduler's greeting after a broken fetch
_MAX_GREETING = 1 << 16


def dask_log_level() -> int:
    """The level of Dask's log messages to let through (:data:`DASK_LOG`; default none),
    set here on the loggers of Dask and its event loop (tornado, asyncio).

    Raises
    ------
    ClusterError
        :data:`DASK_LOG` is not a level name.
    """
    given = os.environ.get(DASK_LOG, "")
    name = given.strip().upper()
    level = logging.getLevelName(name) if name else logging.CRITICAL + 1
    if not isinstance(level, int):
        raise ClusterError(
            f"{DASK_LOG}: expected a log level (WARNING, INFO, DEBUG), got {echo(given)}"
        )
    import distributed  # noqa: F401 - it configures its loggers when first imported

    for name in list(logging.root.manager.loggerDict):  # the children have levels of their own
        if name.split(".", 1)[0] in ("distributed", "tornado", "asyncio"):
            logging.getLogger(name).setLevel(level)
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(level)
    return level


def check_cluster(
    scheduler: str | None = None,
    *,
    workers: int | None = None,
    no_workers_timeout: float = NO_WORKERS_TIMEOUT,
) -> float:
    """The checks of :class:`Cluster`'s options that need no cluster, before one starts.

    Parameters
    ----------
    scheduler : str or None
        A scheduler's address, or None for a LocalCluster.
    workers : int or None
        Worker processes of the LocalCluster, 1 to 256.
    no_workers_timeout : float
        Seconds, in (0, 1e9).

    Returns
    -------
    float
        ``no_workers_timeout``.

    Raises
    ------
    ClusterError
        Naming the option.
    """
    if scheduler is not None and workers is not None:
        raise ClusterError("workers: the workers of a scheduler are the cluster's own")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256
    ):
        raise ClusterError(f"workers must be an integer in [1, 256], got {echo(workers)}")
    return _seconds("no_workers_timeout", no_workers_timeout)


class ClusterError(AgvsmcError):
    """The cluster cannot be reached, has no usable workers, or a task failed there."""


class Chunk(NamedTuple):
    """Vehicles ``lo:hi`` of the Monte Carlo of ``config`` (:meth:`RunConfig.as_dict`)."""

    key: str
    config: dict
    lo: int
    hi: int


class ChunkResult(NamedTuple):
    """What a chunk's vehicles gave: per vehicle the metrics (:data:`METRIC_NAMES`), the
    status, true parameters, initial pose and final state."""

    lo: int
    hi: int
    metric_table: np.ndarray
    status: np.ndarray
    params: np.ndarray
    x0: np.ndarray
    final: np.ndarray


def config_key(config: dict) -> str:
    """A short hash of a configuration dict (the identity of its Monte Carlo).

    Parameters
    ----------
    config : dict
        A configuration (:meth:`RunConfig.as_dict`).
    """
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def chunks_of(config: dict, runs: int, size: int, *, prefix: str = "agvsmc") -> list[Chunk]:
    """The chunks of ``size`` vehicles (the last may be smaller) of a Monte Carlo.

    Parameters
    ----------
    config : dict
        The Monte Carlo (:meth:`RunConfig.as_dict`).
    runs : int
        Its vehicles.
    size : int
        Vehicles per chunk.
    prefix : str
        Start of the task keys.
    """
    key = config_key(config)
    return [
        Chunk(f"{prefix}-{key}-{lo}-{min(runs, lo + size)}", config, lo, min(runs, lo + size))
        for lo in range(0, runs, size)
    ]


@functools.lru_cache(maxsize=4)
def _prepared(text: str):
    """The configuration and its vehicles, once per worker and Monte Carlo."""
    from ..sim import RunConfig, draw_vehicles

    config = RunConfig.from_dict(json.loads(text))
    return config, draw_vehicles(config)


def run_chunk(config: dict, lo: int, hi: int) -> ChunkResult:
    """Run vehicles ``lo:hi`` of the Monte Carlo of ``config`` (the task of a worker).

    Parameters
    ----------
    config : dict
        :meth:`agvsmc.sim.RunConfig.as_dict` of the Monte Carlo (its ``runs`` and
        ``seed`` draw the vehicles).
    lo, hi : int
        The vehicles, ``0 <= lo < hi <= runs``.

    Returns
    -------
    ChunkResult
    """
    from ..sim import run_vehicles

    cfg, vehicles = _prepared(json.dumps(config, sort_keys=True))
    part = slice(lo, hi)
    res = run_vehicles(
        cfg, vehicles.poses[part], vehicles.params[part], vehicles.seeds[part], threads=1
    )
    return ChunkResult(lo, hi, res.metric_table, res.status, res.params, res.x0, res.final)


def assemble(config: dict, parts: list[ChunkResult]) -> EnsembleResult:
    """One Monte Carlo's result from its chunks (in vehicle order; no series recorded).

    Parameters
    ----------
    config : dict
        The Monte Carlo's configuration.
    parts : list of ChunkResult
        Its chunks, in any order.

    Returns
    -------
    SimulationResult
    """
    from ..plant.vehicle import STATE_NAMES
    from ..sim.loop import SERIES
    from ..sim.metrics import METRIC_NAMES

    parts = sorted(parts, key=lambda p: p.lo)

    def cat(name, width):
        arrays = [getattr(p, name) for p in parts]
        return np.concatenate(arrays) if arrays else np.empty((0, width))

    status = np.concatenate([p.status for p in parts]) if parts else np.empty(0, dtype=np.int64)
    return EnsembleResult(
        t=np.empty(0),
        data=np.empty((0, 0, len(SERIES))),
        metric_table=cat("metric_table", len(METRIC_NAMES)),
        status=status,
        params=cat("params", 9),
        x0=cat("x0", 3),
        final=cat("final", len(STATE_NAMES)),
        config=config,
    )


def _probe_function():
    """A function that reports, on a worker, which agvsmc it runs. Defined in a closure so
    that it is sent by value: a worker without agvsmc can still run it."""

    def probe():
        try:
            import agvsmc
            from agvsmc import _jit

            return {"version": agvsmc.__version__, "sources": _jit._source_hash()}
        except BaseException as exc:  # noqa: BLE001 - reported, not raised
            return {"error": f"{type(exc).__name__}: {exc}"}

    return probe


class Cluster:
    """A Dask cluster to run chunks on: a ``LocalCluster`` by default, or an existing
    scheduler.

    Parameters
    ----------
    scheduler : str, optional
        The address of a running scheduler (``tcp://HOST:PORT``). Default: start a
        ``LocalCluster`` on this machine.
    workers : int, optional
        Worker processes of the ``LocalCluster`` (default: one per core, as many as the
        memory holds), each with one thread; at most as many as the available memory holds at
        :data:`WORKER_MEMORY` each (:func:`check_local_workers`). Not used with
        ``scheduler``.
    processes : bool
        ``LocalCluster`` workers in processes (default) or as threads of this process.
    timeout : float
        Seconds, in all, to reach the scheduler, read its greeting, see a worker and check
        the workers (:data:`CONNECT_TIMEOUT`).
    no_workers_timeout : float
        Seconds with no worker while tasks wait before :meth:`map` gives up
        (:data:`NO_WORKERS_TIMEOUT`).
    log_level : int
        The level of Dask's own log messages that the ``LocalCluster``'s workers print
        (default: none; ``logging.WARNING`` shows Dask's usual messages).

    Raises
    ------
    ClusterError
        The scheduler cannot be reached within ``timeout`` (the address is named), is not
        a Dask scheduler, has no worker, or a worker cannot import agvsmc or runs other
        sources than this process; more ``workers`` than the memory holds.

    Notes
    -----
    Use as a context manager; :meth:`close` closes the client and a cluster it started.
    The ``LocalCluster``'s processes start with SIGINT and SIGTERM blocked: a Ctrl-C at the
    terminal reaches this process alone, which stops the work and closes them.
    """

    def __init__(
        self,
        scheduler: str | None = None,
        *,
        workers: int | None = None,
        processes: bool = True,
        timeout: float = CONNECT_TIMEOUT,
        no_workers_timeout: float = NO_WORKERS_TIMEOUT,
        log_level: int = logging.CRITICAL + 1,
    ):
        from .._extras import check

        check(("dask", "distributed"), "a Dask cluster")
        from distributed import Client, LocalCluster

        self._local = None
        self.client = None
        self.address = scheduler
        self.no_workers_timeout = check_cluster(
            scheduler, workers=workers, no_workers_timeout=no_workers_timeout
        )
        timeout = _seconds("timeout", timeout)
        #: Whether the workers are this machine's LocalCluster (sharing its numba cache).
        self.is_local = scheduler is None
        deadline = time.monotonic() + timeout
        try:
            if scheduler is None:
                n = workers if workers is not None else _default_workers(processes)
                if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                    raise ClusterError(f"workers must be a positive integer, got {workers!r}")
                if processes:
                    check_local_workers(n)
                with _signals_blocked(processes):  # Dask's thread and processes inherit it
                    self._local = LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=processes,
                        dashboard_address=":0",
                        silence_logs=log_level,
                    )
                    self.address = self._local.scheduler_address
                    self.client = Client(self._local, timeout=timeout)
                deadline = time.monotonic() + timeout  # from a started cluster
            else:
                self.client = self._connect(Client, scheduler, deadline)
            self._check_workers(deadline, timeout)
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _connect(Client, address: str, deadline: float):
        if not isinstance(address, str) or not address.strip():
            raise ClusterError(f"--scheduler: expected tcp://HOST:PORT, got {echo(address)}")
        start = time.monotonic()
        try:
            _check_greeting(address, deadline)
            with _signals_blocked():  # the client's loop thread leaves the signals to this one
                return Client(address, timeout=max(0.1, deadline - time.monotonic()))
        except (OSError, TimeoutError) as exc:
            raise ClusterError(
                f"cannot reach the Dask scheduler at {echo(address, quote=False)} (gave up "
                f"after {time.monotonic() - start:.0f} s: {_first_line(exc)})"
            ) from None
        except (ValueError, TypeError) as exc:
            raise ClusterError(
                f"--scheduler: {echo(address)} is not a scheduler address ({_first_line(exc)})"
            ) from None

    def _check_workers(self, deadline: float, timeout: float) -> None:
        assert self.client is not None  # (__init__ has just connected it)
        try:
            self.client.wait_for_workers(1, timeout=max(0.1, deadline - time.monotonic()))
        except (TimeoutError, OSError):
            if self._workers() < 0:
                raise ClusterError(
                    f"lost the Dask scheduler at {self.address} while "
                    f"waiting for a worker; nothing was run"
                ) from None
            raise ClusterError(
                f"the Dask scheduler at {self.address} has no worker (none "
                f"joined within {timeout:g} s)"
            ) from None
        from .. import __version__, _jit

        mine = {"version": __version__, "sources": _jit._source_hash()}
        try:  # Client.run passes callback_timeout on to its sync(): the same deadline
            found_all = self.client.run(
                _probe_function(), callback_timeout=max(0.1, deadline - time.monotonic())
            )
        except (TimeoutError, OSError):
            raise ClusterError(
                f"the Dask workers of {self.address} did not answer within {timeout:g} s"
            ) from None
        for worker, found in sorted(found_all.items()):
            if "error" in found:
                raise ClusterError(
                    f"the Dask worker {worker} cannot import agvsmc "
                    f"({_first_line(found['error'])}); install agvsmc "
                    f"{__version__} there"
                )
            if found != mine:
                raise ClusterError(
                    f"the Dask worker {worker} runs agvsmc {found['version']} (sources "
                    f"{found['sources']}), this is {__version__} (sources "
                    f"{mine['sources']}); install the same agvsmc on every worker"
                )

    def _workers(self) -> int:
        """Workers the scheduler has now, as the client last heard (it asks every 2 s; no
        call here, which a wedged scheduler could hold), or -1 when the client has lost
        the scheduler."""
        if self.client is None or self.client.status != "running":
            return -1
        identity = getattr(self.client, "_scheduler_identity", None) or {}
        count = identity.get("n_workers")
        return int(count) if isinstance(count, int) else len(identity.get("workers", {}))

    @property
    def threads(self) -> int:
        """Worker threads of the cluster now."""
        assert self.client is not None  # (an open cluster)
        return max(
            1,
            sum(
                w.get("nthreads", 1)
                for w in self.client.scheduler_info(n_workers=-1)["workers"].values()
            ),
        )

    def map(
        self,
        chunks: Iterable[Chunk],
        on_result: Callable[[Chunk, ChunkResult], None],
        *,
        window: int | None = None,
        name: Callable[[Chunk], str] | None = None,
    ) -> None:
        """Run ``chunks`` on the cluster, at most ``window`` in flight (default four per
        worker thread), calling ``on_result(chunk, result)`` here as each completes.

        Parameters
        ----------
        chunks : iterable of Chunk
            The tasks.
        on_result : callable
            Called as ``on_result(chunk, result)`` in this thread.
        window : int, optional
            Tasks in flight at most.
        name : callable, optional
            ``name(chunk)``: what the chunk belongs to (``"cell 3 (gains.kx = 2)"``), to
            begin the error of a failed task.

        Raises
        ------
        ClusterError
            A task failed on its worker (or its workers kept dying), or the cluster had no
            worker for :attr:`no_workers_timeout` s.
        """
        todo = iter(chunks)
        window = window or 4 * self.threads
        running: dict = {}
        ready: queue.Queue = queue.Queue()  # futures as they finish (Dask's callback thread)

        def submit() -> bool:
            chunk = next(todo, None)
            if chunk is None:
                return False
            assert self.client is not None  # (an open cluster)
            future = self.client.submit(run_chunk, chunk.config, chunk.lo, chunk.hi, key=chunk.key)
            running[future] = chunk
            future.add_done_callback(ready.put)
            return True

        while len(running) < window and submit():
            pass
        alone_since = None  # when the cluster was last seen with no worker
        try:
            while running:
                try:
                    future = ready.get(timeout=_POLL)
                except queue.Empty:
                    alone_since = self._watch(alone_since)
                    continue
                chunk = running.pop(future, None)
                if chunk is None:
                    continue
                try:
                    result, alone_since = self._result(future, alone_since)
                except ClusterError:  # no workers while it was fetched
                    raise
                except Exception as exc:  # noqa: BLE001 - the task's error, named
                    if self._scheduler_gone(exc):  # not the task's error
                        raise self._lost() from None
                    whose = f"{name(chunk)}: " if name is not None else ""
                    raise ClusterError(
                        f"{whose}a task of vehicles {chunk.lo}-{chunk.hi - 1} "
                        f"failed: {_first_line(exc)}"
                    ) from None
                finally:
                    future.release()
                on_result(chunk, result)
                while len(running) < window and submit():
                    pass
        finally:
            for future in list(running):
                future.cancel()
            running.clear()

    def _scheduler_gone(self, exc: BaseException) -> bool:
        """Whether ``exc``, raised fetching a result, means the scheduler is gone: the
        client has seen it go, or ``exc`` is a broken connection (Dask's
        ``CommClosedError`` is an ``OSError``; the client may not have noticed yet) and the
        scheduler no longer greets a new connection within :data:`_GONE_TIMEOUT` s (a
        process being killed can still accept one: its listening socket outlives the
        connection that broke)."""
        if self._workers() < 0:
            return True
        if not isinstance(exc, OSError):
            return False
        assert self.address is not None  # (the scheduler's, once __init__ has started)
        try:
            _check_greeting(self.address, time.monotonic() + _GONE_TIMEOUT)
        except (OSError, TimeoutError, ValueError, ClusterError):
            return True
        return self._workers() < 0

    def _lost(self) -> ClusterError:
        return ClusterError(
            f"lost the Dask scheduler at {self.address}; stopped, the finished work is kept"
        )

    def _result(self, future, alone_since: float | None):
        """The result of a finished task, watching the workers while it is fetched: a
        worker can die between finishing a task and sending its result, and the task then
        runs again (Dask's "Couldn't gather ... rescheduling"), perhaps on no worker."""
        while True:
            try:  # (a timeout cancels the fetch under way: not every poll, then)
                return future.result(timeout=max(_POLL, self.no_workers_timeout)), alone_since
            except TimeoutError:
                if future.status in ("error", "cancelled"):
                    raise
                alone_since = self._watch(alone_since)

    def _watch(self, alone_since: float | None) -> float | None:
        """Check, while tasks wait, that the cluster has workers; give up after
        :attr:`no_workers_timeout` s without any."""
        workers = self._workers()
        if workers > 0:
            return None
        now = time.monotonic()
        if alone_since is None:
            return now
        if now - alone_since >= self.no_workers_timeout:
            if workers < 0:
                raise self._lost()
            raise ClusterError(
                f"no Dask workers for {self.no_workers_timeout:g} s (the "
                f"scheduler has none: {self.address}); stopped, the finished "
                f"work is kept"
            )
        return alone_since

    def montecarlos(
        self,
        configs: Iterable[tuple[Any, dict]],
        *,
        chunk: int,
        on_done: Callable[[Any, SimulationResult], None],
        on_chunk: Callable[[int], None] | None = None,
        name: Callable[[Any], str] | None = None,
    ) -> None:
        """Run the Monte Carlos of ``configs`` in chunks of vehicles, calling
        ``on_done(tag, result)`` here as each one completes (its vehicles in order, each
        chunk's result taken once, whichever workers ran them).

        Parameters
        ----------
        configs : iterable of (tag, dict)
            A tag of the caller's and :meth:`RunConfig.as_dict` of each Monte Carlo (its
            ``runs`` and ``seed`` draw the vehicles).
        chunk : int
            Vehicles per task (the results do not depend on it).
        on_done : callable
            ``on_done(tag, result)`` with a :class:`~agvsmc.sim.SimulationResult` (no
            series recorded).
        on_chunk : callable, optional
            ``on_chunk(vehicles)`` as each chunk completes (after ``on_done`` for the
            chunk that completes a Monte Carlo).
        name : callable, optional
            ``name(tag)``: the Monte Carlo as the error of a failed task names it.

        Raises
        ------
        ClusterError
            A task failed on its worker, or the cluster had no worker for
            :attr:`no_workers_timeout` s.
        """
        owner: dict[str, tuple] = {}
        parts: dict[int, list[ChunkResult]] = {}

        def tasks():
            for j, (tag, config) in enumerate(configs):
                for c in chunks_of(config, config["runs"], chunk, prefix=f"agvsmc-{j}"):
                    owner[c.key] = (j, tag, config["runs"])
                    yield c

        def on_result(c: Chunk, result: ChunkResult) -> None:
            j, tag, runs = owner[c.key]
            got = parts.setdefault(j, [])
            if any(p.lo == result.lo for p in got):  # a task's result is taken once
                return
            got.append(result)
            if sum(p.hi - p.lo for p in got) == runs:
                on_done(tag, assemble(c.config, parts.pop(j)))
            if on_chunk is not None:  # after on_done: a completed Monte Carlo is counted
                on_chunk(result.hi - result.lo)

        self.map(
            tasks(), on_result, name=None if name is None else (lambda c: name(owner[c.key][1]))
        )

    def close(self) -> None:
        """Close the client, and the ``LocalCluster`` if this started one."""
        client, local = self.client, self._local
        self.client = self._local = None
        for thing in (client, local):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # noqa: BLE001 - closing is best effort
                    pass

    def __enter__(self) -> "Cluster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _first_line(exc) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def check_local_workers(workers: int, available: float | None = None) -> None:
    """Refuse more ``LocalCluster`` worker processes than the memory holds.

    Parameters
    ----------
    workers : int
        Worker processes asked for.
    available : float, optional
        Bytes of memory available (default: this machine's, as ``psutil`` reports it).

    Raises
    ------
    ClusterError
        ``workers`` times :data:`WORKER_MEMORY` is more than ``available``; the message
        gives the estimate and the most workers that fit.
    """
    if available is None:
        import psutil

        available = float(psutil.virtual_memory().available)
    need = workers * WORKER_MEMORY
    if need > available:
        fit = max(1, int(available // WORKER_MEMORY))
        raise ClusterError(
            f"{workers} worker processes need about {need / 1e9:.1f} GB (about "
            f"{WORKER_MEMORY / 1e6:.0f} MB each), and {available / 1e9:.1f} GB of memory is "
            f"available: give at most {fit} workers"
        )


def _default_workers(processes: bool) -> int:
    """One worker per core, as many as the available memory holds (at least one)."""
    n = os.cpu_count() or 1
    if processes:
        import psutil

        n = min(n, max(1, int(psutil.virtual_memory().available // WORKER_MEMORY)))
    return n


def _seconds(name: str, value) -> float:
    try:
        seconds = float(value)
    except (TypeError, ValueError):
        seconds = math.nan
    if isinstance(value, bool) or not (0 < seconds < 1e9):
        raise ClusterError(f"{name} must be a number of seconds in (0, 1e9), got {echo(value)}")
    return seconds


@contextlib.contextmanager
def _signals_blocked(processes: bool = False):
    """SIGINT and SIGTERM blocked in this thread (and in the threads and processes it
    starts), when it is the main thread: Dask's loop thread and the LocalCluster's
    processes inherit the mask, so a Ctrl-C at the terminal, or a SIGTERM to the process
    group, is this process's alone; it stops the work and closes the workers (Dask stops
    them through a queue, and kills them after a few seconds, with SIGKILL)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if processes:
        from multiprocessing import resource_tracker

        # started here first: started by a thread of Dask's, it would unblock SIGINT in
        # that thread (it blocks, then unblocks, SIGINT and SIGTERM around its own start)
        resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _read_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = bytearray()
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        part = sock.recv(n - len(data))
        if not part:
            raise EOFError(bytes(data))
        data += part
    return bytes(data)


def _check_greeting(address: str, deadline: float) -> None:
    """Connect to the scheduler at ``address`` and read the greeting that a Dask server
    sends first on a TCP connection (its comm handshake: an 8-byte length, a frame count
    and lengths, msgpack frames naming its ``pickle-protocol``), all before ``deadline``.
    Other protocols (``tls://``, ...) are left to Dask's own connect.

    Raises
    ------
    OSError, TimeoutError
        The address cannot be reached by ``deadline``.
    ClusterError
        It accepts connections but is not a Dask scheduler (or sends nothing by then).
    ValueError
        ``address`` is not an address.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address)
    if scheme != "tcp":
        return
    host, port = parse_host_port(location)
    text = location.rsplit(":", 1)[-1]
    if not (text.isascii() and text.isdigit()):
        raise ValueError(f"port {echo(text)} is not a number of ASCII digits")
    if not 0 < int(port) < 65536:
        raise ValueError(f"port {port} is out of range (1-65535)")
    shown = echo(address, quote=False)
    start = time.monotonic()
    left = deadline - time.monotonic()
    with socket.create_connection((host, port), timeout=max(0.1, left)) as sock:
        try:
            head = _read_exactly(sock, 8, deadline)
            (size,) = struct.unpack("<Q", head)
            if not 16 <= size <= _MAX_GREETING:
                raise EOFError(head + sock.recv(72))
            body = _read_exactly(sock, size, deadline)
        except TimeoutError:
            raise ClusterError(
                f"{shown} is not a Dask scheduler: it accepted the connection and sent "
                f"nothing within {time.monotonic() - start:.0f} s"
            ) from None
        except EOFError as exc:
            got = exc.args[0] if exc.args else b""
            said = (
                f"it answered {echo(got[:80].decode('latin-1'))}"
                if got
                else "it closed the connection without a greeting"
            )
            raise ClusterError(f"{shown} is not a Dask scheduler: {said}") from None
    (frames,) = struct.unpack_from("<Q", body)
    if not 1 <= frames <= 64 or 8 * (1 + frames) > size or b"pickle-protocol" not in body:
        raise ClusterError(
            f"{shown} is not a Dask scheduler: it answered {echo(body[:80].decode('latin-1'))}"
        )
