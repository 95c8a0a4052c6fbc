"""What a controller is: the contract every controller follows, and the registry.

A controller is one module: a class derived from :class:`Controller` plus a call of
:func:`register_controller`. The class supplies

* ``Options``: the controller's own options, a validated record (a frozen dataclass of
  :class:`~agvsmc.validation.Validated`; default :class:`NoOptions`) whose fields are
  keyword arguments of the constructor. Configuration files (``[controller.options]``),
  ``summary.json``, study-file keys (``controller.options.gains.c0``), the command line
  (``--option``, and a record field's own flag such as ``--gain``) and the help are all
  generated from it;
* ``__init__(reference, *, vehicle, rate_hz, **options)``: the **design** from parameters
  (nominal vehicle, sample rate and the controller's own options), validated, stored as a
  named record (a ``NamedTuple`` of numbers, nested records and tuples) in :attr:`design`;
* :meth:`initial_memory`: the controller's state between samples (a ``NamedTuple``; a
  controller without memory returns an empty one);
* ``kernel_step``: a plain-float function ``kernel_step(design, memory, t, x, xd, yd, hd)``
  (a class attribute; an instance may set its own where its design needs another kernel
  and memory, as the SMC with a known input delay does: the loop binds ``ctrl.kernel_step``)
  returning ``(ControlOutput, memory)`` -- ``x`` the measured :class:`~agvsmc.plant.State`,
  ``xd, yd`` the reference's position and derivatives up to order 4 at ``t``, ``hd`` its
  heading channel (``Reference.heading``; :data:`~agvsmc.paths.NO_HEADING` where the path
  has none; :func:`agvsmc.control.reference.reference_motion` reads all three). It must use
  only :mod:`math`, named records, module constants and other compiled twins
  (:func:`agvsmc._jit.twin`), so that it compiles unchanged for the batch engine.

A registration (:func:`register_controller`) names a class with fixed constructor
arguments (a design variant), a label for reports, and whether ``compare`` runs it by
default; a run's choice of controller is a :class:`ControllerChoice`: a registered name and
an ``Options`` record.

The base class provides the rest of the contract: :meth:`reset`, :meth:`step` and
:meth:`step_detail` (input checks, the reference at ``t``, the call of ``kernel_step``),
and the closed loop (:mod:`agvsmc.sim.loop`) runs any registered controller in
:func:`agvsmc.simulate`, in the batch engine and compiled. docs/controller.md has the
contract and a worked example.
"""

from __future__ import annotations

import abc
import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping, NamedTuple, Sequence

from ..errors import NumericalError, ParameterError
from ..paths.base import NO_HEADING
from ..paths.base import check_reference, is_setpoint, reference_at
from ..plant.vehicle import STATE_NAMES, State, VehicleParams
from ..validation import (
    MAX_RATE_HZ,
    MIN_RATE_HZ,
    RATE_HZ,
    Interval,
    Validated,
    check_instance,
    check_real,
    echo,
)
from ..validation import echo as _short

__all__ = [
    "Controller",
    "ControlOutput",
    "ControllerSpec",
    "CONTROLLERS",
    "CONTROLLER_ALIASES",
    "register_controller",
    "make_controller",
    "controller_spec",
    "option_fields",
    "MIN_RATE_HZ",
    "MAX_RATE_HZ",
    "check_state",
    "NO_REFERENCE",
    "NO_HEADING",
    "NoOptions",
    "ControllerChoice",
    "TUNING_FACTOR",
    "around",
]

_RATE = RATE_HZ

#: A fair tuning (``compare --tune``) searches each option from this factor below to this
#: factor above the value the controller runs with (a log scale).
TUNING_FACTOR = 4.0


def around(
    value: float, factor: float = TUNING_FACTOR, within: Interval | None = None
) -> tuple[float, float]:
    """``(value / factor, value * factor)``: a tuning range centred (on a log scale) on
    ``value``, which it contains, cut to the option's admissible values ``within``.

    Parameters
    ----------
    value : float
        A positive option value.
    factor : float
        Greater than 1.
    within : Interval, optional
        The option's admissible values (an open bound is kept a relative 1e-9 inside).

    Returns
    -------
    (float, float)
    """
    value = check_real(value, "value", Interval(0.0, math.inf))
    factor = check_real(factor, "factor", Interval(1.0, math.inf))
    lo, hi = value / factor, value * factor
    if within is not None:
        low = within.low * (1 + 1e-9) if within.low_open else within.low
        high = within.high * (1 - 1e-9) if within.high_open else within.high
        lo, hi = max(lo, low), min(hi, high)
    return (lo, hi)


#: The reference argument of ``kernel_step`` for a setpoint (ignored there).
NO_REFERENCE = (0.0, 0.0, 0.0, 0.0, 0.0)


class ControlOutput(NamedTuple):
    """Everything one controller step computed (SI units).

    ``u_left, u_right`` are the voltages to apply (V, within the supply limit); the other
    fields are the controller's internal signals, NaN where a controller has no such
    signal (e.g. ``x_d``, ``y_d``, ``e_x``, ``e_y`` for a setpoint).
    """

    u_left: float
    u_right: float
    x_d: float
    y_d: float
    theta_d: float
    v_d: float
    e_x: float
    e_y: float
    e_theta: float
    e_v: float
    s3: float
    s4: float


def check_state(state: Any) -> State:
    """``state`` as a :class:`State` of 7 finite floats.

    Parameters
    ----------
    state : sequence of 7 numbers
        ``(X, Y, theta, v, dv/dt, omega, domega/dt)``.

    Returns
    -------
    State

    Raises
    ------
    ParameterError
        If ``state`` is not a sequence of 7 real numbers (strings, mappings, booleans and
        complex numbers are not), or an entry is not finite; the message names the entry.
    """
    if (type(state) is tuple or type(state) is State) and len(state) == 7:
        # fast path: seven finite floats
        for value in state:
            if type(value) is not float or not math.isfinite(value):
                break
        else:
            return state if type(state) is State else State(*state)
    names = ", ".join(STATE_NAMES)
    if (
        isinstance(state, (str, bytes, Mapping))
        or not hasattr(state, "__len__")
        or not hasattr(state, "__getitem__")
    ):
        raise ParameterError(
            f"state must be a sequence of 7 numbers ({names}), got {_short(state)}"
        )
    n = len(state)
    if n != 7:
        raise ParameterError(f"state must have 7 entries ({names}), got {n}")
    out = []
    for name, value in zip(STATE_NAMES, state):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ParameterError(f"state entry {name} must be a number, got {_short(value)}")
        try:
            x = float(value)
        except OverflowError:  # an integer beyond the float range
            x = math.inf
        if not math.isfinite(x):
            raise ParameterError(f"state entry {name} must be finite, got {_short(value)}")
        out.append(x)
    return State(*out)


def _show(state: Sequence[float]) -> str:
    return ", ".join(f"{n}={x:.6g}" for n, x in zip(STATE_NAMES, state))


@dataclass(frozen=True, kw_only=True)
class NoOptions(Validated):
    """The options of a controller that has none of its own."""

    label = "controller.options"


class Controller(abc.ABC):
    """Base class of the controllers (the contract is in the module documentation).

    Parameters
    ----------
    reference : Reference or Setpoint
        The path to track (or, if the controller supports it, inner-loop setpoints).
    vehicle : VehicleParams, optional
        Nominal parameters the controller is designed with (default: the paper's vehicle).
    rate_hz : float
        Sample rate, 10 Hz to 100 kHz.
    """

    #: The step as a plain-float function (see the module documentation).
    kernel_step: ClassVar[Callable]
    #: Whether the controller accepts a :class:`~agvsmc.paths.Setpoint`.
    supports_setpoint: ClassVar[bool] = False
    #: The controller's own options: a validated record whose fields are keyword
    #: arguments of the constructor (and attributes of the instance).
    Options: ClassVar[type[Validated]] = NoOptions
    #: Whether the constructor takes ``sensors=`` (what the controller is given: its
    #: design may depend on it, as the SMC's gain rule does); a run then passes its own.
    takes_sensors: ClassVar[bool] = False
    #: Whether the constructor takes ``drive_delay=`` (the run's input delay in samples,
    #: ``effects.delay``), which a design that predicts over the delay may know.
    takes_delay: ClassVar[bool] = False

    def __init__(self, reference, *, vehicle: VehicleParams | None = None, rate_hz: float = 1000.0):
        self.reference = check_reference(reference)
        if is_setpoint(reference) and not self.supports_setpoint:
            raise ParameterError(f"{type(self).__name__} needs a path, not a setpoint")
        self.vehicle = (
            VehicleParams()
            if vehicle is None
            else check_instance(vehicle, VehicleParams, "vehicle")
        )
        self.rate_hz = check_real(rate_hz, "rate_hz", _RATE)
        self._setpoint = is_setpoint(reference)
        self._memory: Any = None

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.rate_hz

    @property
    @abc.abstractmethod
    def design(self) -> NamedTuple:
        """The design as the kernel takes it (a named record of numbers)."""

    @abc.abstractmethod
    def initial_memory(self) -> NamedTuple:
        """The controller's memory at the start of a run."""

    @property
    def options(self) -> Validated:
        """The controller's own options as its :attr:`Options` record."""
        cls = type(self).Options
        return cls(**{name: getattr(self, name) for name in cls.field_names()})

    @property
    def memory(self) -> NamedTuple:
        """The controller's memory now (what the next step starts from)."""
        return self._memory

    def describe(self) -> dict:
        """The controller's configuration (JSON-ready)."""
        return {"controller": type(self).__name__}

    def tuning_space(self) -> dict[str, tuple[float, float]]:
        """What a fair tuning (``compare --tune``, docs/baselines.md) may change: option
        key (dotted, under ``controller.options.``) -> ``(low, high)``, searched on a log
        scale. Each range contains the value this instance runs with (its rule's), so a
        tuning can always return the rule. Default: nothing (the controller runs as
        designed).

        Returns
        -------
        dict
        """
        return {}

    def reset(self) -> None:
        """Return to the initial memory (call before a new run)."""
        self._memory = self.initial_memory()

    def step(self, t: float, state: Sequence[float]) -> tuple[float, float]:
        """Voltages ``(u_left, u_right)`` (V) for the measured ``state`` at time ``t`` (s).

        Parameters
        ----------
        t : float
            Time, s (the reference is evaluated there).
        state : sequence of 7 floats
            Measured ``(X, Y, theta, v, dv/dt, omega, domega/dt)``, SI units.

        Returns
        -------
        tuple of 2 floats

        Raises
        ------
        ParameterError
            If ``t`` or ``state`` is invalid (the message names the entry).
        NumericalError
            If the control law overflows or yields non-finite voltages for this state.
        """
        d = self.step_detail(t, state)
        return d.u_left, d.u_right

    def step_detail(self, t: float, state: Sequence[float]) -> ControlOutput:
        """As :meth:`step`, returning every signal of the step as a :class:`ControlOutput`.

        Parameters
        ----------
        t : float
            Time, s.
        state : sequence of 7 floats
            Measured state.

        Returns
        -------
        ControlOutput

        Raises
        ------
        ParameterError
            Bad ``t`` or ``state``, or the path returns a malformed or non-finite value.
        NumericalError
            If the control law overflows or yields non-finite voltages for this state.
        """
        if type(t) is not float or not math.isfinite(t):
            t = check_real(t, "t")
        x = check_state(state)
        xd: tuple[float, ...]
        yd: tuple[float, ...]
        hd: tuple[float, ...]
        if self._setpoint:
            xd = yd = NO_REFERENCE
            hd = NO_HEADING
        else:
            xd, yd, hd = reference_at(self.reference, t)
        try:
            out, memory = self.kernel_step(self.design, self._memory, t, x, xd, yd, hd)
        except (OverflowError, ZeroDivisionError):
            raise NumericalError(
                f"controller: the control law overflows float64 at t = {t:g} s for state {_show(x)}"
            ) from None
        if not math.isfinite(out.u_left + out.u_right):
            raise NumericalError(
                f"controller: non-finite voltages at t = {t:g} s for state {_show(x)}"
            )
        self._memory = memory
        return out


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: its class, fixed constructor arguments, a one-line
    description, its label in reports and whether ``compare`` runs it by default."""

    name: str
    cls: type[Controller]
    options: Mapping[str, Any]
    description: str
    label: str = ""
    compared: bool = True

    @property
    def options_type(self) -> type[Validated]:
        """The record of the options a run may set (the class's :attr:`Controller.Options`)."""
        return self.cls.Options

    @property
    def fixed(self) -> dict[str, Any]:
        """The fields of :attr:`options_type` that the registration fixes (``smc-sign``'s
        constant law)."""
        fields = self.options_type.field_names()
        return {k: v for k, v in self.options.items() if k in fields}

    def build(self, reference, **kwargs) -> Controller:
        """An instance for ``reference``.

        Parameters
        ----------
        reference : Reference or Setpoint
            What to track.
        **kwargs
            ``vehicle``, ``rate_hz`` and the class's options (the registered ones win).

        Returns
        -------
        Controller
        """
        return self.cls(reference, **{**kwargs, **self.options})


#: Registered controllers by name (``controller=`` of simulate, ``--controller``).
CONTROLLERS: dict[str, ControllerSpec] = {}
#: Other names of registered controllers: ``smc`` is the SMC as built (``discrete``).
CONTROLLER_ALIASES: dict[str, str] = {"smc": "discrete"}


def register_controller(
    name: str,
    cls: type,
    *,
    description: str,
    label: str | None = None,
    compared: bool = True,
    **options: Any,
) -> None:
    """Register ``cls`` (a :class:`Controller`) under ``name``, built with ``options``.

    Parameters
    ----------
    name : str
        Registry name (``controller=name``, ``--controller name``).
    cls : type
        The controller class.
    description : str
        One line for help texts.
    label : str, optional
        How reports name it (default: ``name``).
    compared : bool
        Whether ``compare`` runs it by default (default true).
    **options
        Keyword arguments always passed to ``cls`` for this name (e.g. a design variant).
    """
    if name in CONTROLLERS:
        raise RuntimeError(f"controller {name!r} registered twice")
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"{cls!r} is not a Controller")
    record = getattr(cls, "Options", None)
    if not (isinstance(record, type) and issubclass(record, Validated)):
        raise TypeError(f"{cls.__name__}.Options must be a Validated record")
    CONTROLLERS[name] = ControllerSpec(
        name, cls, dict(options), description, label or name, bool(compared)
    )


@dataclass(frozen=True)
class ControllerChoice:
    """A run's controller: a registered ``name`` and its ``options`` record (the class's
    :attr:`Controller.Options`; a table of them, or None for the defaults, is read into
    it). Options the registration fixes (``smc-sign``'s constant law) take the fixed value;
    another value is refused.

    Build one with :meth:`of` from a name, a ``{"name", "options"}`` table, a choice or a
    controller instance.
    """

    name: str
    options: Any = None

    def __post_init__(self) -> None:
        spec = controller_spec(self.name)
        object.__setattr__(self, "name", spec.name)  # an alias: the registered name
        record = spec.options_type
        options = self.options
        given: set = set()  # options a table names (a record's may be its defaults)
        if options is None:
            options = record()
        elif isinstance(options, Mapping):
            given = set(options)
            options = record.from_dict(options)
        elif not isinstance(options, record):
            raise ParameterError(
                f"controller.options: the controller {spec.name} takes a "
                f"table of its options ({_names(record)}), got "
                f"{echo(options)}"
            )
        fixed = spec.fixed
        if fixed:
            default = record()
            for key, value in fixed.items():
                mine = getattr(options, key)
                if mine != value and (key in given or mine != getattr(default, key)):
                    raise fixed_error(spec, key)
            options = dataclasses.replace(options, **fixed)
        object.__setattr__(self, "options", options)

    @property
    def spec(self) -> ControllerSpec:
        """The registration."""
        return CONTROLLERS[self.name]

    @classmethod
    def of(cls, value: Any) -> "ControllerChoice":
        """A choice from a registered name, a ``{"name": ..., "options": {...}}`` table, a
        choice, or a controller instance built by a registration (its class and fixed
        arguments name it; its options are the instance's).

        Parameters
        ----------
        value : str, mapping, ControllerChoice or Controller
            What names the controller.

        Returns
        -------
        ControllerChoice

        Raises
        ------
        ParameterError
            An unknown name, a bad table, or an instance no registration builds.
        """
        if isinstance(value, ControllerChoice):
            return value
        if isinstance(value, Controller):
            return cls(_registered_name(value), value.options)
        if isinstance(value, Mapping):
            extra = sorted(str(k) for k in set(value) - {"name", "options"})
            if extra:
                raise ParameterError(
                    f"configuration: controller: unknown key {extra[0]!r}; "
                    f"choose from name, options"
                )
            name = value.get("name", "discrete")  # as a missing controller: the default
            if not isinstance(name, str):
                raise ParameterError(
                    f"configuration: controller: name must be a registered "
                    f"controller's name, got {echo(name)}"
                )
            return cls(name, value.get("options"))
        if not isinstance(value, str):
            raise ParameterError(
                f"controller must be a registered controller's name, a "
                f"{{name, options}} table or a controller, got {echo(value)}"
            )
        return cls(value)

    def as_dict(self) -> dict[str, Any]:
        """``{"name": ..., "options": {...}}`` (JSON-ready)."""
        return {"name": self.name, "options": self.options.as_dict()}

    def for_controller(self, name: str, **given: Any) -> "ControllerChoice":
        """The choice of another controller ``name`` carrying this one's options that it
        shares (same field, same kind of value; not a value this registration fixes), the
        others at their defaults; ``given`` options win. What ``name``'s registration fixes
        is its own (``smc-sign``'s law).

        Parameters
        ----------
        name : str
            A registered controller.
        **given
            Options of ``name`` that take precedence.

        Returns
        -------
        ControllerChoice
        """
        other = controller_spec(name)
        record = other.options_type
        fixed = self.spec.fixed
        carried: dict[str, Any] = {}
        for f in record.declared_fields():
            if f.name in other.fixed:
                continue
            if f.name in given:
                carried[f.name] = given[f.name]
            elif f.name in self.options.field_names() and f.name not in fixed:
                value = getattr(self.options, f.name)
                kind = f.metadata.get("cls")
                if kind is None or isinstance(value, kind):
                    carried[f.name] = value
        unknown = sorted(set(given) - {f.name for f in record.declared_fields()})
        if unknown:
            raise ParameterError(
                f"{unknown[0]}: the controller {other.name} does not take "
                f"it (its options: {_names(record)})"
            )
        return ControllerChoice(other.name, record(**carried))

    def build(
        self,
        reference,
        *,
        vehicle: VehicleParams | None = None,
        rate_hz: float = 1000.0,
        sensors: Any = None,
        delay: float = 0.0,
    ) -> Controller:
        """The controller for ``reference``.

        Parameters
        ----------
        reference : Reference or Setpoint
            What to track.
        vehicle : VehicleParams, optional
            The nominal vehicle of the design.
        rate_hz : float
            Sample rate, Hz.
        sensors : Sensors, optional
            What the controller is given (default: the exact state); passed on to a
            controller that :attr:`~Controller.takes_sensors`.
        delay : float
            The run's input delay, samples (``effects.delay``); passed on to a controller
            that :attr:`~Controller.takes_delay`.

        Returns
        -------
        Controller
        """
        kwargs = {name: getattr(self.options, name) for name in self.options.field_names()}
        if self.spec.cls.takes_sensors:
            kwargs["sensors"] = sensors
        if self.spec.cls.takes_delay:
            kwargs["drive_delay"] = delay
        return self.spec.build(reference, vehicle=vehicle, rate_hz=rate_hz, **kwargs)


def fixed_error(spec: ControllerSpec, key: str) -> ParameterError:
    """The error of another value for an option the registration ``spec`` fixes."""
    value = spec.fixed[key]
    free = {k: v for k, v in spec.options.items() if k not in spec.fixed}
    twin = next(
        (s.name for s in CONTROLLERS.values() if s.cls is spec.cls and dict(s.options) == free),
        None,
    )
    hint = f" (e.g. {twin})" if twin else ""
    return ParameterError(
        f"{key}: the controller {spec.name} fixes it ({_describe(value)}); "
        f"for another {key} choose another controller{hint}"
    )


def _names(record: type[Validated]) -> str:
    return ", ".join(record.field_names()) or "none"


def _describe(value: Any) -> str:
    name = getattr(value, "name", None)
    if isinstance(name, str) and isinstance(value, Validated):  # a law: its parameters
        params = ", ".join(f"{k} = {v:g}" for k, v in value.as_dict().items())
        return f"the {name} law, {params}" if params else f"the {name} law"
    return echo(value)


def _registered_name(controller: Controller) -> str:
    """The registration that builds ``controller`` as it is: its class, and every argument
    any registration of the class fixes (``mode``, ``estimator``, ``switching`` ...) as the
    instance has it, those a registration leaves free at what the class makes of them by
    default (compared on an instance the registration builds); of several, the one that
    fixes the most (an ``smc-sign`` is not a ``continuous-switching`` with its law)."""
    cls = type(controller)
    specs = sorted(
        (spec for spec in CONTROLLERS.values() if spec.cls is cls),
        key=lambda spec: -len(spec.options),
    )
    keys = {key for spec in specs for key in spec.options}
    options = {name: getattr(controller, name) for name in cls.Options.field_names()}
    for spec in specs:
        try:
            probe = spec.build(
                controller.reference,
                vehicle=controller.vehicle,
                rate_hz=controller.rate_hz,
                **options,
            )
        except ParameterError:
            continue
        if all(getattr(probe, key, _MISSING) == getattr(controller, key, _MISSING) for key in keys):
            return spec.name
    raise ParameterError(
        f"controller: no registration builds this {cls.__name__} (register_controller it first)"
    )


_MISSING = object()


def controller_spec(name: str) -> ControllerSpec:
    """The registered controller ``name``.

    Parameters
    ----------
    name : str
        A name of :data:`CONTROLLERS` or of :data:`CONTROLLER_ALIASES`.

    Returns
    -------
    ControllerSpec

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the registered ones).
    """
    spec = CONTROLLERS.get(CONTROLLER_ALIASES.get(name, name)) if isinstance(name, str) else None
    if spec is None:
        raise ParameterError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    return spec


def option_fields() -> list[tuple[Any, list[str]]]:
    """Every field of the registered controllers' ``Options`` records that declares how it
    is set (``kind`` in its metadata), once by name, with the controllers that take it:
    what ``--help``, the command line's option flags and ``compare``'s options are made of.

    Returns
    -------
    list of (dataclasses.Field, list of str)
        In registration order.
    """
    fields: dict[str, tuple[Any, list[str]]] = {}
    for name, spec in CONTROLLERS.items():
        for f in spec.options_type.declared_fields():
            if "kind" in f.metadata:
                fields.setdefault(f.name, (f, []))[1].append(name)
    return list(fields.values())


def make_controller(name: str, reference, **kwargs) -> Controller:
    """Build the registered controller ``name`` for ``reference``.

    Parameters
    ----------
    name : str
        A name of :data:`CONTROLLERS`.
    reference : Reference or Setpoint
        What to track.
    **kwargs
        ``vehicle``, ``rate_hz`` and the controller's own options.

    Returns
    -------
    Controller

    Raises
    ------
    ParameterError
        Unknown name or invalid option.
    """
    return controller_spec(name).build(reference, **kwargs)
