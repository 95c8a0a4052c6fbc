"""Sampled-data closed-loop simulation of one vehicle (:func:`simulate`) and of many
(:func:`run_montecarlo`, :func:`run_batch`).

The controller runs at a fixed rate; its voltages are held between samples (zero-order
hold), and the plant is propagated exactly over each hold interval. One row is recorded
per controller sample, ``t_k = k / rate`` for ``k = 0 .. n``. The Monte Carlo draws each
vehicle's true parameters, initial pose and seed from one
:class:`numpy.random.Generator`, so a seed gives bit-identical results whatever the number
of threads or the block size.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from ..control.base import Controller, ControllerChoice, fixed_error
from ..errors import ParameterError
from ..plant.effects import PlantEffects
from ..plant.vehicle import MIN_ELECTRICAL_TIME_CONSTANT, PHYSICAL, VehicleParams
from ..validation import _show
from ..sensing.estimator import EstimatorTuning
from ..sensing.sensors import Sensors
from .config import Disturbance, Noise, RunConfig, Uncertainty
from .engine import DEFAULT_BLOCK, run_single, run_vehicles
from .results import EnsembleResult, RunResult

__all__ = ["simulate", "run_montecarlo", "run_batch", "draw_vehicles", "Vehicles"]


#: Arguments whose ``None`` (their default) stands for RunConfig's default record.
_NONE_IS_DEFAULT = frozenset(
    {"vehicle", "disturbance", "noise", "uncertainty", "sensors", "estimator", "effects", "rate_hz"}
)


def _config(*, reference, controller, options: dict, **given) -> RunConfig:
    """A :class:`RunConfig` of the arguments given (``None`` for a record: its default),
    the controller's ``options`` (keyword arguments that are fields of its ``Options``
    record; ``None``: its default) in its choice."""
    if isinstance(controller, Controller):  # its design is the run's
        if options:
            raise ParameterError(
                f"{next(iter(options))}: give the options to the controller "
                f"instance (it has them already)"
            )
        if controller.reference is not reference and controller.reference != reference:
            raise ParameterError("controller: the instance was built for another reference")
        for key, own in (("vehicle", controller.vehicle), ("rate_hz", controller.rate_hz)):
            if given.get(key) is not None and given[key] != own:
                raise ParameterError(
                    f"{key}: the controller instance was designed with "
                    f"{key} = {_show(own)}, got {_show(given[key])}"
                )
            given[key] = own
    choice = ControllerChoice.of(controller)
    given_options = {k: v for k, v in options.items() if v is not None}
    for key in given_options.keys() & choice.spec.fixed.keys():
        if given_options[key] != choice.spec.fixed[key]:
            raise fixed_error(choice.spec, key)
    if given_options:
        record = choice.spec.options_type
        unknown = [k for k in given_options if k not in record.field_names()]
        if unknown:
            raise ParameterError(
                f"{unknown[0]}: the controller {choice.name} does not take "
                f"it (its options: "
                f"{', '.join(record.field_names()) or 'none'})"
            )
        choice = ControllerChoice(choice.name, dataclasses.replace(choice.options, **given_options))
    return RunConfig(
        reference=reference,
        controller=choice,
        **{
            key: value
            for key, value in given.items()
            if value is not None or key not in _NONE_IS_DEFAULT
        },
    )


def _pose(x0, name: str = "x0"):
    if x0 is None or isinstance(x0, (str, bytes)) or not hasattr(x0, "__len__"):
        raise ParameterError(f"{name} must be X,Y,THETA (3 numbers), got {x0!r}")
    if len(x0) != 3:
        raise ParameterError(f"{name} must be X,Y,THETA (3 numbers), got {len(x0)}")
    return tuple(x0)


def simulate(
    reference,
    *,
    controller: Any = "discrete",
    vehicle: VehicleParams | None = None,
    rate_hz: float | None = None,
    duration: float | None = None,
    x0: Sequence[float] = (0.0, 0.0, 0.0),
    plant: VehicleParams | None = None,
    disturbance: Disturbance | None = None,
    noise: Noise | None = None,
    seed: int = 0,
    sensors: Sensors | None = None,
    estimator: EstimatorTuning | None = None,
    effects: PlantEffects | None = None,
    **options: Any,
) -> RunResult:
    """Simulate the closed loop from rest at the pose ``x0``.

    Parameters
    ----------
    reference : Reference or Setpoint
        A path (:mod:`agvsmc.paths`) or inner-loop setpoints.
    controller : str, mapping, ControllerChoice or Controller
        A registered controller (default ``discrete``; see
        :data:`agvsmc.control.CONTROLLERS`) by name, a ``{"name", "options"}`` table, a
        :class:`~agvsmc.control.ControllerChoice`, or a controller instance built for
        ``reference`` (its vehicle, rate and options are the run's).
    vehicle : VehicleParams, optional
        Nominal parameters the controller is designed with (and, unless ``plant`` is
        given, the plant simulated).
    rate_hz : float, optional
        Controller rate, 10 Hz to 100 kHz (default 1 kHz, or the instance's).
    duration : float, optional
        Length of the run, s; ``duration * rate_hz`` is rounded to whole samples. Default:
        a route's end time plus 5 s at the goal (``RunConfig.run_duration``), 20 s for a
        path that does not stop.
    x0 : (X, Y, theta)
        Initial pose, m, m, rad; the vehicle starts at rest.
    plant : VehicleParams, optional
        True parameters of the simulated vehicle, if they differ from ``vehicle``.
    disturbance : Disturbance, optional
        Load torque on each wheel (default none).
    noise : Noise, optional
        Voltage and measurement noise (default none).
    seed : int
        Seed of the noise and random-load draws.
    sensors : Sensors, optional
        What the vehicle measures (default: exact, the controller sees the true state);
        otherwise the state estimator gives the controller its state.
    estimator : EstimatorTuning, optional
        Process noises of the state estimator.
    effects : PlantEffects, optional
        What a real drive adds: input delay, timer overruns (default none;
        :mod:`agvsmc.plant.effects`).
    **options
        The controller's own options (fields of its ``Options`` record), over those of
        ``controller``: for the SMC ``law`` (a ReachingLaw), ``gains`` (Gains),
        ``robust`` (RobustTuning), ``feedforward`` (bool); for the baselines ``baseline``
        (BaselineTuning). ``None`` keeps the default.

    Returns
    -------
    RunResult

    Raises
    ------
    ParameterError
        Invalid input, or a reference not finite at a sample time.
    DivergenceError
        If the state, or the controller's voltages, become non-finite during the run
        (message: time and state).
    NumericalError
        If the controller cannot be evaluated at the initial state (e.g. overflow).
    """
    config = _config(
        reference=reference,
        controller=controller,
        options=options,
        vehicle=vehicle,
        rate_hz=rate_hz,
        duration=duration,
        x0=_pose(x0),
        plant=plant,
        disturbance=disturbance,
        noise=noise,
        seed=seed,
        sensors=sensors,
        estimator=estimator,
        effects=effects,
    )
    return run_single(config)


def run_montecarlo(
    reference,
    *,
    runs: int,
    seed: int = 0,
    uncertainty: Uncertainty | None = None,
    disturbance: Disturbance | None = None,
    noise: Noise | None = None,
    controller: Any = "discrete",
    vehicle: VehicleParams | None = None,
    rate_hz: float | None = None,
    duration: float | None = None,
    x0: Sequence[float] = (0.0, 0.0, 0.0),
    x0_spread: Sequence[float] = (0.0, 0.0),
    record: int = 0,
    decimate: int = 10,
    chunk: int = DEFAULT_BLOCK,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    compiled: bool = True,
    sensors: Sensors | None = None,
    estimator: EstimatorTuning | None = None,
    effects: PlantEffects | None = None,
    **options: Any,
) -> EnsembleResult:
    """Simulate ``runs`` vehicles whose true parameters differ from the nominal design.

    Parameters
    ----------
    reference : Reference
        A path.
    runs : int
        Number of vehicles, 1 to 1,000,000.
    seed : int
        Seed of every random draw (parameters, poses, disturbances, noise).
    uncertainty : Uncertainty, optional
        Relative parameter errors (default none).
    disturbance : Disturbance, optional
        Load torque on each wheel (default none).
    noise : Noise, optional
        Voltage and measurement noise (default none).
    controller, vehicle, rate_hz, duration
        The nominal design, as for :func:`simulate`.
    x0 : (X, Y, theta)
        Mean initial pose.
    x0_spread : (position, heading)
        Standard deviations of the initial position (m, each axis) and heading (rad).
    record, decimate : int
        Keep every ``decimate``-th sample of the series of the first ``record`` vehicles.
    chunk : int
        Vehicles per block of work (results do not depend on it).
    threads : int, optional
        Worker threads (default: the number of CPUs; results do not depend on it).
    progress : callable, optional
        Called as ``progress(done, total)`` as blocks complete.
    compiled : bool
        Run the numba closed loop (default) or the same code as Python (slow; for checks).
    sensors : Sensors, optional
        What each vehicle measures (default: exact).
    estimator : EstimatorTuning, optional
        Process noises of the state estimator.
    effects : PlantEffects, optional
        What a real drive adds, the same for every vehicle (default none).
    **options
        The controller's own options, as for :func:`simulate`.

    Returns
    -------
    EnsembleResult
        A Monte Carlo result (``ensemble = True``).

    Raises
    ------
    ParameterError
        Invalid input (named), before anything is allocated or run.
    """
    config = _config(
        reference=reference,
        controller=controller,
        options=options,
        vehicle=vehicle,
        rate_hz=rate_hz,
        duration=duration,
        x0=_pose(x0),
        disturbance=disturbance,
        noise=noise,
        seed=seed,
        runs=runs,
        uncertainty=uncertainty,
        x0_spread=_spread(x0_spread),
        sensors=sensors,
        estimator=estimator,
        effects=effects,
    )
    return montecarlo(
        config,
        record=record,
        decimate=decimate,
        chunk=chunk,
        threads=threads,
        progress=progress,
        compiled=compiled,
    )


def _spread(value):
    if value is None or isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(f"x0_spread must be two numbers (position, heading), got {value!r}")
    return tuple(value)


def _count(value, name: str, low: int) -> int:
    from ..validation import Interval, check_int

    return check_int(value, name, Interval(low, 2**31, low_open=False))


def montecarlo(
    config: RunConfig,
    *,
    record: int = 0,
    decimate: int = 10,
    chunk: int = DEFAULT_BLOCK,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    compiled: bool = True,
) -> EnsembleResult:
    """Run the Monte Carlo that ``config`` describes (see :func:`run_montecarlo`).

    Parameters
    ----------
    config : RunConfig
        The study (``runs``, ``seed``, ``uncertainty``, ``x0_spread`` ...).
    record, decimate, chunk, threads, progress, compiled
        As for :func:`run_montecarlo`.

    Returns
    -------
    EnsembleResult
    """
    record = _count(record, "record", 0)
    decimate = _count(decimate, "decimate", 1)
    chunk = _count(chunk, "chunk", 1)
    threads = None if threads is None else _count(threads, "threads", 1)
    poses, params, seeds = draw_vehicles(config)
    return run_vehicles(
        config,
        poses,
        params,
        seeds,
        record=record,
        decimate=decimate,
        chunk=chunk,
        threads=threads,
        progress=progress,
        compiled=compiled,
    )


class Vehicles(NamedTuple):
    """The vehicles of a Monte Carlo (:func:`draw_vehicles`)."""

    poses: np.ndarray  #: (N, 3) initial poses, m, m, rad
    params: np.ndarray  #: (N, 9) true physical parameters (:data:`agvsmc.plant.PHYSICAL`)
    seeds: np.ndarray  #: (N,) per-vehicle seeds of the noise and random-load draws


def draw_vehicles(config: RunConfig) -> Vehicles:
    """The ``config.runs`` vehicles of the Monte Carlo ``config`` describes: true parameters
    (``uncertainty``), initial poses (``x0``, ``x0_spread``) and seeds, all from
    ``config.seed``. Vehicle ``i`` is the same whatever part of the Monte Carlo is run, so
    a chunk of vehicles ``lo:hi`` run on its own gives the rows ``lo:hi`` of the whole.

    Parameters
    ----------
    config : RunConfig

    Returns
    -------
    Vehicles

    Raises
    ------
    ParameterError
        A drawn vehicle outside the ranges :class:`~agvsmc.plant.VehicleParams` admits.
    """
    runs = config.runs
    rng = np.random.default_rng(config.seed)
    rel = config.uncertainty.relative()
    widths = np.array([rel[p] for p in PHYSICAL])
    if config.uncertainty.distribution == "uniform":
        factors = 1.0 + widths * rng.uniform(-1.0, 1.0, size=(runs, len(PHYSICAL)))
    else:
        factors = 1.0 + widths * np.clip(rng.standard_normal((runs, len(PHYSICAL))), -3.0, 3.0)
    params = np.asarray(config.vehicle.physical) * factors
    _check_drawn(params)
    X0, Y0, th0 = config.x0
    spread_p, spread_h = config.x0_spread
    poses = np.empty((runs, 3))
    poses[:, 0] = X0 + spread_p * rng.standard_normal(runs)
    poses[:, 1] = Y0 + spread_p * rng.standard_normal(runs)
    poses[:, 2] = th0 + spread_h * rng.standard_normal(runs)
    seeds = rng.integers(0, 2**31 - 1, size=runs, dtype=np.int64)
    return Vehicles(poses, params, seeds)


def _check_drawn(params: np.ndarray) -> None:
    """Every drawn vehicle within the ranges :class:`VehicleParams` admits (a wide
    uncertainty can draw a wheel of no mass or a motor with no electrical time constant)."""
    fields = {f.name: f for f in dataclasses.fields(VehicleParams)}
    for j, name in enumerate(PHYSICAL):
        c = fields[name].metadata["constraint"]
        col = params[:, j]
        low = col > c.low if c.low_open else col >= c.low
        high = col < c.high if c.high_open else col <= c.high
        bad = np.flatnonzero(~(low & high))
        if bad.size:
            raise ParameterError(
                f"uncertainty: vehicle {bad[0]} of the Monte Carlo draws "
                f"{name} = {col[bad[0]]:g}, which must be {c.describe()}; "
                f"narrow the uncertainty of {name}"
            )
    tau = params[:, PHYSICAL.index("k_T")] / params[:, PHYSICAL.index("k_R")]
    bad = np.flatnonzero(tau < MIN_ELECTRICAL_TIME_CONSTANT)
    if bad.size:
        raise ParameterError(
            f"uncertainty: vehicle {bad[0]} of the Monte Carlo draws "
            f"k_T/k_R = {tau[bad[0]]:g} s, which must be >= "
            f"{MIN_ELECTRICAL_TIME_CONSTANT:g} s; narrow the uncertainty of "
            f"k_T and k_R"
        )


def run_batch(
    reference,
    x0,
    *,
    controller: Any = "discrete",
    vehicle: VehicleParams | None = None,
    rate_hz: float | None = None,
    duration: float | None = None,
    record: int = 1,
    compiled: bool = True,
    **options: Any,
) -> EnsembleResult:
    """Nominal vehicles from the initial poses ``x0``, no load or noise.

    Parameters
    ----------
    reference : Reference
        A path.
    x0 : array_like, shape (N, 3)
        Initial poses.
    controller, vehicle, rate_hz, duration, **options
        The design, as for :func:`simulate`.
    record : int
        Vehicles whose every sample is recorded (the first ``record``).
    compiled : bool
        numba (default) or Python.

    Returns
    -------
    EnsembleResult
    """
    try:
        poses = np.atleast_2d(np.asarray(x0, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(f"x0 must be finite poses of shape (N, 3), got {_show(x0)}") from None
    if poses.ndim != 2 or poses.shape[1] != 3 or not np.all(np.isfinite(poses)):
        raise ParameterError(f"x0 must be finite poses of shape (N, 3), got {poses.shape}")
    record = _count(record, "record", 0)
    config = _config(
        reference=reference,
        controller=controller,
        options=options,
        vehicle=vehicle,
        rate_hz=rate_hz,
        duration=duration,
        runs=len(poses),
    )
    params = np.tile(np.asarray(config.vehicle.physical), (len(poses), 1))
    return run_vehicles(
        config,
        poses,
        params,
        np.zeros(len(poses), dtype=np.int64),
        record=record,
        decimate=1,
        compiled=compiled,
    )
