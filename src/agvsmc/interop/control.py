"""The AGV, its controllers and their closed loop as python-control systems.

* :func:`drive_ss`: the linear drive (Eq 33) as a continuous-time :func:`control.ss`,
  states ``v, dv_dt, theta, omega, domega_dt`` (m/s, m/s^2, rad, rad/s, rad/s^2), inputs
  ``u_left, u_right`` (V), outputs the states; :func:`drive_ss_discrete`: its exact
  zero-order-hold discretisation (:func:`control.sample_system`, ``method="zoh"``), the
  linear part of :class:`~agvsmc.plant.DiscretePlant`.
* :func:`plant_system`: the full nonlinear vehicle as a discrete-time
  :func:`control.nlsys` whose update is exactly :func:`agvsmc.plant.plant_step`: states
  and outputs ``X, Y, theta, v, dv_dt, omega, domega_dt``, inputs ``u_left, u_right`` (and,
  with ``load=True``, the load torques ``load_left, load_right``).
* :func:`controller_system`: any controller (any entry of
  :data:`agvsmc.control.CONTROLLERS`) as a discrete-time :func:`control.nlsys`: inputs the
  measured ``X .. domega_dt`` (the plant's output names), outputs ``u_left, u_right`` (or
  any :class:`~agvsmc.control.ControlOutput` signals), state the controller's memory
  flattened to floats (:func:`memory_vector`).
* :func:`closed_loop`: :func:`control.interconnect` of the two (signals connected by
  name); :func:`initial_state` is its state at rest at a pose.
* :func:`loop_margins`: the classical gain, phase and delay margins of each channel's
  loop (:func:`control.stability_margins`), the loop broken at the plant's input and
  linearised (:func:`control.linearize`) along the controller's reference. Simulated with
  :func:`control.input_output_response` at ``t_k = k T`` it reproduces
  :func:`agvsmc.simulate` to rounding.

Discrete-time semantics (python-control): the output at sample ``k`` is a function of the
state and the input at ``k``; the update gives the state at ``k + 1``. The controller's
output is its ``kernel_step`` of (memory ``k``, the reference at ``t_k``, measured state
``k``) and its update is the memory that step returns, so the controller has direct
feedthrough and the plant (output = state) has none, as in the simulator: the voltages
computed at ``t_k`` are held over ``[t_k, t_k + T)``.

This module alone imports python-control (``pip install agvsmc[control]``);
docs/interop-control.md has a worked example.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, NamedTuple, Sequence

import numpy as np

try:
    import control as ct
except ImportError as exc:  # pragma: no cover - exercised by a test with control hidden
    raise ImportError(
        "agvsmc.interop.control needs python-control (>= 0.10.1): pip install agvsmc[control]"
    ) from exc
if not hasattr(ct, "nlsys"):  # pragma: no cover - python-control before 0.10
    raise ImportError(
        f"agvsmc.interop.control needs python-control >= 0.10.1 (found "
        f"{getattr(ct, '__version__', '?')}): pip install agvsmc[control]"
    )

from ..control.base import (
    MAX_RATE_HZ,
    MIN_RATE_HZ,
    NO_HEADING,
    NO_REFERENCE,
    ControlOutput,
    Controller,
)
from ..errors import NumericalError, ParameterError
from ..paths.base import is_setpoint, reference_at
from ..plant.discrete import DiscretePlant, plant_step
from ..plant.frames import wrap_angle_scalar
from ..plant.vehicle import STATE_NAMES, State, VehicleParams, linear_model
from ..validation import POSITIVE, Interval, check_instance, check_int, check_real
from ..validation import echo as _show

__all__ = [
    "DRIVE_STATES",
    "VOLTAGES",
    "LOADS",
    "SIGNALS",
    "drive_ss",
    "drive_ss_discrete",
    "plant_system",
    "controller_system",
    "closed_loop",
    "initial_state",
    "memory_vector",
    "memory_from_vector",
    "LoopMargins",
    "CHANNELS",
    "loop_margins",
]

#: States (and outputs) of :func:`drive_ss`: m/s, m/s^2, rad, rad/s, rad/s^2.
DRIVE_STATES = ("v", "dv_dt", "theta", "omega", "domega_dt")
#: The armature voltages, V: the plant's inputs, the controller's outputs.
VOLTAGES = ("u_left", "u_right")
#: Load torque on each driven wheel, N m (``plant_system(load=True)``): it acts as the
#: armature voltage ``-k_R T_load``, as :class:`agvsmc.Disturbance` does in the simulator.
LOADS = ("load_left", "load_right")
#: The signals a controller block can output (:class:`~agvsmc.control.ControlOutput`).
SIGNALS = ControlOutput._fields

#: Kernel results remembered per controller block (python-control evaluates the output
#: several times per sample while it resolves the interconnection, then the update).
_CACHE_SIZE = 8


def _vehicle(vehicle: Any, name: str = "vehicle") -> VehicleParams:
    return VehicleParams() if vehicle is None else check_instance(vehicle, VehicleParams, name)


def _period(dt: Any) -> float:
    """A sample period of the controllers' range (10 Hz to 100 kHz)."""
    dt = check_real(dt, "dt", POSITIVE)
    if not 1.0 / MAX_RATE_HZ <= dt <= 1.0 / MIN_RATE_HZ:
        raise ParameterError(
            f"dt must be in [{1.0 / MAX_RATE_HZ:g}, {1.0 / MIN_RATE_HZ:g}] s "
            f"(10 Hz to 100 kHz), got {dt:g}"
        )
    return dt


def _name(name: Any) -> str:
    if not isinstance(name, str) or not name:
        raise ParameterError(f"name must be a non-empty string, got {_show(name)}")
    if "." in name:
        raise ParameterError(
            f"name must not contain '.' (python-control's separator of "
            f"system and signal), got {_show(name)}"
        )
    return name


def _controller(controller: Any) -> Controller:
    if not isinstance(controller, Controller):
        raise ParameterError(
            f"controller must be a Controller instance (e.g. "
            f"RunConfig(...).build_controller()), got {_show(controller)}"
        )
    return controller


def _signals(signals: Any) -> tuple[str, ...]:
    names = ", ".join(SIGNALS)
    if isinstance(signals, (str, bytes)) or not isinstance(signals, Sequence) or not signals:
        raise ParameterError(
            f"signals must be a non-empty sequence of names from {names}; got {_show(signals)}"
        )
    for s in signals:
        if not isinstance(s, str) or s not in SIGNALS:
            raise ParameterError(f"signals: unknown signal {_show(s)}; choose from {names}")
    if len(set(signals)) != len(signals):
        raise ParameterError(f"signals must not repeat a name, got {_show(tuple(signals))}")
    return tuple(signals)


# --- the linear drive ---------------------------------------------------------------------


def drive_ss(vehicle: VehicleParams | None = None, *, name: str = "drive"):
    """The linear drive (Eq 33) as a continuous-time state-space system.

    ``d/dt [v, dv/dt, theta, omega, domega/dt] = A [...] + B [u_L, u_R]``
    (:func:`agvsmc.plant.linear_model`), every state an output.

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The vehicle (default: the paper's).
    name : str
        The system's name.

    Returns
    -------
    control.StateSpace
        States and outputs :data:`DRIVE_STATES` (m/s, m/s^2, rad, rad/s, rad/s^2), inputs
        :data:`VOLTAGES` (V), ``dt = 0``.

    Raises
    ------
    ParameterError
        ``vehicle`` not a :class:`~agvsmc.plant.VehicleParams`, or a bad ``name``.
    """
    p = _vehicle(vehicle)
    A, B = linear_model(p)
    return ct.ss(
        A,
        B,
        np.eye(5),
        np.zeros((5, 2)),
        states=list(DRIVE_STATES),
        inputs=list(VOLTAGES),
        outputs=list(DRIVE_STATES),
        name=_name(name),
    )


def drive_ss_discrete(vehicle: VehicleParams | None = None, *, dt: float, name: str = "drive"):
    """The exact zero-order-hold discretisation of :func:`drive_ss` for the period ``dt``.

    ``x[k+1] = A_d x[k] + B_d u[k]`` with the voltages held over ``dt``; ``A_d`` is the
    block diagonal of :attr:`DiscretePlant.phi_v <agvsmc.plant.DiscretePlant>` and
    ``phi_a``, the columns of ``B_d`` are ``gam_v`` and ``-+gam_a`` (``u'_1 = u_L + u_R``,
    ``u'_2 = u_R - u_L``).

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The vehicle (default: the paper's).
    dt : float
        Sample period, s (> 0).
    name : str
        The system's name.

    Returns
    -------
    control.StateSpace
        Discrete time (``dt``), signals as :func:`drive_ss`.

    Raises
    ------
    ParameterError
        A bad ``vehicle``, ``dt`` or ``name``.
    """
    T = _period(dt)
    name = _name(name)
    return ct.sample_system(drive_ss(vehicle, name=name), T, method="zoh", name=name)


# --- the plant ----------------------------------------------------------------------------


def plant_system(
    vehicle: VehicleParams | None = None, *, dt: float, load: bool = False, name: str = "plant"
):
    """The full nonlinear vehicle as a discrete-time python-control system.

    Its update is :func:`agvsmc.plant.plant_step` on
    :meth:`DiscretePlant.from_params(vehicle, dt) <agvsmc.plant.DiscretePlant.from_params>`:
    the exact propagation over one period with the inputs held, the one the simulator uses.
    Its output is its state (no feedthrough).

    Parameters
    ----------
    vehicle : VehicleParams, optional
        The (true) vehicle (default: the paper's).
    dt : float
        Sample period, s (> 0).
    load : bool
        Add the inputs :data:`LOADS`, the load torque on each wheel (N m, held over the
        period; a positive load opposes the motion): the applied voltage is then
        ``u - k_R T_load``, as for :class:`agvsmc.Disturbance` in the simulator.
    name : str
        The system's name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete time (``dt``); states and outputs ``X, Y, theta, v, dv_dt, omega,
        domega_dt`` (m, m, rad, m/s, m/s^2, rad/s, rad/s^2; :class:`~agvsmc.plant.State`),
        inputs ``u_left, u_right`` (V) [, ``load_left, load_right`` (N m)].

    Raises
    ------
    ParameterError
        A bad ``vehicle``, ``dt``, ``load`` or ``name``, or a drive too stiff for ``dt``.
    """
    p = _vehicle(vehicle)
    T = _period(dt)
    if not isinstance(load, (bool, np.bool_)):
        raise ParameterError(f"load must be True or False, got {_show(load)}")
    dp = DiscretePlant.from_params(p, T)
    k_R = p.k_R

    if load:

        def update(t, x, u, params):
            u_l, u_r, load_l, load_r = u.tolist()
            return np.array(
                plant_step(dp, State(*x.tolist()), u_l - k_R * load_l, u_r - k_R * load_r)
            )
    else:

        def update(t, x, u, params):
            u_l, u_r = u.tolist()
            return np.array(plant_step(dp, State(*x.tolist()), u_l, u_r))

    inputs = list(VOLTAGES) + (list(LOADS) if load else [])
    return ct.nlsys(
        update,
        None,
        states=list(STATE_NAMES),
        inputs=inputs,
        outputs=list(STATE_NAMES),
        dt=T,
        name=_name(name),
    )


# --- the controller's memory as a state vector --------------------------------------------


def _leaf_kind(value: Any) -> str | None:
    if isinstance(value, (bool, np.bool_)):
        return "bool"
    if isinstance(value, numbers.Integral):
        return "int"
    if isinstance(value, numbers.Real):
        return "float"
    return None


def _layout(template: Any, path: str, names: list) -> Any:
    """The names of the leaves of ``template`` (appended to ``names``) and a function that
    rebuilds a record of its structure and field types from an iterator of floats."""
    kind = _leaf_kind(template)
    if kind == "bool":
        names.append(path)
        return lambda it: next(it) != 0.0
    if kind == "int":
        names.append(path)
        return lambda it: int(next(it))
    if kind == "float":
        names.append(path)
        return lambda it: float(next(it))
    if isinstance(template, tuple):
        cls = type(template)
        fields = getattr(cls, "_fields", None)
        if fields is not None:
            parts = [
                _layout(v, f"{path}_{f}" if path else f, names) for f, v in zip(fields, template)
            ]
            return lambda it: cls(*[part(it) for part in parts])
        parts = [_layout(v, f"{path}[{i}]", names) for i, v in enumerate(template)]
        return lambda it: tuple([part(it) for part in parts])
    raise ParameterError(
        f"controller: memory entry {path or '(the memory)'} is "
        f"{type(template).__name__}; a state holds numbers (bool, int, "
        f"float) and tuples of them"
    )


class _Memory:
    """The layout of a controller's memory: names of the flattened entries, rebuild."""

    __slots__ = ("names", "build", "size")

    def __init__(self, template: Any):
        if not isinstance(template, tuple):
            raise ParameterError(
                f"controller: initial_memory() must return a NamedTuple, "
                f"got {type(template).__name__}"
            )
        names: list[str] = []
        self.build = _layout(template, "", names)
        self.names = names
        self.size = len(names)

    def flatten(self, memory: Any) -> np.ndarray:
        out: list[float] = []
        try:
            _flatten_into(memory, out)
        except (TypeError, ValueError):
            raise ParameterError(
                f"controller: a memory must hold numbers and tuples of them, got {_show(memory)}"
            ) from None
        if len(out) != self.size:
            raise ParameterError(
                f"controller: the memory has {len(out)} entries, the initial memory {self.size}"
            )
        return np.array(out, dtype=float)

    def rebuild(self, values: Sequence[float]) -> Any:
        return self.build(iter(values))


def _flatten_into(value: Any, out: list) -> None:
    if isinstance(value, tuple):
        for v in value:
            _flatten_into(v, out)
    else:
        out.append(float(value))


def memory_vector(controller: Controller, memory: Any = None) -> np.ndarray:
    """A controller's memory as the state vector of :func:`controller_system`.

    Every number of the memory record (nested records and tuples depth first) as a float:
    a flag as 0 or 1, an integer exactly (up to 2**53).

    Parameters
    ----------
    controller : Controller
        The controller (its :meth:`~agvsmc.control.Controller.initial_memory` is the
        template).
    memory : NamedTuple, optional
        A memory of that controller (default: its initial memory).

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ParameterError
        Not a controller, or ``memory`` not shaped as the initial memory.
    """
    ctrl = _controller(controller)
    template = ctrl.initial_memory()
    return _Memory(template).flatten(template if memory is None else memory)


def memory_from_vector(controller: Controller, vector: Any) -> Any:
    """The controller's memory record from a state vector of :func:`controller_system`
    (the inverse of :func:`memory_vector`; field types as in the initial memory).

    Parameters
    ----------
    controller : Controller
        The controller.
    vector : array_like, shape (n,)
        The flattened memory.

    Returns
    -------
    NamedTuple
        Of the type of ``controller.initial_memory()``.

    Raises
    ------
    ParameterError
        Not a controller, or ``vector`` of the wrong length.
    """
    layout = _Memory(_controller(controller).initial_memory())
    try:
        values = np.asarray(vector, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(
            f"vector must be {layout.size} numbers (the controller's memory), got {_show(vector)}"
        ) from None
    if values.size != layout.size:
        raise ParameterError(
            f"vector must have {layout.size} entries (the controller's memory), got {values.size}"
        )
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ParameterError(
            f"vector entry {layout.names[bad[0]]} must be finite, got {values[bad[0]]:g}"
        )
    return layout.rebuild(values.tolist())


# --- the controller -----------------------------------------------------------------------


def controller_system(
    controller: Controller, *, signals: Sequence[str] = VOLTAGES, name: str = "controller"
):
    """A controller as a discrete-time python-control system (period ``controller.dt``).

    At sample ``k`` (time ``t``, as python-control passes it) the output is the
    controller class's ``kernel_step(design, memory[k], t, measured[k], xd, yd, hd)`` with
    the reference's derivatives and heading channel ``xd, yd, hd`` at ``t``
    (:func:`agvsmc.paths.reference_at`; none for a setpoint), and the update is the memory
    that step returns. The kernel is deterministic; its result is remembered for the few
    evaluations python-control makes per sample.

    Parameters
    ----------
    controller : Controller
        Any registered controller, e.g. ``RunConfig(...).build_controller()`` or
        :func:`agvsmc.make_controller`; its current memory is not used (the system's state
        is the memory, :func:`memory_vector` gives the initial one).
    signals : sequence of str
        Outputs, from :data:`SIGNALS` (default ``u_left, u_right``, V). A signal the
        controller leaves NaN (e.g. ``x_d`` for a setpoint) makes an interconnection
        fail: python-control sums every output into every input through its
        connection matrix.
    name : str
        The system's name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete time; inputs ``X, Y, theta, v, dv_dt, omega, domega_dt`` (the measured
        state, SI units), outputs ``signals``, states the memory entries
        (:func:`memory_vector`; names: the record's field names, ``outer_inner`` for a
        nested record, ``field[i]`` for a tuple).

    Raises
    ------
    ParameterError
        Not a controller, a memory that is not numbers and tuples, bad ``signals`` or
        ``name``.

    Notes
    -----
    If the control law overflows, the outputs are NaN (as in the simulator's loop); the
    update then raises :class:`~agvsmc.NumericalError` (in an interconnection
    python-control usually stops first, reporting an algebraic loop: NaN never compares
    equal).
    """
    ctrl = _controller(controller)
    signals = _signals(signals)
    layout = _Memory(ctrl.initial_memory())
    name = _name(name)
    design = ctrl.design
    kernel = ctrl.kernel_step
    reference = ctrl.reference
    setpoint = is_setpoint(reference)
    picks = [SIGNALS.index(s) for s in signals]
    failed = ControlOutput(*([math.nan] * len(SIGNALS)))
    cache: dict = {}

    def evaluate(t, x, u):
        key = (t, x.tobytes(), u.tobytes())
        hit = cache.get(key)
        if hit is not None:
            return hit
        t = float(t)
        memory = layout.rebuild(x.tolist())
        measured = State(*u.tolist())
        xd, yd, hd = (
            (NO_REFERENCE, NO_REFERENCE, NO_HEADING) if setpoint else reference_at(reference, t)
        )
        try:
            out, new = kernel(design, memory, t, measured, xd, yd, hd)
            new_x = layout.flatten(new)
        except (OverflowError, ZeroDivisionError, ValueError):  # (ValueError: a NaN, an
            out, new_x = failed, np.array(x, dtype=float)  # inf in math.cos, ...)
        if len(cache) >= _CACHE_SIZE:
            cache.clear()
        hit = cache[key] = (np.array([out[j] for j in picks]), out, new_x, measured)
        return hit

    def output(t, x, u, params):
        return evaluate(t, x, u)[0]

    def update(t, x, u, params):
        _, out, new_x, measured = evaluate(t, x, u)
        if not math.isfinite(out.u_left + out.u_right):
            state = ", ".join(f"{n}={v:.6g}" for n, v in zip(STATE_NAMES, measured))
            raise NumericalError(
                f"controller: non-finite voltages at t = {float(t):g} s for state {state}"
            )
        return new_x

    return ct.nlsys(
        update,
        output,
        states=list(layout.names),
        inputs=list(STATE_NAMES),
        outputs=list(signals),
        dt=ctrl.dt,
        name=name,
    )


# --- the closed loop ----------------------------------------------------------------------


def closed_loop(
    controller: Controller,
    *,
    plant: VehicleParams | None = None,
    load: bool = False,
    signals: Sequence[str] = VOLTAGES,
    name: str = "closed_loop",
):
    """The plant and the controller interconnected (:func:`control.interconnect`).

    The subsystems are :func:`plant_system` (named ``plant``, the true vehicle) and
    :func:`controller_system` (named ``controller``), connected by signal name: the plant's
    outputs ``X .. domega_dt`` to the controller's inputs, the controller's ``u_left,
    u_right`` to the plant's. The state is the plant's 7 then the controller's memory
    (:func:`initial_state`). Simulated with :func:`control.input_output_response` on the
    times ``t_k = k * controller.dt`` it is :func:`agvsmc.simulate` with exact sensors,
    no noise (and the same load).

    Parameters
    ----------
    controller : Controller
        Any registered controller (its ``vehicle`` is the nominal design, its ``dt`` the
        sample period).
    plant : VehicleParams, optional
        The true vehicle (default: the controller's nominal ``vehicle``).
    load : bool
        Inputs :data:`LOADS`, the load torque on each wheel, N m (default: no input).
    signals : sequence of str
        The controller's outputs (:func:`controller_system`), also outputs of the loop.
    name : str
        The system's name.

    Returns
    -------
    control.InterconnectedSystem
        Discrete time; outputs ``X, Y, theta, v, dv_dt, omega, domega_dt`` (SI units; the
        heading not wrapped) then ``signals``; inputs none or ``load_left, load_right``.

    Raises
    ------
    ParameterError
        A bad ``controller``, ``plant``, ``load``, ``signals`` or ``name``.
    """
    ctrl = _controller(controller)
    true = ctrl.vehicle if plant is None else check_instance(plant, VehicleParams, "plant")
    signals = _signals(signals)
    name = _name(name)
    if "u_left" not in signals or "u_right" not in signals:
        raise ParameterError(
            "signals of a closed loop must include u_left and u_right "
            f"(the plant's inputs), got {_show(signals)}"
        )
    P = plant_system(true, dt=ctrl.dt, load=load, name="plant")
    C = controller_system(ctrl, signals=signals, name="controller")
    inputs = list(LOADS) if load else []
    return ct.interconnect(
        [P, C], inputs=inputs, outputs=list(STATE_NAMES) + list(signals), dt=ctrl.dt, name=name
    )


def initial_state(controller: Controller, x0: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The state of :func:`closed_loop` at the start of a run.

    Parameters
    ----------
    controller : Controller
        The controller of the loop (its initial memory).
    x0 : sequence of 3 or 7 numbers
        The pose ``(X, Y, theta)`` (m, m, rad) at rest, the heading wrapped to
        ``(-pi, pi]`` as :func:`agvsmc.simulate` does; or a full
        :class:`~agvsmc.plant.State` (taken as given).

    Returns
    -------
    ndarray, shape (7 + n,)
        The plant's state then :func:`memory_vector` of the initial memory.

    Raises
    ------
    ParameterError
        Not a controller, or ``x0`` not 3 or 7 finite numbers.
    """
    ctrl = _controller(controller)
    if (
        isinstance(x0, (str, bytes))
        or not isinstance(x0, Sequence)
        and not isinstance(x0, np.ndarray)
    ):
        raise ParameterError(f"x0 must be X,Y,THETA (3 numbers) or a State (7), got {_show(x0)}")
    if len(x0) not in (3, 7):
        raise ParameterError(
            f"x0 must be X,Y,THETA (3 numbers) or a State (7), got {len(x0)} entries"
        )
    names = ("X", "Y", "theta") if len(x0) == 3 else STATE_NAMES
    values = [check_real(v, f"x0 entry {n}") for n, v in zip(names, x0)]
    if len(values) == 3:
        values = [values[0], values[1], wrap_angle_scalar(values[2]), 0.0, 0.0, 0.0, 0.0]
    return np.concatenate([np.array(values, dtype=float), memory_vector(ctrl)])


# --- classical margins ----------------------------------------------------------------

#: The loops :func:`loop_margins` breaks: the speed channel ``u'_1 = u_L + u_R`` and the
#: attitude channel ``u'_2 = u_R - u_L`` (Eq 33), each with the other closed; then both.
CHANNELS = ("speed", "attitude")


class LoopMargins(NamedTuple):
    """The classical margins of one channel's loop (SI units; ``channel`` ``both``: the
    delay margin of a delay common to both channels, the others NaN)."""

    channel: str  # "speed", "attitude" or "both"
    gain_margin: float  # the smallest gain margin (a factor; inf: none)
    phase_margin: float  # the phase margin at the crossover that sets the delay margin, deg
    crossover: float  # that crossover frequency, rad/s
    delay_margin: float  # the smallest delay that destabilises the loop, s
    delay_samples: float  # delay_margin over the period


def _settled(ctrl: Controller, true: VehicleParams, settle: float):
    """The closed loop run from the reference's pose at ``t = 0`` (at rest, facing along
    it) for ``settle`` s: the plant state, the memory, the time and the last output."""
    dp = DiscretePlant.from_params(true, ctrl.dt)
    ref = ctrl.reference
    xd, yd, hd = reference_at(ref, 0.0)
    x = State(xd[0], yd[0], math.atan2(yd[1], xd[1]), 0.0, 0.0, 0.0, 0.0)
    memory = ctrl.initial_memory()
    kernel, design = ctrl.kernel_step, ctrl.design
    n = max(1, int(round(settle / ctrl.dt)))
    for k in range(n):
        t = k * ctrl.dt
        xd, yd, hd = reference_at(ref, t)
        out, memory = kernel(design, memory, t, x, xd, yd, hd)
        x = plant_step(dp, x, out.u_left, out.u_right)
    t = n * ctrl.dt
    xd, yd, hd = reference_at(ref, t)
    out, _ = kernel(design, memory, t, x, xd, yd, hd)
    return x, memory, t, out


def loop_margins(
    controller: Controller,
    *,
    plant: VehicleParams | None = None,
    settle: float = 10.0,
    points: int = 20000,
) -> dict[str, LoopMargins]:
    """The classical margins of each channel of the closed loop along the reference, and
    the delay margin of a delay common to both (what a late drive does).

    The loop is run from rest at the reference's start for ``settle`` s (so that the
    error and the controller's memory settle), then :func:`plant_system` and
    :func:`controller_system` are linearised there (:func:`control.linearize`: central
    differences of the functions the simulator runs) and connected with the loop broken
    at the plant's input, in the channels of :data:`CHANNELS`, the other channel closed.
    On a straight line at constant speed the linearisation is the same at every time
    (the loop is invariant to a shift along the line); elsewhere it is the loop frozen at
    ``t = settle``. :func:`control.stability_margins` (``returnall=True``) gives every
    gain and phase crossing; a delay ``tau`` turns the phase at a crossover ``w`` by
    ``-w tau``, so the delay margin is the least ``(phase margin mod 360 deg) / w`` over
    the phase crossovers.

    Loop at a time, a channel's margin is that of a delay in that channel alone (the sum
    of the wheels' voltages late, their difference not). A drive delays both: ``both`` is
    the least delay at which ``det(I + exp(-j w tau) L(exp(j w T))) = 0``, from the
    eigenvalues of the 2 x 2 return ratio ``L`` (python-control's frequency response, at
    ``points`` frequencies up to Nyquist's): a characteristic locus that crosses the unit
    circle at ``w`` with angle ``phi`` gives ``tau = ((phi + pi) mod 2 pi) / w``. Where a
    controller couples the channels (a disturbance estimate that takes up any error of
    the input, in either channel) the two differ widely.

    A reaching law that is not differentiable at ``s = 0`` (``|s|^beta``, ``beta < 1``)
    is linearised by its secant at python-control's perturbation: the margins of such a
    law are those of that secant.

    Parameters
    ----------
    controller : Controller
        Any registered controller, built for its reference.
    plant : VehicleParams, optional
        The true vehicle (default: the controller's nominal one).
    settle : float
        Time run before linearising, s (above 0, at most 1000).
    points : int
        Frequencies of the common delay's search (log-spaced from 1e-4 of Nyquist's).

    Returns
    -------
    dict of str to LoopMargins
        By channel: ``speed``, ``attitude`` and ``both``.

    Raises
    ------
    ParameterError
        A bad ``controller``, ``plant`` or ``settle``.
    NumericalError
        The loop does not settle (non-finite states or voltages).
    """
    ctrl = _controller(controller)
    true = ctrl.vehicle if plant is None else check_instance(plant, VehicleParams, "plant")
    settle = check_real(settle, "settle", Interval(0.0, 1000.0, low_open=True, high_open=False))
    points = check_int(points, "points", Interval(100, 1e7, low_open=False, high_open=False))
    x, memory, t, out = _settled(ctrl, true, settle)
    if not (all(math.isfinite(v) for v in x) and math.isfinite(out.u_left + out.u_right)):
        raise NumericalError(f"loop_margins: the loop did not settle in {settle:g} s")
    u = np.array([out.u_left, out.u_right])
    P = ct.linearize(plant_system(true, dt=ctrl.dt), np.array(x, dtype=float), u)
    K = ct.linearize(controller_system(ctrl), memory_vector(ctrl, memory),
                     np.array(x, dtype=float), t=t)  # fmt: skip
    n_p, n_k = P.A.shape[0], K.A.shape[0]
    to_channels = np.array([[1.0, 1.0], [-1.0, 1.0]])  # (u_L, u_R) -> (u'_1, u'_2)
    A = np.block([[P.A, np.zeros((n_p, n_k))], [K.B @ P.C, K.A]])
    B = np.vstack([P.B @ np.linalg.inv(to_channels), np.zeros((n_k, 2))])
    C = to_channels @ np.hstack([K.D @ P.C, K.C])  # (the plant has no feedthrough)
    found = {}
    for j, name in enumerate(CHANNELS):
        other = 1 - j
        closed = A + np.outer(B[:, other], C[other, :])  # the other channel's loop closed
        loop = ct.ss(closed, B[:, [j]], -C[[j], :], 0.0, dt=ctrl.dt)  # negative feedback
        gm, pm, _, _, wp, _ = ct.stability_margins(loop, returnall=True)
        gm = np.atleast_1d(np.asarray(gm, dtype=float))
        best = (math.inf, math.nan, math.nan)
        for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wp)):
            if w > 0 and math.isfinite(p):
                tau = math.radians(p % 360.0) / w
                if tau < best[0]:
                    best = (tau, float(p), float(w))
        tau, p, w = best
        found[name] = LoopMargins(
            name, float(np.min(gm)) if gm.size else math.inf, p, w, tau, tau / ctrl.dt
        )
    nyquist = math.pi / ctrl.dt
    omega = np.geomspace(1e-4 * nyquist, nyquist * (1.0 - 1e-9), int(points))
    ratio = ct.frequency_response(ct.ss(A, B, -C, np.zeros((2, 2)), dt=ctrl.dt), omega)
    L = np.moveaxis(np.asarray(ratio.complex), -1, 0)  # (points, 2, 2)
    lam = np.linalg.eigvals(L)
    order = np.argsort(np.abs(lam), axis=1)  # sorted moduli are continuous in w
    lam = np.take_along_axis(lam, order, axis=1)
    tau_both = math.inf
    for i in range(2):
        mod = np.log(np.abs(lam[:, i]))
        for k in np.flatnonzero(np.sign(mod[:-1]) != np.sign(mod[1:])):
            f = mod[k] / (mod[k] - mod[k + 1])  # (the crossing, linear in log |lambda|)
            w = omega[k] + f * (omega[k + 1] - omega[k])
            phi = np.angle(lam[k, i]) + f * np.angle(lam[k + 1, i] / lam[k, i])
            tau_both = min(tau_both, ((phi + math.pi) % (2.0 * math.pi)) / w)
    found["both"] = LoopMargins("both", math.nan, math.nan, math.nan, tau_both, tau_both / ctrl.dt)
    return found
