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

import functools
import hashlib
import json
import logging
import os
import time
from typing import Any, Callable, Iterable, NamedTuple

import numpy as np

from ..errors import AgvsmcError
from ..sim.results import SimulationResult

__all__ = ["Cluster", "ClusterError", "Chunk", "ChunkResult", "run_chunk", "chunks_of", "assemble",
           "CONNECT_TIMEOUT", "config_key"]

#: Seconds to reach a scheduler, and then to see a worker, before giving up.
CONNECT_TIMEOUT = 5.0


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
    return [Chunk(f"{prefix}-{key}-{lo}-{min(runs, lo + size)}", config, lo,
                  min(runs, lo + size)) for lo in range(0, runs, size)]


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
    res = run_vehicles(cfg, vehicles.poses[part], vehicles.params[part],
                       vehicles.seeds[part], threads=1)
    return ChunkResult(lo, hi, res.metric_table, res.status, res.params, res.x0, res.final)


def assemble(config: dict, parts: list[ChunkResult]) -> SimulationResult:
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

    status = (np.concatenate([p.status for p in parts]) if parts
              else np.empty(0, dtype=np.int64))
    return SimulationResult(t=np.empty(0), data=np.empty((0, 0, len(SERIES))),
                            metric_table=cat("metric_table", len(METRIC_NAMES)),
                            status=status, params=cat("params", 9), x0=cat("x0", 3),
                            final=cat("final", len(STATE_NAMES)), config=config,
                            ensemble=True)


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
        Worker processes of the ``LocalCluster`` (default: one per core), each with one
        thread. Not used with ``scheduler``.
    processes : bool
        ``LocalCluster`` workers in processes (default) or as threads of this process.
    timeout : float
        Seconds to reach the scheduler and then to see a worker.

    Raises
    ------
    ClusterError
        The scheduler cannot be reached within ``timeout`` (the address is named), it has
        no worker, or a worker cannot import agvsmc or runs other sources than this
        process.

    Notes
    -----
    Use as a context manager; :meth:`close` closes the client and a cluster it started.
    """

    def __init__(self, scheduler: str | None = None, *, workers: int | None = None,
                 processes: bool = True, timeout: float = CONNECT_TIMEOUT):
        from distributed import Client, LocalCluster

        self._local = None
        self.client = None
        self.address = scheduler
        #: Whether the workers are this machine's LocalCluster (sharing its numba cache).
        self.is_local = scheduler is None
        try:
            if scheduler is None:
                n = workers if workers is not None else (os.cpu_count() or 1)
                if not isinstance(n, int) or n < 1:
                    raise ClusterError(f"workers must be a positive integer, got {workers!r}")
                self._local = LocalCluster(n_workers=n, threads_per_worker=1,
                                           processes=processes, dashboard_address=":0",
                                           silence_logs=logging.ERROR)
                self.address = self._local.scheduler_address
                self.client = Client(self._local, timeout=timeout)
            else:
                self.client = self._connect(Client, scheduler, timeout)
            self._check_workers(timeout)
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _connect(Client, address: str, timeout: float):
        if not isinstance(address, str) or not address.strip():
            raise ClusterError(f"--scheduler: expected tcp://HOST:PORT, got {address!r}")
        start = time.monotonic()
        try:
            return Client(address, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(
                f"cannot reach the Dask scheduler at {address} (gave up after "
                f"{time.monotonic() - start:.0f} s: {_first_line(exc)})") from None
        except (ValueError, TypeError) as exc:
            raise ClusterError(f"--scheduler: {address!r} is not a scheduler address "
                               f"({_first_line(exc)})") from None

    def _check_workers(self, timeout: float) -> None:
        try:
            self.client.wait_for_workers(1, timeout=timeout)
        except (TimeoutError, OSError):
            raise ClusterError(f"the Dask scheduler at {self.address} has no worker (none "
                               f"joined within {timeout:g} s)") from None
        from .. import __version__, _jit

        mine = {"version": __version__, "sources": _jit._source_hash()}
        for worker, found in sorted(self.client.run(_probe_function()).items()):
            if "error" in found:
                raise ClusterError(f"the Dask worker {worker} cannot import agvsmc "
                                   f"({_first_line(found['error'])}); install agvsmc "
                                   f"{__version__} there")
            if found != mine:
                raise ClusterError(
                    f"the Dask worker {worker} runs agvsmc {found['version']} (sources "
                    f"{found['sources']}), this is {__version__} (sources "
                    f"{mine['sources']}); install the same agvsmc on every worker")

    @property
    def threads(self) -> int:
        """Worker threads of the cluster now."""
        return max(1, sum(w.get("nthreads", 1) for w in
                          self.client.scheduler_info(n_workers=-1)["workers"].values()))

    def map(self, chunks: Iterable[Chunk], on_result: Callable[[Chunk, ChunkResult], None],
            *, window: int | None = None, name: Callable[[Chunk], str] | None = None) -> None:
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
            A task failed on its worker (or its workers kept dying).
        """
        from distributed import as_completed

        todo = iter(chunks)
        window = window or 4 * self.threads
        running = {}

        def submit():
            chunk = next(todo, None)
            if chunk is None:
                return None
            future = self.client.submit(run_chunk, chunk.config, chunk.lo, chunk.hi,
                                        key=chunk.key)
            running[future] = chunk
            return future

        while len(running) < window and submit() is not None:
            pass
        pending = as_completed(list(running))
        try:
            for future in pending:
                chunk = running.pop(future)
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - the task's error, named
                    whose = f"{name(chunk)}: " if name is not None else ""
                    raise ClusterError(f"{whose}a task of vehicles {chunk.lo}-{chunk.hi - 1} "
                                       f"failed: {_first_line(exc)}") from None
                finally:
                    future.release()
                on_result(chunk, result)
                while len(running) < window and (new := submit()) is not None:
                    pending.add(new)
        finally:
            for future in list(running):
                future.cancel()
            running.clear()

    def montecarlos(self, configs: Iterable[tuple[Any, dict]], *, chunk: int,
                    on_done: Callable[[Any, SimulationResult], None],
                    on_chunk: Callable[[int], None] | None = None,
                    name: Callable[[Any], str] | None = None) -> None:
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
            A task failed on its worker.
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

        self.map(tasks(), on_result,
                 name=None if name is None else (lambda c: name(owner[c.key][1])))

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
