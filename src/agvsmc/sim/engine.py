"""Running a configuration: one vehicle in Python, many in the batch engine.

:func:`run_single` simulates one vehicle with the Python closed loop
(:func:`agvsmc.sim.loop.run_vehicle`), recording every sample. :func:`run_vehicles`
simulates many, each with its own true parameters, initial pose and seed, with the
compiled closed loop (:func:`agvsmc.sim.loop.run_chunk`) on a pool of threads (the
compiled code releases the GIL), block by block; Ctrl-C stops the running vehicles within
:data:`~agvsmc.sim.loop.STOP_EVERY` samples.
Both return a :class:`~agvsmc.sim.results.SimulationResult`.
"""

from __future__ import annotations

import math

import os
import queue
import threading
from typing import Any, Callable

import numpy as np

from .. import _jit
from ..errors import NumericalError, ParameterError
from ..paths.base import NO_HEADING, REF_WIDTH, is_setpoint, reference_row, sample_reference
from ..plant.discrete import DiscretePlant, quadrature_nodes
from ..plant.effects import EffectsSpec
from ..plant.slip import vehicle_floors
from ..plant.vehicle import STATE_NAMES, State
from .config import RunConfig
from ..sensing.estimator_design import design_estimator, placeholder_design
from ..sensing.estimator_kernel import estimator_memory_lists
from ..sensing.sensors import SensorSpec, fix_slots
from .loop import CONTROL_NON_FINITE, OK, SERIES, LoopSpec, Truth, loop_for
from .metrics import METRIC_NAMES, N_ACC, metrics_result
from .results import EnsembleResult, RunResult

__all__ = ["DivergenceError", "run_single", "run_vehicles", "batch_engine_ready", "DEFAULT_BLOCK"]

#: Vehicles per block of work in the batch engine (runs differ in cost -- a vehicle that
#: saturates or fails -- so blocks are handed out dynamically).
DEFAULT_BLOCK = 16


class DivergenceError(NumericalError):
    """The closed loop diverged: the state or the controller's voltages became non-finite."""


def _spec(config: RunConfig, decimate: int) -> LoopSpec:
    noise = config.noise
    dist = config.disturbance
    noisy = noise.any or dist.kind == "random" or config.sensors.noisy or config.effects.overrun > 0
    return LoopSpec(
        n=config.samples,
        T=config.dt,
        u_max=config.vehicle.u_max,
        has_position=not is_setpoint(config.reference),
        decimate=decimate,
        load_kind=dist.code,
        load_amplitude=float(dist.amplitude),
        load_frequency=float(dist.frequency),
        voltage_noise=float(noise.voltage),
        state_noise=tuple(float(v) for v in noise.state_std()),
        noisy=bool(noisy),
        sensors=SensorSpec.of(config.sensors, config.dt),
        route_end=float(config.route_end or 0.0),
        effects=EffectsSpec.of(config.effects),
        current_max=float((config.plant or config.vehicle).current_max or math.inf),
        speed_max=float((config.plant or config.vehicle).wheel_speed_max),
    )


def _split_holds(config: RunConfig) -> tuple[float, float]:
    """The two parts of the hold with a fractional input delay ``f``: ``f T`` and
    ``(1 - f) T`` (the whole hold twice without one)."""
    f = config.effects.delay_fraction
    dt = config.dt
    return (f * dt, dt - f * dt) if f > 0.0 else (dt, dt)


def _estimator(config: RunConfig, *, array_nodes: bool):
    """The estimator's design (a placeholder of the same type with exact sensors: the
    compiled loop is typed once) and the slots of fixes in flight."""
    sensors = config.sensors
    if sensors.exact:
        design = placeholder_design(config.vehicle, config.rate_hz)
    else:
        design = design_estimator(sensors, config.vehicle, config.rate_hz, config.estimator)
    if array_nodes:  # an array: the compiled loop's type does not depend on the rate
        design = design._replace(
            plant=design.plant._replace(nodes=np.array(design.plant.nodes, dtype=float))
        )
    spec = SensorSpec.of(sensors, config.dt)
    return design, fix_slots(spec)


def _reference_grid(config: RunConfig, t: np.ndarray, vectorized: bool) -> np.ndarray:
    """The reference at the samples, shape ``(n + 1, REF_WIDTH)`` (zeros for a setpoint)."""
    if is_setpoint(config.reference):
        return np.tile(np.array(_SETPOINT_ROW), (t.size, 1))
    return sample_reference(config.reference, t, vectorized=vectorized)


class _Rows:
    """The reference at sample ``k`` (time ``k dt``) as a checked list of Python floats,
    computed when the loop reads it."""

    __slots__ = ("_reference", "_dt")

    def __init__(self, reference, dt: float):
        self._reference, self._dt = reference, dt

    def __getitem__(self, k: int) -> list:
        return reference_row(self._reference, k * self._dt)


#: The reference row of a setpoint (not read by the controller).
_SETPOINT_ROW = (0.0,) * (REF_WIDTH - len(NO_HEADING)) + NO_HEADING


class _Zeros:
    __slots__ = ()

    def __getitem__(self, k: int) -> list:
        return list(_SETPOINT_ROW)


_ZERO_ROWS = _Zeros()


def _show(state) -> str:
    return ", ".join(f"{n}={x:.6g}" for n, x in zip(STATE_NAMES, state))


def run_single(config: RunConfig) -> RunResult:
    """Simulate one vehicle (``config.plant``, or the nominal one) from rest at ``x0``.

    Parameters
    ----------
    config : RunConfig
        With ``runs == 1``.

    Returns
    -------
    SimulationResult
        Every sample recorded.

    Raises
    ------
    ParameterError
        A reference not finite at a sample time.
    DivergenceError
        The state, or the controller's voltages, became non-finite (message: time, state).
    NumericalError
        The controller cannot be evaluated at the initial state.
    """
    if config.runs != 1:
        raise ParameterError(f"run_single: runs must be 1, got {config.runs}")
    ctrl = config.build_controller()
    n, dt = config.samples, config.dt
    t_grid = np.arange(n + 1) * dt
    # sampled at each step as the controller object samples it, so that a loop over its
    # step() reproduces this run bit for bit (and no grid of the reference is held)
    ref: _Rows | _Zeros
    if is_setpoint(config.reference):
        ref = _ZERO_ROWS
    else:
        if callable(getattr(config.reference, "evaluate", None)):
            sample_reference(config.reference, t_grid)  # fails fast, before the run
        ref = _Rows(config.reference, dt)
    true = config.plant or config.vehicle
    design_plant = getattr(ctrl, "design_plant", None)
    if config.plant is None and design_plant is not None:
        plant = design_plant  # the same nominal model, already discretised
    else:
        plant = DiscretePlant.from_params(true, dt)
    spec = _spec(config, 1)
    X0, Y0, th0 = config.pose
    series = np.zeros((n + 1, len(SERIES)))
    acc = [0.0] * N_ACC
    state0 = State(X0, Y0, th0, 0.0, 0.0, 0.0, 0.0)
    run_vehicle = loop_for(type(ctrl), compiled=False, kernel=ctrl.kernel_step).run_vehicle
    estimator, slots = _estimator(config, array_nodes=False)
    truth = Truth.of(true)
    first, rest = (DiscretePlant.from_params(true, h) for h in _split_holds(config))
    nodes = tuple(plant.nodes)  # run_vehicle's nodes: the hold's, then its two parts'
    n_first = 0
    if config.effects.delay_fraction > 0.0:
        n_first = len(first.nodes)
        nodes += tuple(first.nodes) + tuple(rest.nodes)
    saved = np.random.get_state() if spec.noisy else None
    try:
        res = run_vehicle(
            spec,
            ctrl.design,
            ctrl.initial_memory(),
            plant,
            truth,
            state0,
            ref,
            config.seed,
            series,
            acc,
            np.zeros(1, dtype=np.int64),
            estimator,
            estimator_memory_lists(estimator.slots),
            np.zeros((slots + 1, 5)),
            first,
            rest,
            config.effects.slip.mu,
            nodes,
            len(plant.nodes),
            n_first,
        )
    finally:
        if saved is not None:
            np.random.set_state(saved)
    if res.status == CONTROL_NON_FINITE:
        if res.k == 0:
            ctrl.reset()
            ctrl.step_detail(0.0, state0)  # raises the controller's own message
        t = res.k * dt
        raise DivergenceError(
            f"simulation diverged at t = {t:.6g} s: controller: non-finite "
            f"voltages at t = {t:g} s for state {_show(res.state)}"
        )
    if res.status != OK:
        t = res.k * dt
        raise DivergenceError(
            f"simulation diverged at t = {t:.6g} s: the state became non-finite (last finite "
            f"state at t = {t - dt:.6g} s: {_show(res.state)}; voltages "
            f"u_left={res.control.u_left:.6g} V, u_right={res.control.u_right:.6g} V)"
        )
    table = np.array([metrics_result(acc)], dtype=float)
    return RunResult(
        t=t_grid,
        data=series[None],
        metric_table=table,
        status=np.zeros(1, dtype=np.int64),
        params=np.array([true.physical]),
        x0=np.array([[X0, Y0, th0]]),
        final=np.array([tuple(res.state)]),
        config=config.as_dict(),
        reference=config.reference,
    )


def batch_engine_ready(controller: Any = "discrete") -> bool:
    """Whether the compiled batch engine for ``controller`` is in the cache (if not, its
    first use compiles it, about 20 s).

    Parameters
    ----------
    controller : str or ControllerChoice
        A registered controller.

    Returns
    -------
    bool
    """
    from ..control.base import ControllerChoice
    from .loop import loop_for

    cls = ControllerChoice.of(controller).spec.cls
    return _jit.is_cached(loop_for(cls, compiled=True).run_chunk)


def run_vehicles(
    config: RunConfig,
    poses: np.ndarray,
    params: np.ndarray,
    seeds: np.ndarray,
    *,
    record: int = 0,
    decimate: int = 10,
    chunk: int = DEFAULT_BLOCK,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    compiled: bool = True,
) -> EnsembleResult:
    """Simulate the vehicles given by their initial poses, true parameters and seeds.

    Parameters
    ----------
    config : RunConfig
        The design, reference, duration, load and noise (``runs``, ``uncertainty`` and
        ``x0_spread`` are not used here).
    poses : ndarray, shape (N, 3)
        Initial poses; every vehicle starts at rest.
    params : ndarray, shape (N, 9)
        True physical parameters (:data:`agvsmc.plant.PHYSICAL`).
    seeds : ndarray of int, shape (N,)
        Per-vehicle seeds of the noise and random-load draws.
    record, decimate : int
        Keep every ``decimate``-th sample of the series of the first ``record`` vehicles.
    chunk : int
        Vehicles per block of work (results do not depend on it).
    threads : int, optional
        Worker threads (default: the number of CPUs; results do not depend on it).
    progress : callable, optional
        Called as ``progress(done, total)`` as blocks complete.
    compiled : bool
        The numba closed loop (default) or the same code as Python (slow; for checks).

    Returns
    -------
    SimulationResult
        With ``ensemble = True``.
    """
    ctrl = config.build_controller()
    n, dt = config.samples, config.dt
    N = len(poses)
    t_grid = np.arange(n + 1) * dt
    ref = _reference_grid(config, t_grid, vectorized=True)
    node_tau, node_w = quadrature_nodes(config.vehicle, dt)
    spec = _spec(config, decimate)
    n_samples = n // decimate + 1
    record = max(0, min(int(record), N))
    if record * n_samples > 5_000_000:
        raise ParameterError(
            f"record * samples must be at most 5e+06 (memory), got "
            f"{record * n_samples:g}; record fewer vehicles or decimate more"
        )
    series = np.zeros((record, n_samples, len(SERIES)))
    metrics = np.empty((N, len(METRIC_NAMES)))
    final = np.empty((N, 7))
    status = np.empty(N, dtype=np.int64)
    poses = np.ascontiguousarray(poses, dtype=float)
    params = np.ascontiguousarray(params, dtype=float)
    seeds = np.ascontiguousarray(seeds, dtype=np.int64)
    run_chunk = loop_for(type(ctrl), compiled=compiled, kernel=ctrl.kernel_step).run_chunk
    stop = np.zeros(1, dtype=np.int64)
    estimator, slots = _estimator(config, array_nodes=compiled)
    (split_tau, split_w), (rest_tau, rest_w) = (
        quadrature_nodes(config.vehicle, h) for h in _split_holds(config)
    )
    floors = vehicle_floors(config.effects.slip, seeds)
    args = (
        spec,
        ctrl.design,
        ctrl.initial_memory(),
        ref,
        poses,
        params,
        seeds,
        node_tau,
        node_w,
        series,
        metrics,
        final,
        status,
        stop,
        estimator,
        slots,
        split_tau,
        split_w,
        rest_tau,
        rest_w,
        floors,
    )
    chunk = max(1, int(chunk))
    blocks = [(lo, min(N, lo + chunk)) for lo in range(0, N, chunk)]
    threads = (os.cpu_count() or 1) if threads is None else max(1, int(threads))
    saved = None if compiled or not spec.noisy else np.random.get_state()
    try:
        _run_blocks(run_chunk, args, blocks, N, threads, progress, stop, compiled)
    finally:
        if saved is not None:
            np.random.set_state(saved)
    return EnsembleResult(
        t=t_grid[::decimate],
        data=series,
        metric_table=metrics,
        status=status,
        params=params,
        x0=poses,
        final=final,
        config=config.as_dict(),
        floors=floors if config.effects.slip.mu_spread > 0.0 else None,
    )


def _run_blocks(run_chunk, args, blocks, total, threads, progress, stop, compiled: bool) -> None:
    run_chunk(0, 0, *args)  # compile (or load from the cache) here, not in the threads
    if not compiled:  # Python: in this thread (Ctrl-C raises here directly)
        done = 0
        for lo, hi in blocks:
            run_chunk(lo, hi, *args)
            done += hi - lo
            if progress is not None:
                progress(done, total)
        return
    # Compiled code does not see Ctrl-C, so it always runs in worker threads, even one.
    # They take blocks from a shared iterator and report to a queue; the main thread only
    # ever waits on that queue (a C-level wait that a signal interrupts cleanly: no lock
    # shared with the workers is held when Ctrl-C raises there), and on Ctrl-C sets
    # ``stop``, which the running vehicles see within STOP_EVERY samples.
    todo = iter(blocks)
    take = threading.Lock()
    reports: queue.SimpleQueue = queue.SimpleQueue()

    def work():
        while stop[0] == 0:
            with take:
                block = next(todo, None)
            if block is None:
                return
            try:
                run_chunk(block[0], block[1], *args)
            except BaseException as exc:  # pragma: no cover - a bug in the kernel
                reports.put(exc)
                return
            reports.put(block[1] - block[0])

    workers = [
        threading.Thread(target=work, name=f"agvsmc-{j}", daemon=True)
        for j in range(max(1, min(threads, len(blocks))))
    ]
    for w in workers:
        w.start()
    done = 0
    try:
        while done < total:
            try:
                item = reports.get(timeout=0.25)
            except queue.Empty:
                continue
            if isinstance(item, BaseException):  # pragma: no cover
                raise item
            done += item
            if progress is not None:
                progress(done, total)
    except BaseException:
        stop[0] = 1  # Ctrl-C or an error: the workers stop within STOP_EVERY samples
        raise
    finally:
        for w in workers:
            w.join()
