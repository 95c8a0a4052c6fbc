"""Margins: how much of each effect the model leaves out a controller holds
(docs/margins.md).

A controller is designed for a case (its rule, for the case's vehicles: +-20 % on every
parameter and a 0.1 N m load by default); then one effect grows, the design unchanged,
until the Monte Carlo loses a vehicle. :func:`find_margin` finds that boundary by
bisection on the batch engine, to a relative tolerance (5 % by default), with the seed
fixed (the same vehicles at every value); :func:`case_margins` does it for each effect of
:data:`AXES` on one case, and the ``margins`` experiment of ``agvsmc reproduce`` for every
controller at 100 Hz and 1 kHz.

"Holds" means every vehicle holds the path (:func:`failures`): none diverges or ends
with a late error above :data:`~agvsmc.sim.results.LOST_TRACKING`, and none spends more
than :data:`~agvsmc.sim.results.SATURATION_WARNING` of the run after its first second at
the voltage limit. (The second condition matters: past its delay margin a loop does not
drift off the path, it breaks into a bang-bang oscillation between the supply limits of a
few millimetres, which the late error alone would accept.) Bisection assumes that what
holds at a value holds at every value nearer the case's (smaller; for the floor's
friction coefficient, larger); where that is not so it finds one boundary, and the
evaluations it made are returned with it (``Margin.tried``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from typing import TYPE_CHECKING, Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from .._extras import MissingExtraError
from ..errors import ParameterError
from ..paths.trajectories import make_trajectory
from ..paths.waypoints import make_route
from ..plant.effects import MAX_DELAY, Friction
from ..sensing.sensors import MAX_JITTER, Sensors
from ..sim.results import SATURATION_WARNING
from ..sim.config import DEFAULT_DURATION, Disturbance, RunConfig, Uncertainty
from ..sim.simulate import montecarlo
from ..validation import Interval, check_instance, check_real
from .base import Option, StudyResult, register_experiment
from .compare import (
    COMPARED,
    HARD_RATE,
    ROUTE_SETTLE,
    TUNE_RUNS,
    TUNE_RUNS_OPTION,
    _for_controller,
    compare_case,
)

if TYPE_CHECKING:
    from .fair_tuning import FairTuning

__all__ = [
    "Margin",
    "MarginAxis",
    "AXES",
    "STATE_AXES",
    "TIMING_AXES",
    "STICTION_RATIO",
    "find_margin",
    "failures",
    "case_margins",
    "margins",
    "margin_rows",
    "default_axes",
    "check_case",
    "check_interval",
    "margins_metrics",
    "margin_cases",
    "SENSOR_AXES",
    "SENSOR_ROUTE",
    "DRY_FLOOR",
    "designed_case",
    "tuned_case",
    "tuning_label",
    "MARGIN_RATES",
    "CLASSICAL_CONTROLLERS",
    "classical_delay_margins",
]

#: Breakaway over Coulomb torque of the friction axis (stiction 25 % above Coulomb).
STICTION_RATIO = 1.25
#: The slip axis's start where the case has no slip: a dry floor's friction coefficient.
DRY_FLOOR = 1.0
#: The smallest friction coefficient the slip axis searches.
SLIPPERY_FLOOR = 0.02
#: Rates of the ``margins`` experiment, Hz.
MARGIN_RATES = (100.0, 1000.0)


def _stall_torque(config: RunConfig) -> float:
    """The nominal motor's stall torque ``u_max / k_R`` per wheel, N m (the rated torque
    of the friction and load axes' bounds)."""
    return config.vehicle.u_max / config.vehicle.k_R


def _with_delay(config: RunConfig, value: float) -> RunConfig:
    return dataclasses.replace(config, effects=dataclasses.replace(config.effects, delay=value))


def _with_friction(config: RunConfig, value: float) -> RunConfig:
    friction = Friction(coulomb=value, static=STICTION_RATIO * value)
    return dataclasses.replace(
        config, effects=dataclasses.replace(config.effects, friction=friction)
    )


def _with_uncertainty(config: RunConfig, value: float) -> RunConfig:
    return dataclasses.replace(
        config, uncertainty=Uncertainty(value, config.uncertainty.distribution)
    )


def _with_slip(config: RunConfig, value: float) -> RunConfig:
    slip = dataclasses.replace(config.effects.slip, mu=value)
    return dataclasses.replace(config, effects=dataclasses.replace(config.effects, slip=slip))


def _base_slip(config: RunConfig) -> float:
    return config.effects.slip.mu if config.effects.slip.any else DRY_FLOOR


def _with_load(config: RunConfig, value: float) -> RunConfig:
    return dataclasses.replace(config, disturbance=Disturbance("constant", value))


def _with_timing(field: str) -> Callable[[RunConfig, float], RunConfig]:
    def apply(config: RunConfig, value: float) -> RunConfig:
        s = config.sensors
        timing = dataclasses.replace(s.fix_timing, **{field: value})
        return dataclasses.replace(config, sensors=dataclasses.replace(s, fix_timing=timing))

    return apply


def _base_delay(config: RunConfig) -> float:
    return config.effects.delay


def _base_friction(config: RunConfig) -> float:
    f = config.effects.friction
    if f.viscous or (f.static and f.static != STICTION_RATIO * f.coulomb):
        raise ParameterError(
            "margins: the friction axis varies Coulomb friction with breakaway "
            f"{STICTION_RATIO:g} times it; the case's friction must be of that form (or none)"
        )
    return f.coulomb


def _base_uncertainty(config: RunConfig) -> float:
    values = set(config.uncertainty.relative().values())
    if len(values) != 1:
        raise ParameterError(
            "margins: the uncertainty axis varies one error for every parameter; the "
            "case's uncertainty must be the same for every parameter"
        )
    return float(values.pop())


def _base_load(config: RunConfig) -> float:
    d = config.disturbance
    if d.kind not in ("none", "constant"):
        raise ParameterError(
            f"margins: the load axis varies a constant load; the case's is {d.kind}"
        )
    return 0.0 if d.kind == "none" else float(d.amplitude)


def _timing_base(field: str) -> Callable[[RunConfig], float]:
    def base(config: RunConfig) -> float:
        if config.sensors.exact:
            raise ParameterError(
                f"margins: the {field} axis needs sensors with pose fixes (the case's "
                "sensors are exact)"
            )
        return float(getattr(config.sensors.fix_timing, field))

    return base


class MarginAxis(NamedTuple):
    """One effect the margins study grows.

    Attributes
    ----------
    name : str
        Its name (``--effects``, the table).
    doc : str
        What it is, with its unit.
    unit : str
        Its unit.
    base : callable
        ``base(config) -> value``: the case's own value (the bisection's start, held).
    bound : callable
        ``bound(config) -> value``: the largest value searched.
    apply : callable
        ``apply(config, value) -> RunConfig``: the case with the effect at ``value``.
    sensors : bool
        Whether the effect is one of sensors with pose fixes (the timing faults).
    downward : bool
        Whether the search goes down from the case's value (the smallest value held).
    """

    name: str
    doc: str
    unit: str
    base: Callable[[RunConfig], float]
    bound: Callable[[RunConfig], float]
    apply: Callable[[RunConfig, float], RunConfig]
    sensors: bool = False
    downward: bool = False  # the margin is the smallest value held (a floor's friction)


#: The effects, by name: what the drive adds (delay, friction), what the design does not
#: know (uncertainty, load), and the pose fixes' timing faults (with sensors).
AXES: dict[str, MarginAxis] = {
    axis.name: axis
    for axis in (
        MarginAxis(
            "delay",
            "input delay, samples (the SMC's design knows it: SMCOptions.delay)",
            "samples",
            _base_delay,
            lambda config: MAX_DELAY,
            _with_delay,
        ),
        MarginAxis(
            "friction",
            f"Coulomb friction per wheel, N m, with stiction (breakaway {STICTION_RATIO:g} "
            "times it); up to the stall torque u_max / k_R",
            "N m",
            _base_friction,
            lambda config: _stall_torque(config) / STICTION_RATIO,
            _with_friction,
        ),
        MarginAxis(
            "slip",
            f"friction coefficient of the tyres on the floor, the smallest held (down from "
            f"{DRY_FLOOR:g}, a dry floor; the encoders count the wheels)",
            "",
            _base_slip,
            lambda config: SLIPPERY_FLOOR,
            _with_slip,
            downward=True,
        ),
        MarginAxis(
            "uncertainty",
            "relative error of every physical parameter (uniform half-width)",
            "",
            _base_uncertainty,
            lambda config: 0.9,
            _with_uncertainty,
        ),
        MarginAxis(
            "load",
            "constant load torque per wheel, N m; up to the stall torque u_max / k_R",
            "N m",
            _base_load,
            _stall_torque,
            _with_load,
        ),
        MarginAxis(
            "jitter",
            "mean extra latency of a pose fix (exponential), s",
            "s",
            _timing_base("jitter"),
            lambda config: MAX_JITTER,
            _with_timing("jitter"),
            sensors=True,
        ),
        MarginAxis(
            "drop",
            "probability that a pose fix is lost (independently)",
            "",
            _timing_base("drop"),
            lambda config: 0.95,
            _with_timing("drop"),
            sensors=True,
        ),
    )
}
#: The effects studied on the exact state, and with the default sensors.
STATE_AXES = ("delay", "friction", "slip", "uncertainty", "load")
TIMING_AXES = ("jitter", "drop")
#: The effects of the ``margins`` experiment's case with the default sensors (a route).
SENSOR_AXES = ("slip", "jitter", "drop")


class Margin(NamedTuple):
    """The largest value of an effect a case holds (:func:`find_margin`)."""

    axis: str
    held: float  # the value found held nearest the boundary (NaN: lost at the base)
    lost: float  # the value found lost nearest the boundary (NaN: the bound held)
    base: float  # the case's own value, where the search starts
    bound: float  # the largest value searched
    tried: tuple  # (value, vehicles lost) of every evaluation, in order

    @property
    def downward(self) -> bool:
        """Whether the search went down (the smallest value held)."""
        return self.bound < self.base

    @property
    def censored(self) -> bool:
        """Whether the bound itself held (the margin is at least :attr:`held`)."""
        return not math.isfinite(self.lost)

    @property
    def held_at_base(self) -> bool:
        """Whether the case held with its own value (if not, :attr:`held` is NaN)."""
        return math.isfinite(self.held)

    def as_dict(self) -> dict:
        """JSON-ready fields (NaN as None).

        Returns
        -------
        dict
        """

        def num(x: float):
            return float(x) if math.isfinite(x) else None

        return {
            "axis": self.axis,
            "held": num(self.held),
            "lost": num(self.lost),
            "base": self.base,
            "bound": self.bound,
            "censored": self.censored,
            "downward": self.downward,
            "tried": [[float(v), int(n)] for v, n in self.tried],
        }


def failures(config: RunConfig) -> int:
    """Vehicles of ``config``'s Monte Carlo that do not hold the path: diverged, lost
    (late error above :data:`~agvsmc.sim.results.LOST_TRACKING`) or at the voltage limit
    for more than :data:`~agvsmc.sim.results.SATURATION_WARNING` of the run after its
    first second (a limit cycle, or out of voltage).

    Parameters
    ----------
    config : RunConfig

    Returns
    -------
    int
    """
    res = montecarlo(config)
    after = max(config.run_duration - 1.0, 0.0)
    saturated = np.asarray(res.metrics["saturation_time_after_1s"]) > SATURATION_WARNING * after
    return int(np.count_nonzero(res.failed | saturated))


def check_interval(base: float, bound: float, axis: str = "", downward: bool | None = None):
    """That a search from ``base`` to ``bound`` goes the way ``downward`` says (None: either).

    Parameters
    ----------
    base, bound : float
    axis : str
        The effect (in the message).
    downward : bool, optional

    Raises
    ------
    ParameterError
        They are not finite and in that order (down: to a positive bound).
    """
    finite = math.isfinite(base) and math.isfinite(bound)
    up = finite and base < bound and downward is not True
    down = finite and 0.0 < bound < base and downward is not False
    if not (up or down):
        name = axis or "the effect"
        if downward:
            raise ParameterError(
                f"margins: {name}: the case's value {base:g} must be above the smallest "
                f"value searched, {bound:g}"
            )
        if downward is False:
            raise ParameterError(
                f"margins: {name}: the case's value {base:g} must be below the bound {bound:g}"
            )
        raise ParameterError(
            f"margins: {name}: the case's value {base:g} must be below the bound {bound:g} "
            "(or, searching down, above a positive bound)"
        )


def find_margin(
    lost: Callable[[float], int],
    base: float,
    bound: float,
    *,
    tolerance: float = 0.05,
    resolution: float | None = None,
    axis: str = "",
    downward: bool | None = None,
) -> Margin:
    """The boundary between held and lost values of an effect, by bisection.

    ``lost(value)`` is the number of vehicles lost at ``value``; ``base`` must hold (else
    the margin is NaN, after one evaluation). The bound is tried next (if it holds the
    margin is censored at it); then the interval between the held and the lost value is
    halved (geometric means where both ends are above zero) until the lost end is within
    ``1 + tolerance`` of the held one, or, while the held end is zero, within
    ``resolution`` of it. A ``bound`` below ``base`` searches downwards (the smallest value
    held: a floor's friction coefficient).

    Parameters
    ----------
    lost : callable
        ``lost(value) -> int``.
    base, bound : float
        The case's value and the far end of the search (``bound != base``).
    tolerance : float
        Relative width of the boundary's interval, 0.001 to 0.5.
    resolution : float, optional
        Absolute width where the held end stays at zero (default ``tolerance`` times
        ``|bound - base|`` / 20).
    axis : str
        The effect's name (in the result).
    downward : bool, optional
        The direction (default: down if ``bound < base``).

    Returns
    -------
    Margin

    Raises
    ------
    ParameterError
        ``base`` and ``bound`` not in the order of the direction, a non-finite one, or a
        tolerance out of range.
    """
    tolerance = check_real(
        tolerance, "tolerance", Interval(1e-3, 0.5, low_open=False, high_open=False)
    )
    check_interval(base, bound, axis, downward)
    if resolution is None:
        resolution = tolerance * abs(bound - base) / 20.0
    tried: list[tuple[float, int]] = []

    def test(value: float) -> bool:
        n = int(lost(value))
        tried.append((value, n))
        return n == 0

    if not test(base):
        return Margin(axis, math.nan, base, base, bound, tuple(tried))
    if test(bound):
        return Margin(axis, bound, math.nan, base, bound, tuple(tried))
    held, lost_at = base, bound
    while True:
        small, large = min(held, lost_at), max(held, lost_at)
        if small > 0.0:
            if large <= (1.0 + tolerance) * small:
                break
            mid = math.sqrt(small * large)
        else:
            if large - small <= resolution:
                break
            mid = 0.5 * (small + large)
        if test(mid):
            held = mid
        else:
            lost_at = mid
    return Margin(axis, held, lost_at, base, bound, tuple(tried))


def default_axes(config: RunConfig) -> tuple[str, ...]:
    """The effects a case's margins grow by default: :data:`STATE_AXES`, and
    :data:`TIMING_AXES` with sensors that take pose fixes.

    Parameters
    ----------
    config : RunConfig

    Returns
    -------
    tuple of str
    """
    fixes = not config.sensors.exact and config.sensors.pose
    return STATE_AXES + (TIMING_AXES if fixes else ())


#: The route of the ``margins`` experiment's case with the default sensors.
SENSOR_ROUTE = "l-turn"


def check_case(
    config: RunConfig, axes: Sequence[str] | None = None, tolerance: float = 0.05
) -> tuple[list[str], dict[str, float]]:
    """What :func:`case_margins` checks before any run: a Monte Carlo, known effects of a
    form their axes can vary, a tolerance in range.

    Parameters
    ----------
    config, axes, tolerance
        As for :func:`case_margins`.

    Returns
    -------
    (list of str, dict of str to float)
        The effects (default :func:`default_axes`), and each one's value in the case.

    Raises
    ------
    ParameterError
        The first thing wrong.
    """
    check_instance(config, RunConfig, "config")
    check_real(tolerance, "tolerance", Interval(1e-3, 0.5, low_open=False, high_open=False))
    if config.runs < 2:
        raise ParameterError("margins: the case must be a Monte Carlo (runs of at least 2)")
    if axes is None:
        axes = default_axes(config)
    unknown = [a for a in axes if a not in AXES]
    if unknown:
        raise ParameterError(
            f"margins: unknown effect {unknown[0]!r}; the effects are {', '.join(AXES)}"
        )
    names = list(dict.fromkeys(axes))
    starts = {name: AXES[name].base(config) for name in names}
    for name in names:
        check_interval(starts[name], AXES[name].bound(config), name, AXES[name].downward)
    if "slip" in names and config.effects.slip.mu_spread > 0.0:
        raise ParameterError(
            "margins: the slip axis varies one floor for every vehicle; the case's slip "
            "must have no mu_spread"
        )
    return names, starts


def case_margins(
    config: RunConfig,
    axes: Sequence[str] | None = None,
    *,
    tolerance: float = 0.05,
    progress: Callable[[str, float, int], None] | None = None,
) -> dict[str, Margin]:
    """The margin of each effect of ``axes`` for one case: its Monte Carlo (controller,
    vehicles, rate, path, sensors) with one effect grown, the design as the case has it.

    Parameters
    ----------
    config : RunConfig
        The case: a Monte Carlo (``runs`` > 1) with its controller's options as designed.
    axes : sequence of str, optional
        Names of :data:`AXES` (default :data:`STATE_AXES`, and :data:`TIMING_AXES` with
        sensors that take pose fixes).
    tolerance : float
        Relative width of each boundary (:func:`find_margin`).
    progress : callable, optional
        Called as ``progress(axis, value, lost)`` after each Monte Carlo.

    Returns
    -------
    dict of str to Margin

    Raises
    ------
    ParameterError
        An unknown axis, a timing axis with exact sensors, or a case whose value of an
        effect is not of the axis's form.
    """
    axes, starts = check_case(config, axes, tolerance)
    out: dict[str, Margin] = {}
    for name in axes:
        axis = AXES[name]

        def lost(value: float, axis: MarginAxis = axis) -> int:
            n = failures(axis.apply(config, value))
            if progress is not None:
                progress(axis.name, value, n)
            return n

        out[name] = find_margin(
            lost,
            starts[name],
            axis.bound(config),
            tolerance=tolerance,
            axis=name,
            downward=axis.downward,
        )
    return out


def margin_rows(
    config: RunConfig,
    axes: Sequence[str] | None = None,
    *,
    tolerance: float = 0.05,
    progress: Callable[[str, float, int], None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`case_margins` as the study's rows: per effect :meth:`Margin.as_dict` with
    the case's ``controller``, ``tuning`` (``"rule"``; the caller marks a tuned design's
    ``"tuned"``), ``rate_hz``, ``sensors`` (``exact`` or ``sensors``),
    ``tolerance`` and ``stall_torque`` (N m, the nominal ``u_max / k_R``).

    Parameters
    ----------
    config, axes, tolerance, progress
        As for :func:`case_margins`.

    Returns
    -------
    list of dict
    """
    found = case_margins(config, axes, tolerance=tolerance, progress=progress)
    common = {
        "controller": config.controller.name,
        "tuning": "rule",
        "rate_hz": float(config.rate_hz),
        "sensors": "exact" if config.sensors.exact else "sensors",
        "tolerance": float(tolerance),
        "stall_torque": _stall_torque(config),
    }
    return [common | margin.as_dict() for margin in found.values()]


def margins_metrics(rows: Sequence[Mapping[str, Any]], tolerance: float) -> dict[str, Any]:
    """The JSON-ready metrics of a margins study from its rows: ``rows``, ``axes`` (each
    effect's ``doc`` and ``unit``), ``tolerance``, ``stiction_ratio`` and ``verdict``
    (:func:`~.verdicts.margins_verdict`).

    Parameters
    ----------
    rows : sequence of mapping
        :func:`margin_rows`.
    tolerance : float
        The boundaries' relative width.

    Returns
    -------
    dict
    """
    from .verdicts import margins_verdict

    used = dict.fromkeys(r["axis"] for r in rows)
    return {
        "tolerance": float(tolerance),
        "stiction_ratio": STICTION_RATIO,
        "axes": {name: {"doc": AXES[name].doc, "unit": AXES[name].unit} for name in used},
        "rows": list(rows),
        "verdict": margins_verdict(rows),
    }


def margin_cases(
    *, runs: int = 200, duration: float = DEFAULT_DURATION, seed: int = 0
) -> list[tuple[str, RunConfig]]:
    """The cases of the ``margins`` experiment before a controller is chosen: ``runs``
    vehicles with +-20 % and a 0.1 N m load on the sine at each of
    :data:`MARGIN_RATES` (exact state), and on the :data:`SENSOR_ROUTE` route at
    :data:`~.compare.HARD_RATE` with the default sensors.

    Parameters
    ----------
    runs, duration, seed
        Vehicles, the sine's run length (s; the route's is its end and 2 s) and seed.

    Returns
    -------
    list of (str, RunConfig)
        ``("exact", ...)`` per rate, then ``("sensors", ...)``.
    """
    base = RunConfig(
        reference=make_trajectory("sine"),
        runs=runs,
        duration=duration,
        seed=seed,
        uncertainty=Uncertainty(0.2),
        disturbance=Disturbance("constant", 0.1),
    )
    cases = [("exact", dataclasses.replace(base, rate_hz=rate)) for rate in MARGIN_RATES]
    route = make_route(SENSOR_ROUTE)
    sensed = dataclasses.replace(
        base,
        reference=route,
        duration=route.end_time + ROUTE_SETTLE,
        rate_hz=HARD_RATE,
        sensors=Sensors.default(),
    )
    cases.append(("sensors", sensed))
    return cases


def designed_case(config: RunConfig, controller: str) -> RunConfig:
    """``config`` for ``controller`` designed by its rule for the case, as ``agvsmc
    compare`` designs it (:func:`~.compare.compare_case`: the switching gains sized for
    the case's vehicles and load).

    Parameters
    ----------
    config : RunConfig
    controller : str
        A registered controller.

    Returns
    -------
    RunConfig
    """
    case, design = compare_case(config, [controller], load=False)
    return _for_controller(case, controller, design)


def tuned_case(
    config: RunConfig, tuning: "FairTuning", cluster: Any = None, *, yes: bool = True
) -> tuple[RunConfig | None, dict]:
    """The case's controller, as designed (:func:`designed_case`), tuned for the case
    (:func:`~.fair_tuning.tune_controllers`): the case with the tuned controller, or None
    where the tuning kept the rule (nothing to tune, or no trial beat it), and the
    tuning's summary.

    Parameters
    ----------
    config : RunConfig
        The case with its controller designed.
    tuning : FairTuning
        The budget.
    cluster : Cluster, optional
        Where the trials run (default: a LocalCluster for the call).
    yes : bool
        Run a tuning of any size (:meth:`~.fair_tuning.FairTuning.check_size`).

    Returns
    -------
    (RunConfig or None, dict)
    """
    from .fair_tuning import tune_controllers

    (tuned,) = tune_controllers(
        config, [config.controller], tuning=tuning, cluster=cluster, yes=yes
    )
    summary = tuned.summary()
    if tuned.tuned == tuned.rule:
        return None, summary
    return dataclasses.replace(config, controller=tuned.tuned), summary


def tuning_label(config: RunConfig) -> str:
    """The key of a case in a margins study's ``tunings``: ``"exact @ 100 Hz"``,
    ``"sensors @ 100 Hz"``.

    Parameters
    ----------
    config : RunConfig

    Returns
    -------
    str
    """
    return f"{'exact' if config.sensors.exact else 'sensors'} @ {config.rate_hz:g} Hz"


def _check_tuning(*, tune: int = 0, tune_runs: int = TUNE_RUNS, runs: int = 200, **_: Any):
    """The ``margins`` experiment's tuning, checked before anything runs: its extras
    (optuna, Dask) where ``tune`` asks for it."""
    if not tune:
        if tune_runs != TUNE_RUNS:
            raise ParameterError("margins.tune_runs: give margins.tune too (the trials)")
        return []
    from .._extras import check
    from .fair_tuning import TUNING_EXTRAS

    check(TUNING_EXTRAS, "reproduce --set margins.tune")
    return []


#: The controllers of the classical cross-check: the SMC (its design told no delay, as
#: linearised) and the baselines.
CLASSICAL_CONTROLLERS = ("discrete", "kanayama", "pure-pursuit", "lqr")


def classical_delay_margins(
    *,
    controllers: Sequence[str] = CLASSICAL_CONTROLLERS,
    rates: Sequence[float] = MARGIN_RATES,
    duration: float = 30.0,
    tolerance: float = 0.05,
) -> list[dict[str, Any]]:
    """The classical delay margins against the simulated ones, on the nominal vehicle
    along the straight ``line`` (constant speed, so the linearisation is the same at
    every time): :func:`agvsmc.interop.control.loop_margins` (python-control: each
    channel's loop at a time, and a delay common to both), and the delay at which the
    simulated loop stops holding (:func:`failures` of the one vehicle over ``duration``
    s; the plant's fractional delay is a transport delay inside the hold). The SMC runs
    its design told no delay (``delay = 0``: the loop the linearisation is of).

    Parameters
    ----------
    controllers : sequence of str
        Registered controllers.
    rates : sequence of float
        Controller rates, Hz.
    duration : float
        Length of each simulated run, s.
    tolerance : float
        Relative width of the simulated boundary.

    Returns
    -------
    list of dict
        Per controller and rate: the margins in samples (``speed``, ``attitude``,
        ``both``; None: none found) and the simulated ``held``/``lost`` (None: the bound
        of 5 samples held).

    Raises
    ------
    MissingExtraError
        python-control is not installed (the ``control`` extra).
    """
    from .._extras import require

    require("control", "control", "the classical delay margins")
    from ..control.base import ControllerChoice
    from ..interop.control import loop_margins

    rows = []
    for name in controllers:
        takes = type(ControllerChoice.of(name).options).field_names()
        options = {"delay": 0.0} if "delay" in takes else {}
        for rate in rates:
            config = RunConfig(
                reference=make_trajectory("line"),
                rate_hz=rate,
                duration=duration,
                controller=ControllerChoice.of({"name": name, "options": options}),
            )
            found = loop_margins(config.build_controller())

            def lost(delay: float, config: RunConfig = config) -> int:
                return failures(_with_delay(config, delay))

            sim = find_margin(
                lost,
                0.0,
                MAX_DELAY,
                tolerance=tolerance,
                axis="delay",
            )

            def samples(x: float):
                return float(x) if math.isfinite(x) else None

            rows.append(
                {
                    "controller": name,
                    "rate_hz": float(rate),
                    **{ch: samples(m.delay_samples) for ch, m in found.items()},
                    "held": None if not sim.held_at_base else float(sim.held),
                    "lost": None if sim.censored else float(sim.lost),
                }
            )
    return rows


@register_experiment(
    "margins",
    "Margins: the largest delay, friction, uncertainty, load and fix timing faults, and "
    "the most slippery floor, each controller holds",
    runs=Option(
        200,
        Interval(2, 1e6, low_open=False, high_open=False),
        "uncertain vehicles of each Monte Carlo",
        integer=True,
    ),
    duration=Option(
        DEFAULT_DURATION, Interval(1.0, 1e4, low_open=False, high_open=False), "run length, s"
    ),
    tolerance=Option(
        0.05,
        Interval(1e-3, 0.5, low_open=False, high_open=False),
        "relative width of each boundary",
    ),
    seed=Option(0, Interval(0, 2**31, low_open=False), "random seed", integer=True),
    tune=Option(
        0,
        Interval(0, 1e5, low_open=False, high_open=False),
        "optuna trials per controller and case of a fair tuning (as compare's); the tuned "
        "controllers' margins beside the rule's (0: none)",
        integer=True,
    ),
    tune_runs=TUNE_RUNS_OPTION,
    prepare=_check_tuning,
)
def margins(
    *,
    runs: int = 200,
    duration: float = DEFAULT_DURATION,
    tolerance: float = 0.05,
    seed: int = 0,
    tune: int = 0,
    tune_runs: int = TUNE_RUNS,
    controllers: Sequence[str] = COMPARED,
    progress: Callable[[str, float, int], None] | None = None,
) -> StudyResult:
    """Every controller's margins (:func:`case_margins`) on :func:`margin_cases`: the
    effects of :data:`STATE_AXES` at 100 Hz and 1 kHz, the timing faults with the default
    sensors at 100 Hz; with ``tune``, also each controller tuned for the case
    (:func:`~.fair_tuning.tune_controllers`, the same budget for each).

    Parameters
    ----------
    runs, duration, tolerance, seed
        The experiment's options.
    tune, tune_runs : int
        Trials per controller and case of the fair tuning (0: none) and its training
        vehicles per trial.
    controllers : sequence of str
        Registered controllers (default every compared one).
    progress : callable, optional
        As for :func:`case_margins`.

    Returns
    -------
    StudyResult
        ``rows``: one per controller, case and effect (:meth:`Margin.as_dict` with
        ``controller``, ``tuning`` (``"rule"`` or ``"tuned"``), ``rate_hz``,
        ``sensors``); a tuned controller whose tuning kept its rule has no rows of its
        own (``tunings`` says so); ``verdict``: :func:`~.verdicts.margins_verdict`;
        ``classical``: :func:`classical_delay_margins` (None, with
        ``classical_skipped``, without python-control).
    """
    rows: list[dict[str, Any]] = []
    tunings: dict[str, dict] = {}
    cluster: Any = contextlib.nullcontext(None)
    if tune:
        from .cluster import Cluster

        cluster = Cluster()
    if tune:
        from .fair_tuning import FairTuning
    with cluster as on:
        for kind, case in margin_cases(runs=runs, duration=duration, seed=seed):
            axes = STATE_AXES if kind == "exact" else SENSOR_AXES
            for name in controllers:
                designed = designed_case(case, name)
                rows += margin_rows(designed, axes, tolerance=tolerance, progress=progress)
                if not tune:
                    continue
                tuned = tuned_case(designed, FairTuning(trials=tune, runs=tune_runs), on)
                tunings.setdefault(tuning_label(case), {})[name] = tuned[1]
                if tuned[0] is not None:
                    rows += [
                        r | {"tuning": "tuned"}
                        for r in margin_rows(tuned[0], axes, tolerance=tolerance, progress=progress)
                    ]
    metrics = margins_metrics(rows, tolerance)
    if tune:
        metrics["tunings"] = tunings
        metrics["tune"] = {"trials": int(tune), "runs": int(tune_runs)}
    try:
        metrics["classical"] = classical_delay_margins(tolerance=tolerance)
    except MissingExtraError as exc:
        metrics["classical"] = None
        metrics["classical_skipped"] = str(exc)
    metrics |= {
        "runs": int(runs),
        "duration": float(duration),
        "seed": int(seed),
        "path": "sine",
        "sensor_route": SENSOR_ROUTE,
        "uncertainty": 0.2,
        "load_torque": 0.1,
    }
    return StudyResult("margins", metrics, {})
