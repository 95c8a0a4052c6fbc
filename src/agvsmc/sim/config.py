"""The validated configuration of a run: one vehicle or a Monte Carlo of many.

:class:`RunConfig` holds everything a run needs (reference, controller design, duration,
initial pose, the true vehicle, load, noise, seed, and for a Monte Carlo the number of
vehicles and the spread of their parameters and poses). :func:`agvsmc.simulate`,
:func:`agvsmc.run_montecarlo` and the command line build one and run it, so defaults,
limits and checks exist once. :meth:`RunConfig.as_dict` is the schema of the
``config`` entry of ``summary.json``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

from ..control.base import CONTROLLERS, ControllerChoice, controller_spec
from ..errors import ParameterError
from ..laws.base import ReachingLaw
from ..paths.base import check_reference, describe_reference, is_setpoint, path_end_time
from ..plant.effects import PlantEffects
from ..plant.vehicle import PHYSICAL, VehicleParams
from ..sensing.estimator import EstimatorTuning
from ..sensing.sensors import Sensors
from ..validation import (
    MAX_RATE_HZ,
    MIN_RATE_HZ,
    POSITIVE,
    Interval,
    Validated,
    check_real,
    choice,
    converted,
    echo,
    integer,
    param,
    record,
    vector,
)
from .loop import LOAD_CONSTANT, LOAD_NONE, LOAD_RANDOM, LOAD_SINE

__all__ = [
    "RunConfig",
    "Uncertainty",
    "Disturbance",
    "Noise",
    "MAX_RUNS",
    "MAX_SAMPLES",
    "MAX_POSITION",
    "NOISE_FIELDS",
    "LOAD_KINDS",
    "DEFAULT_DURATION",
    "OLD_OPTION_KEYS",
    "apply_setting",
    "canonical_key",
    "ROUTE_HOLD",
    "sample_count",
    "size_error",
    "CONFIRM_VEHICLE_STEPS",
    "STEPS_PER_SECOND",
]

#: Most vehicles in one Monte Carlo.
MAX_RUNS = 1_000_000
#: Longest run, in controller samples. ``agvsmc simulate`` at the limit (50 s at 100 kHz)
#: peaks at 1.2 GB of resident memory: about 200 bytes per sample (the recorded series and
#: the reference grid) and 0.2 GB for the process, with the CSV (2.25 GB) written to the
#: disk in chunks (benchmarks/bench_memory.py; ``csv_bytes`` holds it in memory, 0.45 kB
#: per sample more). The batch engine keeps the reference grid (120 bytes per sample) and
#: the recorded vehicles' series.
MAX_SAMPLES = 5_000_000
#: Runs of more vehicle-steps than this need confirmation (``--yes``): vehicles x samples,
#: summed over a study's Monte Carlos; about 3 h at :data:`STEPS_PER_SECOND`.
CONFIRM_VEHICLE_STEPS = 100_000_000_000
#: Vehicle-steps per second behind the time a size error estimates: the batch engine on
#: two threads (docs/batch.md, 1.05e7 for the plain discrete design).
STEPS_PER_SECOND = 1e7
#: Largest initial |X|, |Y| (m): beyond it double precision leaves no digits for the motion.
MAX_POSITION = 1e7
#: Length of a run by default, s, for a reference that does not come to rest.
DEFAULT_DURATION = 20.0
#: By default a route's run holds the vehicle at the goal this long after the route ends, s.
ROUTE_HOLD = 5.0


def sample_count(duration: float, rate_hz: float) -> int | float:
    """``round(duration * rate_hz)``, the samples of a run, or ``inf`` where the product
    overflows (a duration of 1e308 s): for a limit check to refuse in one line.

    Parameters
    ----------
    duration : float
        Length, s.
    rate_hz : float
        Sample rate, Hz.

    Returns
    -------
    int or float
    """
    length = duration * rate_hz
    return int(round(length)) if math.isfinite(length) else math.inf


def size_error(
    vehicle_steps: int, what: str, confirm: str = "--yes", *, counted: str = ""
) -> str | None:
    """The one-line refusal of a run of more than :data:`CONFIRM_VEHICLE_STEPS`
    vehicle-steps, with the time it would take, or None if it is smaller.

    Parameters
    ----------
    vehicle_steps : int
        Vehicles x samples, summed over the run's Monte Carlos.
    what : str
        ``Monte Carlo``, ``sweep`` or ``tuning``, for the message.
    confirm : str
        How to confirm, for the message.
    counted : str
        If not empty, ``vehicle_steps`` counts only part of the run, which this names
        (``"its first 3 of 100000 cells"``): the message says "at least".

    Returns
    -------
    str or None
    """
    if vehicle_steps <= CONFIRM_VEHICLE_STEPS:
        return None
    seconds = vehicle_steps / STEPS_PER_SECOND
    took = next(
        f"{seconds / unit:.3g} {name}"
        for unit, name in ((86400.0, "days"), (3600.0, "h"), (60.0, "min"), (1.0, "s"))
        if seconds >= unit or unit == 1.0
    )
    size = (
        f"at least {vehicle_steps:,} vehicle-steps (vehicles x samples; {counted} alone)"
        if counted
        else f"{vehicle_steps:,} vehicle-steps (vehicles x samples)"
    )
    return (
        f"the {what} is {size}, more than {CONFIRM_VEHICLE_STEPS:,}: "
        f"{'at least ' if counted else ''}about {took} at {STEPS_PER_SECOND:.3g} "
        f"vehicle-steps/s; give {confirm} to run it"
    )


LOAD_KINDS = {
    "none": LOAD_NONE,
    "constant": LOAD_CONSTANT,
    "sine": LOAD_SINE,
    "random": LOAD_RANDOM,
}
NOISE_FIELDS = (
    "voltage",
    "position",
    "heading",
    "speed",
    "acceleration",
    "yaw_rate",
    "yaw_acceleration",
)

_BOUNDED = Interval(0.0, 1e6, low_open=False, high_open=False)


@dataclass(frozen=True)
class Uncertainty(Validated):
    """Relative errors of the true vehicle parameters against the nominal ones.

    Attributes
    ----------
    rel : float or mapping
        Half-width (uniform) or standard deviation (normal) of the relative error, for
        every physical parameter (``r, l, J, M, m, J_z, k_T, k_R, k_e``) or per name.
    distribution : {"uniform", "normal"}
        Normal draws are truncated to +-3 standard deviations.
    """

    label = "uncertainty"

    rel: Any = 0.0
    distribution: str = choice("uniform", ("uniform", "normal"), "distribution of the errors")

    def _check(self) -> None:
        limit = 1.0 if self.distribution == "uniform" else 1.0 / 3.0
        for name, value in self.relative().items():
            if value >= limit:
                raise ParameterError(
                    f"uncertainty: {name} error {value:g} would allow a non-positive parameter"
                )

    def relative(self) -> dict[str, float]:
        """``{parameter: relative error}`` for the nine physical parameters."""
        if isinstance(self.rel, Mapping):
            unknown = set(self.rel) - set(PHYSICAL)
            if unknown:
                raise ParameterError(
                    f"uncertainty: unknown parameter {sorted(unknown)[0]!r}; "
                    f"choose from {', '.join(PHYSICAL)}"
                )
            out = {p: check_real(self.rel.get(p, 0.0), p, owner="uncertainty") for p in PHYSICAL}
        else:
            value = check_real(self.rel, "rel", owner="uncertainty")
            out = {p: value for p in PHYSICAL}
        for name, value in out.items():
            if value < 0:
                raise ParameterError(f"uncertainty: {name} must be >= 0, got {value:g}")
        return out

    def as_dict(self) -> dict:
        """``{"distribution": ..., "rel": {parameter: relative error}}``."""
        return {"distribution": self.distribution, "rel": self.relative()}

    def __eq__(self, other: object) -> bool:
        """Equal to an uncertainty of the same distribution and relative errors (``rel =
        0.1`` equals ``rel = {r: 0.1, l: 0.1, ...}``: what :meth:`as_dict` writes)."""
        if not isinstance(other, Uncertainty):
            return NotImplemented
        return self.as_dict() == other.as_dict()

    def __hash__(self) -> int:
        return hash((self.distribution, tuple(self.relative().values())))

    @property
    def any(self) -> bool:
        """Whether any parameter is uncertain."""
        return any(v > 0 for v in self.relative().values())


@dataclass(frozen=True)
class Disturbance(Validated):
    """Load torque on each driven wheel (N m), held over each sample.

    ``kind``: ``none``; ``constant`` (``amplitude``); ``sine``
    (``amplitude sin(2 pi frequency t)``, Hz); ``random`` (white, standard deviation
    ``amplitude``, independent per wheel and sample). The load enters the motor equation
    ``u = k_T dT/dt + k_R T + k_e omega`` as the voltage ``-k_R T_load`` (a positive load
    opposes the motion); for the sine and random loads the ``k_T dT_load/dt`` term is
    dropped (docs/batch.md).
    """

    label = "disturbance"

    kind: str = choice("none", tuple(LOAD_KINDS), "kind of load")
    amplitude: float = param(
        0.0,
        Interval(-1e4, 1e4, low_open=False, high_open=False),
        "amplitude (standard deviation for random), N m",
    )
    frequency: float = param(0.0, _BOUNDED, "frequency of the sine, Hz")

    def _check(self) -> None:
        if self.kind == "random" and self.amplitude < 0:
            raise ParameterError(
                f"disturbance: the random amplitude is a standard deviation "
                f"and must be >= 0, got {self.amplitude:g}"
            )

    @property
    def code(self) -> int:
        """The loop's code of :attr:`kind`."""
        return LOAD_KINDS[self.kind]


@dataclass(frozen=True, kw_only=True)
class Noise(Validated):
    """Standard deviations of additive noise: ``voltage`` (V, each wheel) and the
    measured state fed to the controller (m, rad, m/s, m/s^2, rad/s, rad/s^2; the
    ``position`` value applies to X and Y). Each entry draws only if its std is above 0."""

    label = "noise"

    voltage: float = param(0.0, _BOUNDED, "voltage noise on each wheel, V")
    position: float = param(0.0, _BOUNDED, "measured X and Y, m")
    heading: float = param(0.0, _BOUNDED, "measured heading, rad")
    speed: float = param(0.0, _BOUNDED, "measured speed, m/s")
    acceleration: float = param(0.0, _BOUNDED, "measured dv/dt, m/s^2")
    yaw_rate: float = param(0.0, _BOUNDED, "measured yaw rate, rad/s")
    yaw_acceleration: float = param(0.0, _BOUNDED, "measured domega/dt, rad/s^2")

    def state_std(self) -> tuple[float, ...]:
        """Per-entry std of the measured state ``(X, Y, theta, v, dv, omega, domega)``."""
        return (
            self.position,
            self.position,
            self.heading,
            self.speed,
            self.acceleration,
            self.yaw_rate,
            self.yaw_acceleration,
        )

    @property
    def any(self) -> bool:
        """Whether any noise is drawn."""
        return any(v > 0 for v in self.as_dict().values())


_EXACT_ESTIMATOR = (
    "estimator: the sensors are exact (the controller sees the true state), so no estimator "
    "runs; choose sensors (--sensors) or leave the estimator's tuning alone"
)


def _read_specs(table: dict) -> None:
    """The command-line forms of ``sensors``, ``disturbance`` and ``noise`` in ``table``
    (``"default"``, ``"constant:0.1"``, ``"voltage=0.05"``) read into their records."""
    from ..sensing.sensors import parse_sensors
    from .specs import parse_disturbance, parse_noise

    for key, parse in (
        ("sensors", parse_sensors),
        ("disturbance", parse_disturbance),
        ("noise", parse_noise),
    ):
        if isinstance(table.get(key), str):
            table[key] = parse(table[key])


def _check_purpose(base: "RunConfig", ensemble: bool, source: str) -> None:
    """``base`` (read from ``source``) is a single run's (``ensemble`` False) or a Monte
    Carlo's (True) configuration."""
    if not ensemble and base.runs != 1:
        raise ParameterError(
            f"{source}: a Monte Carlo configuration (runs = {base.runs}); run it as a "
            f"Monte Carlo (montecarlo, agvsmc montecarlo)"
        )
    if not ensemble and any(base.x0_spread):
        raise ParameterError(f"{source}: x0_spread: only a Monte Carlo spreads the start")
    if ensemble and base.plant is not None:
        raise ParameterError(
            f"{source}: plant: a Monte Carlo draws its true vehicles from vehicle and "
            f"uncertainty; remove plant's vehicle parameters (the drive's effects may stay)"
        )


@dataclass(frozen=True, kw_only=True)
class RunConfig(Validated):
    """Everything one run needs: a single vehicle (``runs = 1``) or a Monte Carlo.

    The controller is designed with the nominal ``vehicle``. A single run simulates
    ``plant`` (default: the nominal vehicle); a Monte Carlo draws each vehicle's true
    parameters around the nominal ones (``uncertainty``) and its initial pose around
    ``x0`` (``x0_spread``). Every vehicle starts at rest.

    Attributes
    ----------
    reference : Reference or Setpoint
        What to track (:mod:`agvsmc.paths`).
    controller : ControllerChoice
        A registered controller (:data:`agvsmc.control.CONTROLLERS`) and its own options
        (:attr:`agvsmc.control.Controller.Options`: the SMC's law, gains, robust tuning and
        feedforward; the baselines' gain rule): a name, a ``{"name", "options"}`` table or
        a :class:`~agvsmc.control.ControllerChoice` (the default: ``discrete``, its
        default options).
    vehicle : VehicleParams
        Nominal parameters of the design.
    rate_hz : float
        Controller rate, 10 Hz to 100 kHz.
    duration : float or None
        Length of the run, s (``duration * rate_hz`` is rounded to whole samples). None
        (the default): a path that comes to rest (a route: its ``end_time``) runs to its
        end and holds :data:`ROUTE_HOLD` s more; any other reference
        :data:`DEFAULT_DURATION` s (:attr:`run_duration`).
    x0 : (X, Y, theta)
        Initial pose, m, m, rad (``theta`` is wrapped).
    plant : VehicleParams or None
        True parameters of a single run's vehicle (None: the nominal ones).
    disturbance : Disturbance
        Load torque on each wheel.
    noise : Noise
        Voltage noise, and noise on the measured state (exact sensors only).
    sensors : Sensors
        What the vehicle measures (default: exact, the controller sees the true state).
    effects : PlantEffects
        What a real drive adds to the model (:mod:`agvsmc.plant.effects`; default none).
    estimator : EstimatorTuning
        Process noises of the state estimator (sensors other than exact).
    seed : int
        Seed of every random draw.
    runs : int
        Number of vehicles (1 for a single run).
    uncertainty : Uncertainty
        Monte Carlo: relative errors of the true parameters.
    x0_spread : (position, heading)
        Monte Carlo: std of the initial position (m) and heading (rad).
    """

    label = ""

    reference: Any = None
    controller: ControllerChoice = converted(
        lambda: ControllerChoice("discrete"),
        ControllerChoice,
        "the controller: a registered name and its own options",
        to_dict=ControllerChoice.as_dict,
        from_dict=ControllerChoice.of,
    )
    vehicle: VehicleParams = record(VehicleParams, "nominal vehicle of the design")
    rate_hz: float = param(
        1000.0,
        Interval(MIN_RATE_HZ, MAX_RATE_HZ, low_open=False, high_open=False),
        "controller rate, Hz",
    )
    duration: float | None = param(
        None,
        POSITIVE,
        "run length, s (default: a route's end time plus 5 s of holding, otherwise 20 s)",
        optional=True,
    )
    x0: tuple = vector((0.0, 0.0, 0.0), ("X", "Y", "theta"), "initial pose, m, m, rad")
    plant: VehicleParams | None = record(
        VehicleParams, "true vehicle of a single run", optional=True
    )
    disturbance: Disturbance = record(Disturbance, "load torque on each wheel")
    noise: Noise = record(Noise, "voltage and measurement noise")
    sensors: Sensors = record(Sensors, "sensors (default exact: the true state)")
    effects: PlantEffects = record(
        PlantEffects, "what a real drive adds: input delay, timer overruns (default none)"
    )
    estimator: EstimatorTuning = record(EstimatorTuning, "tuning of the state estimator")
    seed: int = integer(0, Interval(0, 2**63, low_open=False), "random seed")
    runs: int = integer(
        1, Interval(1, MAX_RUNS, low_open=False, high_open=False), "number of vehicles"
    )
    uncertainty: Uncertainty = record(Uncertainty, "relative parameter errors")
    x0_spread: tuple = vector(
        (0.0, 0.0),
        ("position", "heading"),
        "std of the initial position (m) and heading (rad)",
        Interval(0.0, MAX_POSITION, low_open=False, high_open=False),
    )

    def _check(self) -> None:
        check_reference(self.reference)
        for name, value in zip(("x0.X", "x0.Y"), self.x0[:2]):
            if abs(value) > MAX_POSITION:
                raise ParameterError(
                    f"{name} must be in [-{MAX_POSITION:g}, {MAX_POSITION:g}] m, got {value:g}"
                )
        n = sample_count(self.run_duration, self.rate_hz)  # (inf where it overflows)
        if n < 1:
            raise ParameterError(
                f"duration must cover at least one sample period "
                f"({1.0 / self.rate_hz:g} s), got {self.run_duration:g}"
            )
        if n > MAX_SAMPLES:
            if self.duration is None:
                raise ParameterError(
                    f"the run would last {self.run_duration:g} s (the route's end time plus "
                    f"{ROUTE_HOLD:g} s) at {self.rate_hz:g} Hz, {n:g} samples: at most "
                    f"{MAX_SAMPLES:g}; give a shorter duration or a lower rate"
                )
            raise ParameterError(
                f"duration * rate_hz must be at most {MAX_SAMPLES:g} samples, got {n:g}"
            )
        if self.runs > 1 and self.plant is not None:
            raise ParameterError(
                "plant is the true vehicle of a single run; a Monte Carlo "
                "draws its vehicles with uncertainty"
            )
        if is_setpoint(self.reference) and self.runs > 1:
            raise ParameterError("a Monte Carlo needs a path reference, not a setpoint")
        self.sensors.check_run(self.rate_hz, self.samples * self.dt)
        if self.sensors.exact and self.estimator != EstimatorTuning():
            raise ParameterError(_EXACT_ESTIMATOR)
        if not self.sensors.exact and any(v > 0 for v in self.noise.state_std()):
            raise ParameterError(
                "noise: the measured-state noises (position ... "
                "yaw_acceleration) apply to exact sensors; with sensors "
                "the sensors' own noises apply"
            )

    @property
    def run_duration(self) -> float:
        """The length of the run, s: :attr:`duration`, or by default the route's end time
        plus :data:`ROUTE_HOLD` (a path that comes to rest), else :data:`DEFAULT_DURATION`."""
        if self.duration is not None:
            return self.duration
        end = path_end_time(self.reference)
        return DEFAULT_DURATION if end is None else end + ROUTE_HOLD

    @property
    def route_end(self) -> float | None:
        """When the reference comes to rest for good (a route's end time), s, or None."""
        return path_end_time(self.reference)

    @property
    def samples(self) -> int:
        """Samples after ``t = 0`` (the run records ``samples + 1``)."""
        n = sample_count(self.run_duration, self.rate_hz)
        assert isinstance(n, int)  # _check refused more than MAX_SAMPLES (and inf)
        return n

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    @property
    def pose(self) -> tuple[float, float, float]:
        """The initial pose with the heading wrapped to ``(-pi, pi]``."""
        from ..plant.frames import wrap_angle_scalar

        return (self.x0[0], self.x0[1], wrap_angle_scalar(self.x0[2]))

    @property
    def options(self) -> Validated:
        """The controller's own options (``controller.options``)."""
        return self.controller.options

    @property
    def law(self) -> ReachingLaw | None:
        """The reaching law the controller runs (its registration may fix it: ``smc-sign``'s
        constant law), or None for a controller without one."""
        return getattr(self.controller.options, "law", None)

    def build_controller(self):
        """The controller this configuration designs (nominal vehicle)."""
        return self.controller.build(
            self.reference,
            vehicle=self.vehicle,
            rate_hz=self.rate_hz,
            sensors=self.sensors,
            delay=self.effects.delay,
        )

    def as_dict(self) -> dict:
        """The configuration in the schema of ``summary.json`` (JSON-ready). ``duration`` is
        the run's length (whole samples); ``duration_default: true`` says it was not given
        (a route's end plus :data:`ROUTE_HOLD`), so that a rerun with another reference
        takes that reference's default. Every field is written that a rerun needs:
        ``from_dict(as_dict(c)) == c`` (a duration between two samples comes back as the
        run's length, the same samples); ``runs`` always, ``uncertainty`` and
        ``x0_spread`` for a Monte Carlo or where they are set, ``x0`` as given."""
        out: dict[str, Any] = {
            "reference": describe_reference(self.reference),
            "controller": self.controller.as_dict(),
            "vehicle": self.vehicle.as_dict(),
            "rate_hz": self.rate_hz,
            "duration": self.samples / self.rate_hz,  # n / rate: a duration of n samples
            **({"duration_default": True} if self.duration is None else {}),
            "x0": list(self.x0),  # as given: a Monte Carlo draws around it unwrapped
        }
        if self.runs == 1:  # None: the true vehicle is the nominal one
            out["plant"] = None if self.plant is None else self.plant.as_dict()
        out["disturbance"] = self.disturbance.as_dict()
        out["noise"] = self.noise.as_dict()
        out["sensors"] = self.sensors.as_dict()
        if self.effects.any:
            out["effects"] = self.effects.as_dict()
        if not self.sensors.exact:
            out["estimator"] = self.estimator.as_dict()
        out["seed"] = self.seed
        out["runs"] = self.runs
        if self.runs > 1 or self.uncertainty != Uncertainty() or any(self.x0_spread):
            out["uncertainty"] = self.uncertainty.as_dict()
            out["x0_spread"] = list(self.x0_spread)
        return out

    @classmethod
    def from_sources(
        cls,
        base: "RunConfig | str | os.PathLike | None" = None,
        overrides: Mapping[str, Any] | None = None,
        *,
        reference: Any = None,
        ensemble: bool | None = None,
    ) -> "RunConfig":
        """A configuration from a file (or a configuration) with overrides by dotted key,
        as a study file names them (``rate_hz``, ``controller.name``,
        ``controller.options.gains.c0``, ``vehicle.M``, ``x0.theta``; :func:`apply_setting`);
        a value may be a table or the object itself (a reference, a ``Noise``...).

        The rules between the overrides and the file: another ``controller.name`` keeps
        the file's options that controller shares and leaves the others at their
        defaults; exact ``sensors`` without ``estimator`` overrides drop the file's
        estimator tuning (none runs), and ``estimator`` overrides with exact sensors are
        refused. Everything else is :meth:`from_dict`'s.

        Parameters
        ----------
        base : RunConfig, path or None
            The configuration, or a TOML file or ``summary.json`` to read it from
            (:func:`~agvsmc.sim.load_config`), or None for the defaults.
        overrides : mapping, optional
            Dotted key -> value, applied in order.
        reference : Reference, optional
            The reference where neither has one.
        ensemble : bool, optional
            What the configuration is for, checked against ``base``: a single run (False)
            refuses a file of a Monte Carlo (``runs`` other than 1, an ``x0_spread``); a
            Monte Carlo (True) refuses a file's ``plant`` (it draws its true vehicles).
            None (the default): either.

        Returns
        -------
        RunConfig

        Raises
        ------
        ParameterError
            An invalid override or result (:class:`~agvsmc.sim.ConfigFileError`, naming
            the file and line, for the file itself).
        """
        if base is not None and not isinstance(base, (RunConfig, str, os.PathLike)):
            raise ParameterError(f"base must be a RunConfig or a file's path, got {echo(base)}")
        if overrides is not None and not isinstance(overrides, Mapping):
            raise ParameterError(f"overrides must be a table of dotted keys, got {echo(overrides)}")
        for key in overrides or {}:
            if not isinstance(key, str) or not key:
                raise ParameterError(f"overrides: a key must be a dotted name, got {echo(key)}")
        source = "configuration" if base is None or isinstance(base, RunConfig) else str(base)
        if base is not None and not isinstance(base, RunConfig):
            from .configfile import load_config

            base = load_config(base, reference=reference)
        if base is not None and ensemble is not None:
            _check_purpose(base, ensemble, source)
        data: dict[str, Any] = {}
        if base is not None:
            data = base.as_dict()
            data["reference"] = base.reference  # as it is (not read again)
            data.pop("duration_default", None)
            data["duration"] = base.duration  # None: the default of whichever reference
        over = {canonical_key(k): v for k, v in (overrides or {}).items()}
        name = over.get("controller", _UNSET)  # (controller.name is controller: the name)
        if name is not _UNSET and not isinstance(name, Mapping):
            del over["controller"]
        else:
            name = _UNSET  # a whole table: applied below as it is
        if name is not _UNSET:
            if not isinstance(name, str):
                raise ParameterError(
                    f"controller.name must be a registered controller's name, got {echo(name)}"
                )
            current = data.get("controller", "discrete")
            data["controller"] = ControllerChoice.of(current).for_controller(name).as_dict()
        # a named thing's name before its parameters (a new name drops the old ones)
        over = dict(sorted(over.items(), key=lambda kv: not kv[0].endswith(".name")))
        _read_specs(over)
        for key, value in over.items():  # a record set whole, then a field of it
            if isinstance(value, Validated) and any(k.startswith(key + ".") for k in over):
                over[key] = value.as_dict()
        tuned = any(k == "estimator" or k.startswith("estimator.") for k in over)
        sensors = over["sensors"] if "sensors" in over else getattr(base, "sensors", None)
        if tuned and (sensors is None or getattr(sensors, "exact", False)):
            raise ParameterError(_EXACT_ESTIMATOR)
        if getattr(over.get("sensors"), "exact", False) and not tuned:
            data.pop("estimator", None)
        for key, value in over.items():
            apply_setting(data, key, value)
        return cls.from_dict(data, reference=reference)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, reference: Any = None) -> "RunConfig":
        """Rebuild a configuration from :meth:`as_dict` data (e.g. a ``summary.json``).

        Parameters
        ----------
        data : mapping
            The configuration.
        reference : Reference, optional
            The reference to use where ``data`` has none.

        Returns
        -------
        RunConfig

        Raises
        ------
        ParameterError
            Unknown keys or invalid values (the message names the key).
        """
        if not isinstance(data, Mapping):
            raise ParameterError(f"configuration: expected a table, got {data!r}")
        data = migrate(data)
        known = {f for f in cls.field_names()} | {"reference", "duration_default"}
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key not in known:
                raise ParameterError(f"configuration: unknown key {key!r}")
            kwargs[key] = value
        default = kwargs.pop("duration_default", False)
        if not isinstance(default, bool):
            raise ParameterError(
                f"configuration: duration_default must be true or false, got {default!r}"
            )
        ref = kwargs.get("reference")
        if "reference" not in kwargs:
            if reference is None:
                raise ParameterError(
                    "configuration: reference: missing (a table, or "
                    "--trajectory, --x or --waypoints on the command line)"
                )
            kwargs["reference"] = reference
        elif isinstance(ref, Mapping):
            kwargs["reference"] = _reference_from_dict(ref)
        elif ref is not None and not isinstance(ref, (str, int, float, list, tuple)):
            check_reference(ref)  # a reference object as it is
        elif "reference" in kwargs:
            raise ParameterError(f"configuration: reference must be a table, got {ref!r}")
        if "controller" in kwargs:
            kwargs["controller"] = ControllerChoice.of(kwargs["controller"])
        for key, sub in (
            ("vehicle", VehicleParams),
            ("plant", VehicleParams),
            ("noise", Noise),
            ("disturbance", Disturbance),
            ("sensors", Sensors),
            ("effects", PlantEffects),
            ("estimator", EstimatorTuning),
        ):
            if isinstance(kwargs.get(key), Mapping):
                if key in ("vehicle", "plant") and "datasheet" in kwargs[key]:
                    kwargs[key] = _from_datasheet(kwargs[key], key)
                try:
                    kwargs[key] = sub.from_dict(kwargs[key])
                except ParameterError as exc:  # VehicleParams speaks of "vehicle"
                    text = str(exc)
                    if key == "plant" and text.startswith("vehicle: "):
                        text = "plant: " + text[len("vehicle: ") :]
                        if "; its keys are " in text:  # (a plant table takes the effects too)
                            text += ", datasheet and the drive's " + ", ".join(PLANT_EFFECT_KEYS)
                        raise ParameterError(text) from None
                    raise
        _read_specs(kwargs)
        for key, what in (
            ("sensors", 'a table or a string such as "default"'),
            ("estimator", "a table"),
        ):
            value = kwargs.get(key)
            if key in kwargs and not isinstance(value, (Mapping, Sensors, EstimatorTuning)):
                raise ParameterError(f"configuration: {key} must be {what}, got {value!r}")
        unc = kwargs.get("uncertainty")
        if isinstance(unc, Mapping):
            _only(unc, {"rel", "distribution"}, "uncertainty")
            kwargs["uncertainty"] = Uncertainty(
                unc.get("rel", 0.0), unc.get("distribution", "uniform")
            )
        for key in ("x0", "x0_spread"):
            if isinstance(kwargs.get(key), list):
                kwargs[key] = tuple(kwargs[key])
        if default:  # the length was the default: the default again (of the reference that
            # runs), unless the file's duration was edited away from its own reference's
            given = kwargs.pop("duration", None)
            config = cls(**kwargs)
            if (
                given is None
                or "reference" not in data
                or given in (config.samples / config.rate_hz, config.samples * config.dt)
            ):  # (older)
                return config
            kwargs["duration"] = given
        return cls(**kwargs)


def _from_datasheet(table: Mapping[str, Any], key: str) -> dict:
    """A ``vehicle`` (or ``plant``) table with a ``datasheet`` table: the parameters it
    maps to (:meth:`VehicleParams.from_datasheet`), the table's other keys over them."""
    from ..plant.datasheet import Datasheet

    sheet = table["datasheet"]
    if not isinstance(sheet, Mapping):
        raise ParameterError(f"{key}.datasheet must be a table, got {echo(sheet)}")
    try:
        mapped = Datasheet.from_dict(sheet).vehicle().as_dict()
    except ParameterError as exc:  # (the data sheet speaks of vehicle.datasheet)
        text = str(exc)
        if key != "vehicle" and text.startswith("vehicle.datasheet"):
            raise ParameterError(key + text[len("vehicle") :]) from None
        raise
    return {**mapped, **{k: v for k, v in table.items() if k != "datasheet"}}


#: The keys of a controller's options that files before 0.2.0 wrote at the top level
#: (beside ``controller = NAME``); :func:`migrate` moves them into ``controller.options``.
OLD_OPTION_KEYS = ("law", "gains", "robust", "baseline", "feedforward")


def migrate(data: Mapping[str, Any]) -> dict[str, Any]:
    """A configuration table in today's schema: the controller a table ``{name, options}``,
    and the options that older files (agvsmc 0.1) wrote at the top level (``law``,
    ``gains``, ``robust``, ``baseline``, ``feedforward``: :data:`OLD_OPTION_KEYS`) moved
    into ``controller.options`` (merged key by key with options given there, a setting
    given in both with two values refused; docs/config.md, "Older files"). An old key the controller does not take is dropped if it holds the
    default (0.1 wrote every key for every controller), and refused otherwise.

    Parameters
    ----------
    data : mapping
        A configuration table.

    Returns
    -------
    dict

    Raises
    ------
    ParameterError
        An old key with a value the controller cannot take, or a malformed table.
    """
    old = {k: data[k] for k in OLD_OPTION_KEYS if k in data}
    out = {k: v for k, v in data.items() if k not in OLD_OPTION_KEYS}
    _plant_effects(out)
    if not old:
        return out
    table = out.get("controller", "discrete")
    if isinstance(table, ControllerChoice):
        table = table.as_dict()
    if isinstance(table, str):
        table = {"name": table}
    if not isinstance(table, Mapping) or not isinstance(table.get("name", "discrete"), str):
        ControllerChoice.of(table)  # the controller's own error first
    name = controller_spec(table.get("name", "discrete")).name
    options = table.get("options", {})
    if not isinstance(options, Mapping):
        raise ParameterError(
            f"configuration: controller.options must be a table, got {echo(options)}"
        )
    options = dict(options)
    takes = CONTROLLERS[name].options_type.field_names()
    for key, value in old.items():
        if key in takes:
            options[key] = _merge(options.get(key, _UNSET), value, key)
        elif not _is_default(key, value):
            raise ParameterError(
                f"{key}: the controller {name} does not take it (its "
                f"options: {', '.join(takes) or 'none'})"
            )
    out["controller"] = {**table, "name": name, "options": options}
    return out


#: The keys of a ``plant`` table that are the drive's effects, not the true vehicle's
#: parameters (``[plant.friction]``, ``plant.delay``: docs/config.md); they are read into
#: ``effects``.
PLANT_EFFECT_KEYS = tuple(PlantEffects.field_names())


def _plant_effects(out: dict[str, Any]) -> None:
    """Move the effects a ``plant`` table holds (:data:`PLANT_EFFECT_KEYS`) into
    ``effects`` (in place), key by key; one given in both with two values is refused. A
    ``plant`` table left with no vehicle parameter is no true vehicle (``plant = None``)."""
    plant = out.get("plant")
    if not isinstance(plant, Mapping) or not any(k in plant for k in PLANT_EFFECT_KEYS):
        return
    effects = out.get("effects")
    if isinstance(effects, PlantEffects):
        effects = effects.as_dict()
    elif effects is None:
        effects = {}
    elif not isinstance(effects, Mapping):
        raise ParameterError(f"configuration: effects must be a table, got {echo(effects)}")
    given = {k: plant[k] for k in PLANT_EFFECT_KEYS if k in plant}
    try:  # the plant's own effects first, so that an error names where they are
        read = PlantEffects.from_dict(given).as_dict()
    except ParameterError as exc:
        text = str(exc)
        raise ParameterError(
            "plant: " + text.removeprefix("effects: ") if text.startswith("effects: ") else text
        ) from None
    merged = dict(effects)
    defaults = PlantEffects().as_dict()
    for key in given:  # each side as a table (a string form parsed), its defaults unset
        mine = _without_defaults(read[key], defaults[key])
        here = _without_defaults(_effect_table(key, merged.get(key, _UNSET)), defaults[key])
        both = _merge(here, mine, key, given="plant.", there="effects.")
        if both is _UNSET:
            merged.pop(key, None)
        else:
            merged[key] = both
    rest = {k: v for k, v in plant.items() if k not in PLANT_EFFECT_KEYS}
    out["plant"] = rest or None
    out["effects"] = merged


def _effect_table(key: str, value: Any) -> Any:
    """An effect's value as ``as_dict`` writes it (a string form such as
    ``"coulomb=0.3"`` parsed; unset and malformed values as they are, for the record's own
    error)."""
    if value is _UNSET or not isinstance(value, (str, Mapping)):
        return value
    try:
        return PlantEffects.from_dict({key: value}).as_dict()[key]
    except ParameterError:
        return value


def _without_defaults(value: Any, default: Any) -> Any:
    """An effect of the ``effects`` table with what holds its default left out (unset):
    ``RunConfig.as_dict`` writes every field of a table it writes."""
    if isinstance(value, Mapping) and isinstance(default, Mapping):
        return {k: v for k, v in value.items() if k not in default or v != default[k]}
    return _UNSET if value is _UNSET or value == default else value


def _merge(
    into: Any, value: Any, path: str, *, given: str = "", there: str = "controller.options."
) -> Any:
    """``value`` (a setting written at ``given + path``: an older key's, or an effect in
    ``plant``) into ``into`` (the same setting at ``there + path``: in
    ``controller.options``, or in ``effects``), tables key by key; the same setting with
    two values is refused."""
    if isinstance(into, Mapping) and isinstance(value, Mapping):
        merged = dict(into)
        for k, v in value.items():
            merged[k] = _merge(merged.get(k, _UNSET), v, f"{path}.{k}", given=given, there=there)
        return merged
    if into is not _UNSET and into != value:
        raise ParameterError(
            f"{path} is given twice, as {given}{path} = {echo(value)} and "
            f"{there}{path} = {echo(into)}"
        )
    return value


_UNSET: Any = object()


def canonical_key(key: str) -> str:
    """A dotted key in today's schema: an option's short form of agvsmc 0.1 (``gains.kx``,
    ``law.name``: :data:`OLD_OPTION_KEYS`) in ``controller.options``, ``controller.name``
    as ``controller`` (the name), an effect in ``plant`` (``plant.friction.coulomb``) in
    ``effects``, the others as they are.

    Parameters
    ----------
    key : str

    Returns
    -------
    str
    """
    if key == "controller.name":
        return "controller"
    parts = key.split(".")
    if len(parts) > 1 and parts[0] == "plant" and parts[1] in PLANT_EFFECT_KEYS:
        return "effects." + ".".join(parts[1:])
    head = parts[0]
    return f"controller.options.{key}" if head in OLD_OPTION_KEYS else key


def _is_default(key: str, value: Any) -> bool:
    """Whether ``value`` of the old option ``key`` is its default, for the controllers
    that take it (read as their Options record reads it)."""
    for spec in CONTROLLERS.values():
        record = spec.options_type
        if key in record.field_names():
            try:
                given = record.from_dict({key: value})
            except ParameterError:
                return False
            if key == "gains":  # 0.1 wrote the paper's gains (all five) for every controller
                paper = dataclasses.replace(getattr(record(), key), preset="paper")
                return dataclasses.replace(getattr(given, key), preset="paper") == paper
            return getattr(given, key) == getattr(record(), key)
    return False


def apply_setting(data: dict, key: str, value: Any) -> None:
    """Set the dotted ``key`` of a configuration dict to ``value`` (in place): the keys of
    study files (``[sweep.grid]``, ``[tune.space]``) and of :meth:`RunConfig.from_sources`.

    Short forms: ``uncertainty = REL`` (a number) sets every physical parameter's relative
    error, as ``--uncertainty``; ``reference = NAME`` (a string) is ``{name = NAME}``;
    ``controller = NAME`` (a string) names the controller and keeps the options there
    (those it does not take are then refused). A part of a vector is named: ``x0.X``,
    ``x0.Y``, ``x0.theta``, ``x0_spread.position``, ``x0_spread.heading``. An older key
    (``gains.kx``) is moved into ``controller.options`` when the table is read
    (:func:`migrate`).

    Parameters
    ----------
    data : dict
        A configuration dict (changed).
    key : str
        A dotted key, e.g. ``controller.options.gains.kx``.
    value
        The value.

    Raises
    ------
    ParameterError
        A key through something that is not a table.
    """
    if key == "uncertainty" and _is_number(value):
        table = dict(data.get("uncertainty") or {})
        table["rel"] = {p: float(value) for p in PHYSICAL}
        value = table
    elif key == "reference" and isinstance(value, str):
        value = {"name": value}
    elif (
        key == "controller"
        and isinstance(value, str)
        and isinstance(data.get("controller"), Mapping)
    ):
        data["controller"] = {**data["controller"], "name": value}
        return
    parts = key.split(".")
    if parts[0] == "controller" and len(parts) > 1 and isinstance(data.get("controller"), str):
        data["controller"] = {"name": data["controller"]}
    if len(parts) == 2 and parts[1] in _VECTORS.get(parts[0], ((), ()))[1]:
        default, names = _VECTORS[parts[0]]
        vector = list(data.get(parts[0]) or default)
        if len(vector) == len(names):  # (else the configuration names the wrong length)
            vector[names.index(parts[1])] = _copy(value)
        data[parts[0]] = vector
        return
    if not all(parts):
        raise ParameterError(f"{echo(key)} is not a dotted key")
    target = data
    for j, part in enumerate(parts[:-1]):
        inner = target.get(part)
        if inner is None:
            inner = target[part] = {}
        elif not isinstance(inner, dict):
            raise ParameterError(
                f"{'.'.join(parts[: j + 1])} is not a table, so it has no key {parts[j + 1]!r}"
            )
        target = inner
    if (
        parts[-1] == "name"
        and isinstance(target.get("params"), dict)
        and target.get("name") != value
    ):  # another law: its own parameters
        target["params"] = {}
    target[parts[-1]] = _copy(value)


def _copy(value: Any) -> Any:
    """Tables and lists copied (the caller keeps its own); objects as they are."""
    return copy.deepcopy(value) if isinstance(value, (dict, list)) else value


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_ROUTE_LIMITS = ("v_max", "a_max", "j_max", "corner_tolerance", "omega_max", "alpha_max")
#: A route's keys besides its limits: per-waypoint dwells, per-segment directions (``csv``
#: routes take them from the file) and ``end_time``, which ``describe()`` writes for
#: reading and a rerun ignores (it follows from the rest).
_ROUTE_KEYS = ("dwell", "direction")
_ROUTE_COMPUTED = ("start_heading", "end_time")


def _only(table: Mapping, allowed: set, where: str) -> None:
    extra = sorted(str(k) for k in set(table) - set(allowed))
    if extra:
        raise ParameterError(
            f"configuration: {where}: unknown key {extra[0]!r}; choose from "
            f"{', '.join(sorted(allowed))}"
        )


def _string(table: Mapping, key: str, where: str) -> str:
    value = table[key]
    if not isinstance(value, str):
        raise ParameterError(f"configuration: {where}: {key} must be a string, got {value!r}")
    return value


def _reference_from_dict(ref: Mapping):
    """A reference from its ``describe()`` table (or the friendlier forms of docs/config.md)."""
    from ..paths.base import Setpoint
    from ..paths.trajectories import TRAJECTORIES, Trajectory, make_trajectory
    from ..paths.waypoints import ROUTES, from_waypoints, make_route, route_from_csv

    if "waypoints" in ref or "csv" in ref or ref.get("name") in ROUTES:
        for key in _ROUTE_COMPUTED:  # computed, for reading: checked, then not an input
            if key in ref and (
                isinstance(ref[key], bool)
                or not isinstance(ref[key], (int, float))
                or not math.isfinite(ref[key])
            ):
                raise ParameterError(
                    f"configuration: reference: {key} must be a number "
                    f"(it is computed; leave it out), got {ref[key]!r}"
                )
        ref = {k: v for k, v in ref.items() if k not in _ROUTE_COMPUTED}
    name = _string(ref, "name", "reference") if "name" in ref else None
    limits = {k: ref[k] for k in _ROUTE_LIMITS if k in ref}
    if "setpoint" in ref:
        _only(ref, {"setpoint"}, "reference")
        if not isinstance(ref["setpoint"], Mapping):
            raise ParameterError(
                f"configuration: reference: setpoint must be a table, got {ref['setpoint']!r}"
            )
        return Setpoint.from_dict(ref["setpoint"])
    if "csv" in ref:
        _only(ref, {"name", "csv", *_ROUTE_LIMITS}, "reference")
        path = _string(ref, "csv", "reference")
        if not path.strip():
            raise ParameterError("configuration: reference: csv must name a file")
        return route_from_csv(path, **limits)
    if "waypoints" in ref:
        _only(ref, {"name", "waypoints", *_ROUTE_LIMITS, *_ROUTE_KEYS}, "reference")
        points = ref["waypoints"]
        if not isinstance(points, (list, tuple)) or not all(
            isinstance(p, (list, tuple))
            and len(p) == 2
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)
            for p in points
        ):
            raise ParameterError(
                "configuration: reference: waypoints must be a list of [x, y] pairs of numbers"
            )
        extra = {k: ref[k] for k in _ROUTE_KEYS if k in ref}
        for key, value in extra.items():
            if not isinstance(value, (list, tuple, str, int, float)) or isinstance(value, bool):
                raise ParameterError(
                    f"configuration: reference: {key} must be a list, got {value!r}"
                )
        return from_waypoints(points, name=name or "waypoints", **limits, **extra)
    if name in ROUTES:
        _only(ref, {"name", *_ROUTE_LIMITS}, "reference")
        return make_route(name, **limits)
    if "x" in ref or "y" in ref:
        _only(ref, {"name", "x", "y"}, "reference")
        if "x" not in ref or "y" not in ref:
            raise ParameterError("configuration: reference: x and y go together")
        x, y = _string(ref, "x", "reference"), _string(ref, "y", "reference")
        if name is not None and name in TRAJECTORIES and (x, y) == TRAJECTORIES[name][:2]:
            return make_trajectory(name)
        return Trajectory.from_expressions(x, y, name=name or "custom")
    if name is not None and name in TRAJECTORIES:
        _only(ref, {"name"}, "reference")
        return make_trajectory(name)
    raise ParameterError(
        f"configuration: reference: expected a built-in name, x and y, "
        f"waypoints, csv, or a setpoint; got {dict(ref)!r}"
    )


#: The configuration's vectors (``x0``, ``x0_spread``): their default and the names of
#: their parts, which a dotted key may name (``x0.theta``).
_VECTORS: dict[str, tuple[Any, tuple[str, ...]]] = {
    f.name: (f.default, f.metadata["names"])
    for f in dataclasses.fields(RunConfig)
    if f.metadata.get("kind") == "vector"
}
