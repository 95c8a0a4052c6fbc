"""Is sliding mode worth it? Every controller in the same harness (docs/baselines.md).

:func:`compare_controllers` runs one case (a :class:`~agvsmc.sim.RunConfig`: path, rate,
vehicle, sensors, uncertainty, load) for several registered controllers, on the nominal
vehicle and in its Monte Carlo, and returns a :class:`Comparison`: one row per controller
and case, the same metrics for everyone, and a verdict computed from the numbers. The
``compare`` experiment of ``agvsmc reproduce`` does it on the line, the sine, the function
and the l-turn route at 100 Hz and 1 kHz.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from ..control.base import CONTROLLERS, Controller, ControllerChoice, controller_spec
from ..control.robust import (
    HELD_GAIN_RATIO,
    Envelope,
    RobustTuning,
    disturbance_bounds,
    input_gain_ratios,
)
from ..errors import ParameterError
from ..paths.base import is_setpoint, reference_name
from ..paths.trajectories import make_trajectory
from ..paths.waypoints import ROUTES, make_route
from ..plant.vehicle import State
from ..sensing.estimator import EstimatorTuning
from ..sensing.sensors import Sensors
from ..sim.config import DEFAULT_DURATION, Disturbance, Noise, RunConfig, Uncertainty
from ..sim.engine import run_single
from ..sim.results import LOST_TRACKING
from ..sim.simulate import draw_vehicles, montecarlo
from ..validation import Interval, check_flag, check_instance
from .base import Option, StudyResult, register_experiment

__all__ = [
    "COMPARED",
    "compared_controllers",
    "COMPARE_PATHS",
    "COMPARE_RATES",
    "ComparisonRow",
    "Comparison",
    "compare_controllers",
    "compare",
    "REFERENCE_CONTROLLER",
    "sized_switching_gains",
    "sized_input_gains",
    "describe_case",
    "COMPARE_LOAD",
    "compare_case",
    "compare_cases",
    "HARD_CASES",
    "check_design",
    "design_options",
    "controllers_from_file",
    "prepare_comparison",
]

#: The load of a comparison when the case gives none (``agvsmc compare`` without
#: ``--disturbance`` or ``--config``): a constant 0.1 N m on each wheel.
COMPARE_LOAD = Disturbance(kind="constant", amplitude=0.1)


def compared_controllers() -> tuple[str, ...]:
    """The controllers a comparison runs by default: every registered one that does not
    opt out (``register_controller(..., compared=False)``), in the order registered: the
    SMC as built (the default) and its variants (docs/robust.md), the baselines and the
    conventional SMC (docs/baselines.md), then any registered since."""
    return tuple(name for name, spec in CONTROLLERS.items() if spec.compared)


#: The package's own controllers that ``compare`` runs (:func:`compared_controllers` at
#: import: a controller registered later is compared too).
COMPARED = compared_controllers()
#: The SMC the verdict is about (the package's default controller).
REFERENCE_CONTROLLER = "discrete"
#: Paths and rates of the ``compare`` experiment.
COMPARE_PATHS = ("line", "sine", "function", "l-turn")
COMPARE_RATES = (100.0, 1000.0)
#: Route runs last this long after the route's end, s (it arrives and stops).
ROUTE_SETTLE = 2.0
#: Samples of the control law timed for the compute time per step.
TIMED_STEPS = 1000


class ComparisonRow(NamedTuple):
    """One controller in one case (SI units; the Monte Carlo values are medians)."""

    path: str
    controller: str
    rate_hz: float
    case: str  # "nominal" or "monte carlo"
    runs: int
    failures: int  # diverged or lost (late error above LOST_TRACKING)
    late_error: float  # late max position error, m (median over the vehicles)
    late_error_q95: float  # its 95th percentile, m (the nominal value for one vehicle)
    rms_error: float  # RMS position error over the run, m
    chattering: float  # mean of the wheels' total variation rate, V/s
    energy: float  # electrical energy, J
    peak_voltage: float  # V
    saturation_time: float  # time either wheel is at the limit, s
    step_time_us: float  # median compute time of the control law (Python), us
    moving_error: float  # a route's moving error (max from 2 s to the stop), m (median)
    moving_error_q95: float  # its 95th percentile (NaN: a path that does not stop)
    goal_heading: float  # a route's largest heading error at the goal, rad
    parked_peak_voltage: float  # a route's largest voltage after arrival, V
    tuning: str = "rule"  # "rule": as its rule designs it; "tuned": compare --tune

    @property
    def stops(self) -> bool:
        """Whether the path comes to rest (a route: ranked on its moving error)."""
        return math.isfinite(self.moving_error) and math.isfinite(self.goal_heading)

    @property
    def error(self) -> float:
        """The error the verdict ranks on: for a route the moving error, for any other path
        the late error; the nominal value, or the 95th percentile of a Monte Carlo, m."""
        if self.stops:
            return self.moving_error if self.case == "nominal" else self.moving_error_q95
        return self.late_error if self.case == "nominal" else self.late_error_q95


def _median(values, ok) -> float:
    v = np.asarray(values, dtype=float)[ok]
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _largest(values, ok) -> float:
    v = np.asarray(values, dtype=float)[ok]
    v = v[np.isfinite(v)]
    return float(np.max(v)) if v.size else math.nan


def _quantile(values, ok, q: float) -> float:
    v = np.asarray(values, dtype=float)[ok]
    v = np.where(np.isfinite(v), v, math.inf)
    if not v.size:
        return math.nan
    with np.errstate(invalid="ignore"):  # between two failed (inf) vehicles: NaN, as before
        return float(np.quantile(v, q))


def _step_time(config: RunConfig, ctrl) -> float:
    """Median wall time of the control law (``ctrl``'s ``kernel_step`` in Python) at
    :data:`TIMED_STEPS` samples spread over ``config``'s run, next to the path, us."""
    from ..control.reference import reference_motion
    from ..paths.base import reference_at

    step, design, memory = ctrl.kernel_step, ctrl.design, ctrl.initial_memory()
    calls = []
    for t in np.linspace(0.0, config.samples * config.dt, TIMED_STEPS):
        t = float(t)
        xd, yd, hd = reference_at(config.reference, t)
        m = reference_motion(xd, yd, hd, 0.0)
        x = State(m.x + 0.01, m.y - 0.01, m.theta + 0.01, m.v, m.dv, m.omega, m.domega)
        start = time.perf_counter()
        _, memory = step(design, memory, t, x, xd, yd, hd)
        calls.append(time.perf_counter() - start)
    return float(np.median(calls) * 1e6)


def _row(path: str, name: str, case: str, config: RunConfig, res, step_us: float) -> ComparisonRow:
    m = res.metrics
    ok = ~res.diverged
    with np.errstate(invalid="ignore"):
        sat = np.fmax(m["saturation_time_left"], m["saturation_time_right"])
    return ComparisonRow(
        path,
        name,
        config.rate_hz,
        case,
        res.runs,
        int(np.count_nonzero(res.failed)),
        _median(m["position_error_late_max"], ok),
        _quantile(m["position_error_late_max"], np.ones(res.runs, bool), 0.95),
        _median(m["position_error_rms"], ok),
        _median(0.5 * (m["chattering_left"] + m["chattering_right"]), ok),
        _median(m["electrical_energy"], ok),
        _median(m["peak_voltage"], ok),
        _median(sat, ok),
        step_us,
        _median(m["moving_error_max"], ok),
        _quantile(m["moving_error_max"], np.ones(res.runs, bool), 0.95),
        _largest(m["final_heading_error"], ok),
        _largest(m["parked_peak_voltage"], ok),
    )


def compare_case(
    config: RunConfig,
    controllers: Sequence[str],
    *,
    load: bool = True,
    size_gains: bool = True,
    design: Mapping[str, Any] | None = None,
) -> tuple[RunConfig, dict]:
    """The case of a comparison as ``agvsmc compare`` runs it: with the load
    :data:`COMPARE_LOAD` (``load``, for a case that sets none of its own), and, when any
    of ``controllers`` has a switching term, the switching gains sized for the case
    (``size_gains``, for a case that does not set them: :func:`sized_switching_gains`,
    docs/robust.md); when any has the delayed estimate, the input gains it inverts
    sized for the case's uncertainty where that needs a scale other than the given one
    (:func:`sized_input_gains`).

    Parameters
    ----------
    config : RunConfig
        The case.
    controllers : sequence of str
        The registered controllers compared.
    load, size_gains : bool
        Apply the default load; size the switching gains.
    design : mapping, optional
        Options for the controllers that take them (:func:`compare_controllers`).

    Returns
    -------
    (RunConfig, dict)
        The case, and the design options with the sized ``robust`` tuning.

    Raises
    ------
    ParameterError
        An unknown controller, or a case the gains cannot be sized for.
    """
    check_instance(config, RunConfig, "config")
    design = dict(design or {})
    if load:
        config = dataclasses.replace(config, disturbance=COMPARE_LOAD)
    specs = [controller_spec(name).options for name in controllers]
    switching = any(o.get("switching", "none") != "none" for o in specs)
    if size_gains and switching:
        design["robust"] = sized_switching_gains(
            config, design.get("robust"), gains=design.get("gains")
        )
    if size_gains and any(o.get("estimator") == "delay" for o in specs):
        given = design.get("robust")
        sized = sized_input_gains(config, given, gains=design.get("gains"))
        if sized != (given or getattr(config.controller.options, "robust", RobustTuning())):
            design["robust"] = sized  # (only where the uncertainty needs it)
    return config, design


#: Vehicles drawn from a case's uncertainty to size the discrete designs' input gains
#: (:func:`sized_input_gains`), and the seed of the draw (not the case's: the design
#: sees the distribution, not the vehicles it is tested on).
GAIN_DRAWS = 20000
GAIN_SEED = 12345
#: The quantile of the drawn vehicles' input-gain ratios the design holds.
GAIN_QUANTILE = 0.999


def sized_input_gains(
    config: RunConfig, robust: RobustTuning | None = None, *, gains: Any = None
) -> RobustTuning:
    """``robust`` (default: the case's controller's, or the defaults) with the input gains
    the discrete design with the delayed estimate inverts sized for ``config``'s
    uncertainty (docs/robust.md, "Input-gain errors").

    The recipe: the ratios of each vehicle's next-sample input gain to the nominal one
    (:func:`agvsmc.control.robust.input_gain_ratios`, at the case's rate with the
    design's surfaces) over :data:`GAIN_DRAWS` vehicles drawn from the case's
    distribution (seed :data:`GAIN_SEED`); each channel's scale is its
    :data:`GAIN_QUANTILE` quantile over :data:`HELD_GAIN_RATIO`, at least 1 (the nominal
    gain), rounded up to 0.01. A case without uncertainty keeps the scales of
    ``robust``.

    Parameters
    ----------
    config : RunConfig
        The case (nominal vehicle, rate, uncertainty).
    robust : RobustTuning, optional
        The tuning whose input gains are sized.
    gains : Gains, optional
        The surfaces the discrete designs run with (default: the case's controller's,
        else the rule's at the case's rate).

    Returns
    -------
    RobustTuning
    """
    from ..control.smc import Gains

    check_instance(config, RunConfig, "config")
    if robust is None:
        robust = getattr(config.controller.options, "robust", RobustTuning())
    if config.runs <= 1 or not any(config.uncertainty.relative().values()):
        return robust
    if gains is None:
        gains = getattr(config.controller.options, "gains", None)
    g = (gains or Gains()).resolved(config.rate_hz, config.vehicle, config.sensors)
    c0, c1, c2 = (float(x) for x in (g.c0, g.c1, g.c2))  # type: ignore[arg-type]
    k3, k4 = _input_gain_scales(config.vehicle, config.uncertainty, config.dt, c0, c1, c2)
    return dataclasses.replace(robust, input_gain_speed=k3, input_gain_attitude=k4)


@functools.lru_cache(maxsize=64)
def _input_gain_scales(vehicle, uncertainty, T, c0, c1, c2) -> tuple[float, float]:
    """:func:`sized_input_gains`' scales, remembered (a comparison sizes each case once
    per controller and trial)."""
    drawn = draw_vehicles(
        RunConfig(
            reference=make_trajectory("line"),
            vehicle=vehicle,
            uncertainty=uncertainty,
            runs=GAIN_DRAWS,
            seed=GAIN_SEED,
        )
    )
    ratios = input_gain_ratios(vehicle, drawn.params, T, c0, c1, c2)

    def scale(r) -> float:
        q = float(np.quantile(r, GAIN_QUANTILE)) / HELD_GAIN_RATIO
        return max(1.0, math.ceil(100.0 * q - 1e-9) / 100.0)

    return scale(ratios[0]), scale(ratios[1])


def sized_switching_gains(
    config: RunConfig, robust: RobustTuning | None = None, *, gains: Any = None
) -> RobustTuning:
    """``robust`` (default: the case's controller's, or the defaults) with the switching
    gains sized for ``config``'s case.

    The recipe of docs/robust.md: 1.1 times the bound of the lumped disturbance
    (:func:`agvsmc.control.robust.disturbance_bounds`) over the operating envelope of the
    nominal continuous closed loop on the reference (at 1 kHz with the exact state, with
    ``gains``, else the case's controller's where it has gains, else the default preset's;
    a preset's gains left out are resolved for that run, not for the case's rate or
    sensors) and the parameter box of
    the case's largest relative error, with its load amplitude; rounded up to 10. The
    nominal run is at 1 kHz, or at the case's rate if it is faster.

    Parameters
    ----------
    config : RunConfig
        The case (reference, duration, nominal vehicle, uncertainty, disturbance).
    robust : RobustTuning, optional
        The tuning whose switching gains are sized.
    gains : Gains, optional
        The gains the switching designs run with (``compare --gain``).

    Returns
    -------
    RobustTuning

    Raises
    ------
    ParameterError
        If the run is shorter than three samples of the nominal run.
    NumericalError
        If the nominal continuous loop diverges on the reference (no envelope).
    """
    check_instance(config, RunConfig, "config")
    rate = max(1000.0, config.rate_hz)
    if round(config.samples * config.dt * rate) < 3:
        raise ParameterError(
            f"compare: the run ({config.samples * config.dt:g} s) is too "
            f"short to size the switching gains (3 samples at {rate:g} Hz); "
            "give them (--robust K_speed=...,K_attitude=...)"
        )
    if robust is None:
        robust = getattr(config.controller.options, "robust", RobustTuning())
    if gains is None:
        gains = getattr(config.controller.options, "gains", None)
    nominal = dataclasses.replace(
        config,
        controller=ControllerChoice("continuous", None if gains is None else {"gains": gains}),
        rate_hz=rate,
        runs=1,
        uncertainty=Uncertainty(),
        disturbance=Disturbance(),
        sensors=Sensors(),
        estimator=EstimatorTuning(),
        x0_spread=(0.0, 0.0),
        noise=Noise(),
        plant=None,
    )
    run = run_single(nominal)
    rel = max(config.uncertainty.relative().values())
    d3, d4 = disturbance_bounds(
        config.vehicle, rel, abs(config.disturbance.amplitude), Envelope.of(run)
    )
    K3, K4 = 10.0 * math.ceil(1.1 * d3 / 10.0), 10.0 * math.ceil(1.1 * d4 / 10.0)
    try:
        return dataclasses.replace(robust, K_speed=K3, K_attitude=K4)
    except ParameterError as exc:
        raise ParameterError(
            f"compare: the switching gains sized for this case ({K3:g}, "
            f"{K4:g}) are out of range ({exc}); give them with --robust or "
            "leave the switching designs out"
        ) from None


def describe_case(config: RunConfig) -> str:
    """One sentence on what a comparison ran (start, sensors, the Monte Carlo's spread).

    Parameters
    ----------
    config : RunConfig
        The case.

    Returns
    -------
    str
    """
    check_instance(config, RunConfig, "config")
    X, Y, theta = config.pose
    sensors = (
        "the exact state"
        if config.sensors.exact
        else f"sensors {config.sensors.describe()} and the state estimator"
    )
    text = (
        f"From rest at ({X:g} m, {Y:g} m, {theta:g} rad), with {sensors}. Nominal: the "
        "nominal vehicle, no load."
    )
    if config.runs > 1:
        rel = config.uncertainty.relative()
        width = max(rel.values())
        spread = (
            f"every physical parameter within +-{100 * width:g} % (uniform)"
            if config.uncertainty.distribution == "uniform"
            else f"every physical parameter with a standard deviation of {100 * width:g} % "
            "(normal, truncated at 3)"
        )
        if width == 0.0:
            spread = "no parameter error"
        elif len(set(rel.values())) > 1:
            spread = (
                spread.replace("every physical parameter", "the physical parameters")
                .replace("within", "within up to")
                .replace("of ", "of up to ")
            )
        d = config.disturbance
        load = {
            "none": "no load",
            "constant": f"a constant {d.amplitude:g} N m load on each wheel",
            "sine": f"a sine load of {d.amplitude:g} N m at {d.frequency:g} Hz",
            "random": f"a random load of {d.amplitude:g} N m standard deviation",
        }[d.kind]
        text += f" Monte Carlo: {config.runs} vehicles, {spread}, {load}"
        if any(config.x0_spread):
            text += f", start spread {config.x0_spread[0]:g} m and {config.x0_spread[1]:g} rad"
        text += "; the same vehicles for every controller."
    return text


def _for_controller(config: RunConfig, controller: Any, design: Mapping[str, Any]) -> RunConfig:
    """``config`` for ``controller``: a name takes the options of ``design`` it has, then
    those of ``config``'s controller it shares, the others at their defaults
    (:meth:`ControllerChoice.for_controller`); a choice or an instance keeps its own."""
    if isinstance(controller, str):
        takes = controller_spec(controller).options_type.field_names()
        choice = config.controller.for_controller(
            controller, **{k: v for k, v in design.items() if k in takes}
        )
    elif isinstance(controller, Controller):  # its design is the run's: the case's too
        choice = ControllerChoice.of(controller)
        if (
            controller.reference is not config.reference
            and controller.reference != config.reference
        ):
            raise ParameterError(
                f"controllers: the {choice.name} instance was built for "
                f"another reference than the case's"
            )
        for key, own in (("vehicle", controller.vehicle), ("rate_hz", controller.rate_hz)):
            if getattr(config, key) != own:
                raise ParameterError(
                    f"controllers: the {choice.name} instance was designed "
                    f"with {key} = {own!r}, the case has "
                    f"{getattr(config, key)!r}"
                )
    else:
        choice = ControllerChoice.of(controller)
    return dataclasses.replace(config, controller=choice)


@dataclass(frozen=True)
class Comparison:
    """Controllers side by side: one :class:`ComparisonRow` per controller and case.

    Attributes
    ----------
    rows : tuple of ComparisonRow
        In the order run.
    reference_controller : str
        The controller the verdict is about.
    case : str
        What was run (:func:`describe_case`).
    controllers : tuple of ControllerChoice
        Each controller as it ran (its name and options), in order.
    """

    rows: tuple
    reference_controller: str = REFERENCE_CONTROLLER
    case: str = ""
    controllers: tuple = ()

    def to_frame(self):
        """The rows as a pandas DataFrame (one column per field of :class:`ComparisonRow`)."""
        import pandas as pd

        return pd.DataFrame(list(self.rows), columns=list(ComparisonRow._fields))

    def verdict(self) -> dict:
        """Where the reference controller wins and where it does not, from the numbers.

        In each case (path, rate, nominal or Monte Carlo) the controllers are ranked by
        :func:`~agvsmc.studies.verdicts.rank_controllers` (:data:`~agvsmc.studies.verdicts.
        RANKING`: failures, then the error with 10 % a tie, a tie broken on the energy, the
        time at the limit and the chattering). A controller *beats* the reference where it
        ranks above it.

        Returns
        -------
        dict
            ``cases``: the number of cases; ``wins``: cases the reference controller ranks
            first in (also where it ties the first on every criterion,
            :func:`~agvsmc.studies.verdicts.tied`); ``best``: the first-ranked controller
            per case; ``beaten``: per case the controllers that beat the reference (rank
            above it without such a tie), with their values and the reason
            (:func:`~agvsmc.studies.verdicts.ranked_above`); ``firsts``: per controller,
            the cases it ranks first in (ties shared); ``calmer_where_beaten``,
            ``less_energy_where_beaten``, ``lower_peak_where_beaten``: the cases where the
            reference chatters less, uses less electrical energy, or has a lower peak
            voltage than every controller that beats it; ``ranking``: the rule in words.
        """
        from .verdicts import RANKING, rank_controllers, ranked_above, tied

        ref = self.reference_controller
        groups: dict[tuple, list[ComparisonRow]] = {}
        for r in self.rows:
            groups.setdefault((r.path, r.rate_hz, r.case, r.tuning), []).append(r)
        best: dict = {}
        shared: dict = {}
        beaten, wins = [], 0
        calmer = frugal = gentler = 0
        for key, rows in groups.items():
            ranked = rank_controllers(rows)
            label = f"{key[0]} @ {key[1]:g} Hz, {key[2]}" + (", tuned" if key[3] == "tuned" else "")
            best[label] = ranked[0].controller
            shared[label] = [r.controller for r in ranked if tied(r, ranked[0])]
            mine = [r for r in rows if r.controller == ref]
            if not mine:
                continue
            me = mine[0]
            # ranked above it and not tied with it on every criterion
            better = [r for r in ranked[: ranked.index(me)] if not tied(r, me)]
            wins += not better
            if better:
                beaten.append(
                    {
                        "case": label,
                        "ours": [me.failures, me.error],
                        "ours_energy": me.energy,
                        "ours_saturation": me.saturation_time,
                        "ours_chattering": me.chattering,
                        "by": [
                            {
                                "controller": r.controller,
                                "failures": r.failures,
                                "error": r.error,
                                "energy": r.energy,
                                "saturation": r.saturation_time,
                                "chattering": r.chattering,
                                "reason": ranked_above(r, me),
                            }
                            for r in better
                        ],
                    }
                )
                calmer += all(me.chattering < r.chattering for r in better)
                frugal += all(me.energy < r.energy for r in better)
                gentler += all(me.peak_voltage < r.peak_voltage for r in better)
        firsts = {
            name: sum(1 for b in shared.values() if name in b)
            for name in dict.fromkeys(r.controller for r in self.rows)
        }
        return {
            "reference": ref,
            "cases": len(groups),
            "wins": wins,
            "best": best,
            "firsts": firsts,
            "beaten": beaten,
            "calmer_where_beaten": int(calmer),
            "less_energy_where_beaten": int(frugal),
            "lower_peak_where_beaten": int(gentler),
            "ranking": RANKING,
        }

    def plot(self):
        """Late error against chattering, one marker per controller and case.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from .plots import plot_comparison

        return plot_comparison(self)


def compare_controllers(
    config: RunConfig,
    *,
    controllers: Sequence[Any] | None = None,
    path: str | None = None,
    nominal: bool = True,
    design: Mapping[str, Any] | None = None,
) -> Comparison:
    """Run ``config`` for each of ``controllers``: nominal vehicle and Monte Carlo.

    Parameters
    ----------
    config : RunConfig
        The case: path, rate, duration, nominal vehicle, sensors, and for the Monte Carlo
        its ``runs``, ``uncertainty``, ``disturbance`` and ``x0_spread``. Its controller
        is replaced by each of ``controllers`` (with the law a controller fixes), and its
        options are carried to those that share them.
    controllers : sequence, optional
        Registered controllers by name (or alias: ``smc`` is ``discrete``), or each a
        ``{"name", "options"}`` table, a :class:`~agvsmc.control.ControllerChoice` or a
        controller instance (its own options). Default: :func:`compared_controllers`.
    path : str, optional
        The path's label in the rows (default: the reference's name).
    nominal : bool
        Also run the nominal vehicle alone (no parameter error, no load, no spread).
    design : mapping, optional
        Options (fields of the controllers' ``Options`` records: ``law``, ``gains``,
        ``robust``, ``feedforward``, ``baseline`` ...) given to the controllers named that
        take them, before ``config``'s own; the others run with the defaults.

    Returns
    -------
    Comparison

    Raises
    ------
    ParameterError
        An unknown or repeated controller, no controller, a setpoint reference, nothing
        to run, or a controller that cannot be designed for the case (before any run).
    """
    check_instance(config, RunConfig, "config")
    if controllers is None:
        controllers = compared_controllers()
    if isinstance(controllers, str) or not isinstance(controllers, Sequence):
        raise ParameterError(f"controllers must be a list of names, got {controllers!r}")
    given = list(controllers)
    if not given:
        raise ParameterError("controllers: give at least one")
    resolved = [controller_spec(c).name if isinstance(c, str) else c for c in given]
    names = [c if isinstance(c, str) else ControllerChoice.of(c).name for c in resolved]
    for j, name in enumerate(names):
        if name in names[:j]:
            shown = ", ".join(c if isinstance(c, str) else n for c, n in zip(given, names))
            raise ParameterError(f"controllers: {name} is named twice ({shown})")
    if is_setpoint(config.reference):
        raise ParameterError("compare needs a path, not a setpoint")
    nominal = check_flag(nominal, "nominal")
    if not nominal and config.runs == 1:
        raise ParameterError("compare: nothing to run (nominal=False and runs = 1)")
    if path is not None and not isinstance(path, str):
        raise ParameterError(f"path must be a string, got {path!r}")
    label = path or reference_name(config.reference)
    design = check_design(resolved, design)
    configs = [_for_controller(config, c, design) for c in resolved]
    # every design first: a failing one before minutes of work
    controllers_built = [cfg.build_controller() for cfg in configs]
    rows = []
    for name, cfg, ctrl in zip(names, configs, controllers_built):
        step_us = _step_time(cfg, ctrl)
        if nominal:
            one = dataclasses.replace(
                cfg,
                runs=1,
                uncertainty=Uncertainty(),
                disturbance=Disturbance(),
                x0_spread=(0.0, 0.0),
            )
            rows.append(_row(label, name, "nominal", one, montecarlo(one), step_us))
        if config.runs > 1:
            rows.append(_row(label, name, "monte carlo", cfg, montecarlo(cfg), step_us))
    return Comparison(
        tuple(rows),
        REFERENCE_CONTROLLER if REFERENCE_CONTROLLER in names else names[0],
        describe_case(config),
        tuple(cfg.controller for cfg in configs),
    )


def check_design(controllers: Sequence[Any], design: Mapping[str, Any] | None) -> dict:
    """``design`` (the options of :func:`compare_controllers`) checked against
    ``controllers``: each a known option that one of the controllers named takes.

    Parameters
    ----------
    controllers : sequence
        As for :func:`compare_controllers` (names, tables, choices, instances).
    design : mapping or None
        Option name -> value.

    Returns
    -------
    dict

    Raises
    ------
    ParameterError
        Not a table, an unknown option, or one no controller named takes.
    """
    if design is not None and not isinstance(design, Mapping):
        raise ParameterError(f"design must be a table of options, got {design!r}")
    design = dict(design or {})
    known = {k for spec in CONTROLLERS.values() for k in spec.options_type.field_names()}
    unknown = sorted(set(design) - known)
    if unknown:
        raise ParameterError(
            f"design: unknown option {unknown[0]!r}; choose from {', '.join(sorted(known))}"
        )
    named = [
        controller_spec(c) if isinstance(c, str) else c.spec
        for c in controllers
        if isinstance(c, (str, ControllerChoice))
    ]
    for key in design:
        if not any(key in spec.options_type.field_names() for spec in named):
            raise ParameterError(
                f"design: {key}: none of the controllers named "
                f"({', '.join(s.name for s in named) or 'none'}) takes it"
            )
    return design


def design_options(config: RunConfig, overrides: Mapping[str, Any]) -> dict:
    """The options of a comparison's controllers (``design`` of :func:`compare_controllers`)
    from dotted overrides (``controller.options.gains.kx``, ``controller.options.law``
    ...): each option whole, starting from ``config``'s where its controller has it (else
    from the first controller that takes it and does not fix it), the overrides applied.

    Parameters
    ----------
    config : RunConfig
        The case (its controller's options are the start).
    overrides : mapping
        Dotted key -> value, each under ``controller.options.``.

    Returns
    -------
    dict
        Option name -> value.

    Raises
    ------
    ParameterError
        A key that is not a controller's option, or one every controller fixes.
    """
    from ..control.base import option_fields
    from ..sim.config import apply_setting

    prefix = "controller.options."
    for key in overrides:
        if not key.startswith(prefix):
            raise ParameterError(f"{key}: not a controller's option ({prefix}NAME)")
    fields = option_fields()
    unknown = sorted(
        {k[len(prefix) :].split(".")[0] for k in overrides} - {f.name for f, _ in fields}
    )
    if unknown:
        raise ParameterError(f"{prefix}{unknown[0]}: no controller has this option")
    out: dict = {}
    for f, owners in fields:
        key = prefix + f.name
        mine = {k: v for k, v in overrides.items() if k == key or k.startswith(key + ".")}
        mine = dict(sorted(mine.items(), key=lambda kv: not kv[0].endswith(".name")))
        if not mine:
            continue
        free = [o for o in owners if f.name not in controller_spec(o).fixed]
        if not free:
            raise ParameterError(f"{key}: every controller that has it fixes it")
        own = config.controller.name in free  # the file's value is the start
        owner = config.controller.name if own else free[0]
        start = config.options if own else controller_spec(owner).options_type()
        data: dict = {"controller": {"name": owner, "options": {f.name: start.as_dict()[f.name]}}}
        for k, value in mine.items():
            apply_setting(data, k, value)
        out[f.name] = getattr(ControllerChoice.of(data["controller"]).options, f.name)
    return out


def controllers_from_file(path: Any) -> list[ControllerChoice] | None:
    """The controllers of a ``compare.json`` as they ran (names and options), or None for
    any other file (a configuration: its own reading names any problem).

    Parameters
    ----------
    path : path
        The ``--config`` file.

    Returns
    -------
    list of ControllerChoice or None
    """
    import json

    if not str(path).endswith(".json"):
        return None
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, ValueError, RecursionError):
        return None
    ran = data.get("controllers") if isinstance(data, dict) else None
    if isinstance(ran, list) and ran and all(isinstance(c, dict) for c in ran):
        return [ControllerChoice.of(c) for c in ran]
    return None


def prepare_comparison(
    config: RunConfig,
    controllers: Sequence[Any],
    design: Mapping[str, Any] | None = None,
    *,
    ran: Sequence[ControllerChoice] | None = None,
    load: bool = True,
    size_gains: bool = True,
) -> tuple[RunConfig, list, dict]:
    """A comparison as ``agvsmc compare`` runs it, checked before anything runs: the case
    (:func:`compare_case`), the controllers and their design options.

    Parameters
    ----------
    config : RunConfig
        The case.
    controllers : sequence
        Names, tables or choices (:func:`compare_controllers`).
    design : mapping, optional
        Options for the controllers that take them.
    ran : sequence of ControllerChoice, optional
        The controllers of an earlier comparison as they ran
        (:func:`controllers_from_file`): compared instead of ``controllers``, each with
        the options of ``design`` it takes over its own.
    load, size_gains : bool
        As for :func:`compare_case` (the command line's defaults where neither a flag nor
        the file speaks).

    Returns
    -------
    (RunConfig, list, dict)
        The case, the controllers and the design options to run them with.
    """
    design = dict(design or {})
    if ran is not None:
        check_design([c.name for c in ran], design)
        controllers = [
            c.for_controller(
                c.name,
                **{k: v for k, v in design.items() if k in c.spec.options_type.field_names()},
            )
            for c in ran
        ]
        design = {}
    names = [ControllerChoice.of(c).name for c in controllers]  # unknown ones: now
    config, design = compare_case(config, names, load=load, size_gains=size_gains, design=design)
    check_design(list(controllers), design)
    return config, list(controllers), design


def _reference(name: str):
    if name in ROUTES:
        route = make_route(name)
        return route, route.end_time + ROUTE_SETTLE
    return make_trajectory(name), DEFAULT_DURATION


#: The harder cases of the ``compare`` experiment, each at :data:`HARD_RATE`: the sine
#: with the default sensors and the state estimator, the sine with +-40 % on every
#: parameter, and a route of another shape.
HARD_CASES = ("sine, default sensors", "sine, +-40 %", "lane-change")
HARD_RATE = 100.0
#: The parameter error of the ``sine, +-40 %`` case.
HARD_UNCERTAINTY = 0.4


def compare_cases(
    *, runs: int = 1000, uncertainty: float = 0.2, load: float = 0.1, seed: int = 0
) -> list[tuple[str, RunConfig]]:
    """The cases of the ``compare`` experiment, labelled: each of :data:`COMPARE_PATHS` at
    each of :data:`COMPARE_RATES`, then :data:`HARD_CASES`.

    Parameters
    ----------
    runs, uncertainty, load, seed
        As for :func:`compare`.

    Returns
    -------
    list of (str, RunConfig)
    """

    def case(name: str, rate: float, **changes: Any) -> RunConfig:
        ref, duration = _reference(name)
        return RunConfig(
            reference=ref,
            rate_hz=rate,
            duration=duration,
            seed=seed,
            runs=runs,
            **{"uncertainty": Uncertainty(uncertainty), **changes},
            disturbance=Disturbance("constant", load),
        )

    cases = [(name, case(name, rate)) for name in COMPARE_PATHS for rate in COMPARE_RATES]
    sensors, wide, route = HARD_CASES
    cases += [
        (sensors, case("sine", HARD_RATE, sensors=Sensors.default())),
        (wide, case("sine", HARD_RATE, uncertainty=Uncertainty(HARD_UNCERTAINTY))),
        (route, case(route, HARD_RATE)),
    ]
    return cases


#: Training vehicles per trial of the ``compare`` experiment's tuning (``tune_runs``).
TUNE_RUNS = 50
#: The experiments' option of the training vehicles of each tuning trial (compare, margins).
TUNE_RUNS_OPTION = Option(
    TUNE_RUNS,
    Interval(1, 1e6, low_open=False, high_open=False),
    "training vehicles of each tuning trial",
    integer=True,
)


def _tuned_files(*, tune: int = 0, tune_runs: int = TUNE_RUNS, **_: Any) -> list[str]:
    """What ``compare`` with ``tune`` needs and adds, checked before any experiment runs:
    the extras of the tuning (raises if missing), and its files, one per controller and
    case (:func:`agvsmc.studies.fair_tuning.tuned_file`)."""
    if not tune:
        if tune_runs != TUNE_RUNS:
            raise ParameterError("compare.tune_runs: give compare.tune too (the trials)")
        return []
    from .._extras import check
    from .fair_tuning import TUNING_EXTRAS, tuned_file

    check(TUNING_EXTRAS, "reproduce --set compare.tune")
    from ..sim.config import size_error

    cases = compare_cases(runs=1)
    steps = sum(len(COMPARED) * (tune + 1) * tune_runs * c.samples for _, c in cases)
    too_large = size_error(steps, "tuning (compare.tune)")
    if too_large is not None:
        raise ParameterError(too_large.split("; give")[0] + "; lower compare.tune or tune_runs")
    return [tuned_file(name, label, config.rate_hz) for label, config in cases for name in COMPARED]


@register_experiment(
    "compare",
    "Is sliding mode worth it? The SMC against the baselines, same harness",
    prepare=_tuned_files,
    runs=Option(
        1000,
        Interval(1, 1e6, low_open=False, high_open=False),
        "vehicles of each Monte Carlo",
        integer=True,
    ),
    uncertainty=Option(
        0.2,
        Interval(0.0, 0.9, low_open=False, high_open=False),
        "relative parameter error of the Monte Carlo (uniform half-width)",
    ),
    load=Option(
        0.1,
        Interval(0.0, 10.0, low_open=False, high_open=False),
        "constant load torque per wheel of the Monte Carlo, N m",
    ),
    seed=Option(0, Interval(0, 2**31, low_open=False), "random seed", integer=True),
    tune=Option(
        0,
        Interval(0, 1e5, low_open=False, high_open=False),
        "optuna trials per controller and case of a fair tuning (compare --tune; 0: none)",
        integer=True,
    ),
    tune_runs=TUNE_RUNS_OPTION,
)
def compare(
    *,
    runs: int = 1000,
    uncertainty: float = 0.2,
    load: float = 0.1,
    seed: int = 0,
    tune: int = 0,
    tune_runs: int = TUNE_RUNS,
) -> StudyResult:
    """Every controller of :data:`COMPARED` in every case of :func:`compare_cases`, from
    rest at the origin, improved law for the SMC; the switching gains sized per path
    (:func:`sized_switching_gains`); with ``tune``, every controller also tuned with that
    many trials (:func:`agvsmc.studies.fair_tuning.tune_controllers`) and the tuned rows
    beside the rule-based ones, on the same held-out vehicles.

    Parameters
    ----------
    runs : int
        Vehicles of each Monte Carlo.
    uncertainty : float
        Relative error of every physical parameter (uniform), but in the ``+-40 %`` case.
    load : float
        Constant load torque per wheel, N m.
    seed : int
        Seed of the draws (the same vehicles for every controller).
    tune : int
        Trials per controller and case of the fair tuning (0: none).
    tune_runs : int
        Its training vehicles per trial.

    Returns
    -------
    StudyResult
        ``rows``: every :class:`ComparisonRow` as a dict; ``verdict``:
        :meth:`Comparison.verdict`; ``data["comparison"]``: the :class:`Comparison`;
        ``data["files"]``: with ``tune``, each tuned controller's configuration file
        (``tuned-CASE-RATEhz-NAME.toml``).
    """
    rows: list = []
    gains: dict = {}
    scales: dict = {}
    tunings: dict = {}
    files: dict = {}
    cluster: Any = contextlib.nullcontext(None)
    if tune:
        from .cluster import Cluster

        cluster = Cluster()
    cases = compare_cases(runs=runs, uncertainty=uncertainty, load=load, seed=seed)
    with cluster as on:
        for label, config in cases:
            if label not in gains:  # one envelope per path (at the first rate), per hard case
                robust = sized_switching_gains(config)
                gains[label] = {"K_speed": robust.K_speed, "K_attitude": robust.K_attitude}
            else:
                robust = RobustTuning(**gains[label])
            robust = sized_input_gains(config, robust)  # per rate: the gains follow it
            scales[f"{label} @ {config.rate_hz:g} Hz"] = {
                "input_gain_speed": robust.input_gain_speed,
                "input_gain_attitude": robust.input_gain_attitude,
            }
            design = {"robust": robust}
            ruled = compare_controllers(config, controllers=COMPARED, path=label, design=design)
            if tune:
                from .fair_tuning import FairTuning, tune_controllers, tuned_comparison, tuned_file

                tuned = tune_controllers(
                    config,
                    COMPARED,
                    design,
                    tuning=FairTuning(trials=tune, runs=tune_runs),
                    cluster=on,
                    yes=True,  # (_tuned_files checked the size of all of them)
                )
                ruled = tuned_comparison(config, tuned, ruled, path=label)
                key = f"{label} @ {config.rate_hz:g} Hz"
                tunings[key] = {t.name: t.summary() for t in tuned}
                for t in tuned:
                    files[tuned_file(t.name, label, config.rate_hz)] = t.toml(config)
            rows += ruled.rows
    first = cases[0][1]
    text = describe_case(first)
    text += (
        f" The harder cases at {HARD_RATE:g} Hz differ from the first as labelled: "
        f"'{HARD_CASES[0]}' has the default sensors ({Sensors.default().describe()}) and "
        f"the state estimator, '{HARD_CASES[1]}' every parameter within "
        f"+-{100 * HARD_UNCERTAINTY:g} %, '{HARD_CASES[2]}' is a route."
    )
    result = Comparison(tuple(rows), case=text)
    metrics = {
        "controllers": list(COMPARED),
        "paths": list(COMPARE_PATHS),
        "rates_hz": list(COMPARE_RATES),
        "hard_cases": list(HARD_CASES),
        "hard_rate_hz": HARD_RATE,
        "runs": int(runs),
        "uncertainty": uncertainty,
        "load_torque": load,
        "seed": int(seed),
        "lost_tracking": LOST_TRACKING,
        "switching_gains": gains,
        "input_gains": scales,
        "tuning": tunings,
        "rows": [r._asdict() for r in rows],
        "verdict": result.verdict(),
    }
    return StudyResult("compare", metrics, {"comparison": result, "files": files})
