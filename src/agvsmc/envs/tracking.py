"""The trajectory-tracking task as a Gymnasium environment: :class:`AGVTrackingEnv`.

One differential-drive AGV (:mod:`agvsmc.plant`) follows a reference path
(:mod:`agvsmc.paths`) at a fixed control rate. The agent sets the two armature voltages,
held over one sample period (zero-order hold, the exact discretisation of
:func:`agvsmc.plant.plant_step`, as in :func:`agvsmc.simulate`), or, with
``residual=True``, a correction added to the voltages of a registered controller (by
default the discrete-time SMC). The step/reset contract is in the class documentation;
docs/gym.md has the whole task, the batched :class:`~agvsmc.envs.AGVTrackingVectorEnv`
and the numbers.

The equations of one sample (controller, voltages, plant, observation, reward,
termination) are the plain-float functions ``_env_*`` below, written once: this
environment runs them as Python, the vector environment (:mod:`agvsmc.envs.vector`)
compiles the very same code with numba through :func:`agvsmc._jit.bound` (the name
``controller_step`` bound to the base controller's ``kernel_step``, as in the closed loop
of :mod:`agvsmc.sim.loop`).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Mapping, NamedTuple, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import _jit
from ..control.inner_loop import saturate
from ..control.base import MAX_RATE_HZ, MIN_RATE_HZ, controller_spec, make_controller
from ..errors import NumericalError, ParameterError
from ..paths.base import REST_SPEED, check_reference, is_setpoint, sample_reference
from ..paths.trajectories import make_trajectory
from ..sim.config import sample_count
from ..sim.loop import plant_record, python_step as _python_step, vehicle_coefficients
from ..plant.discrete import DiscretePlant, plant_step, quadrature_nodes
from ..plant.frames import wrap_angle_scalar
from ..plant.vehicle import MIN_ELECTRICAL_TIME_CONSTANT, PHYSICAL, State, VehicleParams
from ..validation import (
    POSITIVE,
    Interval,
    _show,
    check_flag,
    check_instance,
    check_int,
    check_real,
)

__all__ = [
    "AGVTrackingEnv",
    "TrackingSpec",
    "observation_names",
    "STATUS_NAMES",
    "DEFAULT_RATE_HZ",
    "DEFAULT_DURATION",
    "OBS_LIMIT",
    "MAX_PREVIEW",
    "MAX_EPISODE_SAMPLES",
    "MAX_RANDOMIZE",
]

#: Default control rate, Hz (the SMC's discrete design tracks as well at 100 Hz as at
#: 1 kHz, and an episode of 20 s is then 2,000 steps).
DEFAULT_RATE_HZ = 100.0
#: Episode length, s, of a path without an end (an expression trajectory).
DEFAULT_DURATION = 20.0
#: The observation's finite envelope (every entry but the heading error and the base
#: voltages): observations are clipped to +-OBS_LIMIT (m, m/s, rad/s, ...); gymnasium's
#: checker refuses infinite bounds.
OBS_LIMIT = 1e6
#: Most preview times.
MAX_PREVIEW = 16
#: Longest episode, in samples.
MAX_EPISODE_SAMPLES = 1_000_000
#: Largest relative spread of the randomised vehicle parameters.
MAX_RANDOMIZE = 0.5

#: ``info["status"]`` of a step: on track; lost tracking (position error above
#: ``max_error``); the state became non-finite (the last finite state is kept); the base
#: controller's voltages became non-finite (residual only). All but the first terminate.
STATUS_NAMES = ("ok", "lost tracking", "state not finite", "controller not finite")
ENV_STATUS_OK, ENV_STATUS_LOST, ENV_STATUS_STATE, ENV_STATUS_CONTROL = 0, 1, 2, 3
#: Columns of the reference's motion grid: path heading (rad), speed (m/s), yaw rate (rad/s).
ENV_PATH_COLUMNS = 3
#: The first preview entry of an observation.
ENV_PREVIEW_AT = 9

_RATE = Interval(MIN_RATE_HZ, MAX_RATE_HZ, low_open=False, high_open=False)
_SPREAD = Interval(0.0, MAX_RANDOMIZE, low_open=False, high_open=False)
_PREVIEW_TIME = Interval(0.0, 3600.0, low_open=False, high_open=False)


class TrackingSpec(NamedTuple):
    """What the sample functions of an environment need besides the arrays (SI units)."""

    n: int  # samples of an episode (it ends at t = n T)
    T: float  # sample period, s
    u_max: float  # supply limit, V (the action and the voltages are clipped to it)
    residual: bool  # the action corrects the base controller's voltages
    randomized: bool  # each episode draws its own vehicle (one plant per environment)
    max_error: float  # lost tracking beyond this position error, m
    w_position: float  # reward weights: 1/(m^2 s), 1/(rad^2 s), 1/s
    w_heading: float
    w_voltage: float
    n_preview: int  # preview times
    obs_limit: float  # the observation's envelope (OBS_LIMIT)


def observation_names(n_preview: int, residual: bool) -> tuple[str, ...]:
    """The names of the observation's entries, in order (see :class:`AGVTrackingEnv`).

    Parameters
    ----------
    n_preview : int
        Number of preview times.
    residual : bool
        Whether the base controller's voltages are appended.

    Returns
    -------
    tuple of str
    """
    names = [
        "e_along",
        "e_lateral",
        "e_theta",
        "v",
        "omega",
        "dv_dt",
        "domega_dt",
        "v_ref",
        "omega_ref",
    ]
    for j in range(n_preview):
        names += [f"preview{j}_along", f"preview{j}_lateral"]
    if residual:
        names += ["base_left", "base_right"]
    return tuple(names)


# --------------------------------------------------------------------------------------
# One sample, as plain-float functions (run as Python here, compiled in .vector)


def controller_step(design, memory, t, x, xd, yd, hd):
    """Placeholder for the base controller's ``kernel_step`` (bound by :func:`_jit.bound`)."""
    raise NotImplementedError("bound to a controller's kernel_step by agvsmc._jit.bound")


def _env_control(spec, design, memory, x, k, ref):
    """The base controller at sample ``k`` for the state ``x``: ``(u_left, u_right, memory,
    finite)`` (zeros and the memory unchanged without ``residual``)."""
    if not spec.residual:
        return 0.0, 0.0, memory, True
    row = ref[k]
    xd = (float(row[0]), float(row[1]), float(row[2]), float(row[3]), float(row[4]))
    yd = (float(row[5]), float(row[6]), float(row[7]), float(row[8]), float(row[9]))
    hd = (float(row[10]), float(row[11]), float(row[12]), float(row[13]), float(row[14]))
    out, memory = controller_step(design, memory, k * spec.T, x, xd, yd, hd)
    finite = math.isfinite(out.u_left) and math.isfinite(out.u_right)
    return out.u_left, out.u_right, memory, finite


def _env_errors(x, k, ref, path):
    """The reference at sample ``k`` seen from the vehicle ``x``: ``(e_along, e_lateral,
    e_theta)`` (m, m, rad; the heading error wrapped to ``(-pi, pi]``)."""
    c = math.cos(x.theta)
    s = math.sin(x.theta)
    dx = float(ref[k, 0]) - x.X
    dy = float(ref[k, 5]) - x.Y
    return (c * dx + s * dy, c * dy - s * dx, wrap_angle_scalar(float(path[k, 0]) - x.theta))


def _env_clip(value, limit):
    """``value`` clipped to ``[-limit, limit]``."""
    return min(max(value, -limit), limit)


def _env_observe(spec, x, k, base_l, base_r, ref, path, preview, out):
    """Write the observation of the state ``x`` at sample ``k`` into ``out``."""
    lim = spec.obs_limit
    e_a, e_l, e_th = _env_errors(x, k, ref, path)
    out[0] = _env_clip(e_a, lim)
    out[1] = _env_clip(e_l, lim)
    out[2] = e_th
    out[3] = _env_clip(x.v, lim)
    out[4] = _env_clip(x.omega, lim)
    out[5] = _env_clip(x.dv_dt, lim)
    out[6] = _env_clip(x.domega_dt, lim)
    out[7] = _env_clip(float(path[k, 1]), lim)
    out[8] = _env_clip(float(path[k, 2]), lim)
    c = math.cos(x.theta)
    s = math.sin(x.theta)
    for j in range(spec.n_preview):
        dx = float(preview[k, 2 * j]) - x.X
        dy = float(preview[k, 2 * j + 1]) - x.Y
        out[ENV_PREVIEW_AT + 2 * j] = _env_clip(c * dx + s * dy, lim)
        out[ENV_PREVIEW_AT + 2 * j + 1] = _env_clip(c * dy - s * dx, lim)
    if spec.residual:
        at = ENV_PREVIEW_AT + 2 * spec.n_preview
        out[at] = base_l / spec.u_max
        out[at + 1] = base_r / spec.u_max


def _env_advance(spec, design, memory, plant, x, k, base_l, base_r, a_l, a_r, ref, path):
    """One step from the state ``x`` at sample ``k``: the voltages (the action, added to the
    base voltages if residual, clipped at ``u_max``), the exact plant step,
    the reward and termination at sample ``k + 1``, and the base controller there.

    Returns ``(state, memory, base_l, base_r, u_l, u_r, reward, terminated, truncated,
    status)``.
    """
    u_max = spec.u_max
    if spec.residual:
        u_l = saturate(base_l + a_l, u_max)
        u_r = saturate(base_r + a_r, u_max)
    else:
        u_l = saturate(a_l, u_max)
        u_r = saturate(a_r, u_max)
    status = ENV_STATUS_OK
    new = plant_step(plant, x, u_l, u_r)
    if not math.isfinite(new.X + new.Y + new.theta + new.v + new.dv_dt + new.omega + new.domega_dt):
        new = x  # the last finite state
        status = ENV_STATUS_STATE
    k1 = k + 1
    e_a, e_l, e_th = _env_errors(new, k1, ref, path)
    e2 = e_a * e_a + e_l * e_l
    q_l = u_l / u_max
    q_r = u_r / u_max
    reward = -spec.T * (
        spec.w_position * e2
        + spec.w_heading * e_th * e_th
        + spec.w_voltage * (q_l * q_l + q_r * q_r)
    )
    if status == ENV_STATUS_OK and not e2 <= spec.max_error * spec.max_error:
        status = ENV_STATUS_LOST
    b_l, b_r, memory, finite = _env_control(spec, design, memory, new, k1, ref)
    if not finite:
        b_l = 0.0
        b_r = 0.0
        if status == ENV_STATUS_OK:
            status = ENV_STATUS_CONTROL
    terminated = status != ENV_STATUS_OK
    if terminated:  # as if the error stayed at max_error for the rest of the episode
        reward -= spec.T * spec.w_position * spec.max_error * spec.max_error * (spec.n - k1)
    truncated = k1 >= spec.n
    return new, memory, b_l, b_r, u_l, u_r, reward, terminated, truncated, status


_ENV_FUNCTIONS = (_env_control, _env_errors, _env_clip, _env_observe, _env_advance)


# --------------------------------------------------------------------------------------
# The validated set-up shared by the single and the vector environment


def _reference(reference):
    if isinstance(reference, str):
        return make_trajectory(reference)
    if is_setpoint(reference):
        raise ParameterError(
            "reference must be a path, not a Setpoint (the environment tracks positions)"
        )
    return check_reference(reference)


#: Largest start spread (m, rad) and reward weight accepted (beyond them a reward is not
#: finite in double precision).
_START_SPREAD = Interval(0.0, 1e3, low_open=False, high_open=False)
_WEIGHT = Interval(0.0, 1e6, low_open=False, high_open=False)


def _pair(value, name: str, what: str) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ParameterError(f"{name} must be {what}, got {value!r}")
    return (
        check_real(value[0], f"{name}[0]", _START_SPREAD),
        check_real(value[1], f"{name}[1]", _START_SPREAD),
    )


def _preview(value) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ParameterError(f"preview must be a sequence of times (s), got {value!r}")
    if len(value) > MAX_PREVIEW:
        raise ParameterError(f"preview must have at most {MAX_PREVIEW} times, got {len(value)}")
    return tuple(check_real(v, f"preview[{j}]", _PREVIEW_TIME) for j, v in enumerate(value))


def _path_motion(ref: np.ndarray) -> np.ndarray:
    """Per sample: the path's heading (rad; its heading channel where it has one, else held
    where it rests, the first moving heading before it starts, 0 if it never moves), signed
    speed (m/s; negative backwards) and yaw rate (rad/s)."""
    vx, vy, ax, ay = ref[:, 1], ref[:, 6], ref[:, 2], ref[:, 7]
    speed2 = vx * vx + vy * vy
    moving = np.sqrt(speed2) > REST_SPEED
    heading = np.zeros(len(ref))
    if np.any(moving):
        idx = np.where(moving, np.arange(len(ref)), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(moving))
        idx[:first] = first
        theta = np.arctan2(vy, vx)
        heading = theta[idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        omega = np.where(moving, (vx * ay - vy * ax) / np.where(moving, speed2, 1.0), 0.0)
    given = ~np.isnan(ref[:, 10])
    out = np.empty((len(ref), ENV_PATH_COLUMNS))
    out[:, 0] = np.where(given, ref[:, 10], heading)
    out[:, 1] = np.sqrt(speed2) * np.where(given, ref[:, 14], 1.0)
    out[:, 2] = np.where(given, ref[:, 11], omega)
    return out


class _Setup:
    """The validated options of an environment and what they imply: the reference grids,
    the base controller, the nominal plant, the spaces."""

    def __init__(
        self,
        owner: str,
        reference,
        rate_hz,
        episode_duration,
        residual,
        controller,
        controller_options,
        vehicle,
        randomize_vehicle,
        start_spread,
        preview,
        max_error,
        reward_weights,
        render_mode,
    ):
        self.reference = _reference(reference)
        self.rate_hz = check_real(rate_hz, "rate_hz", _RATE)
        T = self.T = 1.0 / self.rate_hz
        if episode_duration is None:
            end = getattr(self.reference, "end_time", None)
            # (the ignore: numbers.Real declares < and <= only; each concrete real has >)
            duration = (
                float(end)
                if isinstance(end, numbers.Real)
                and not isinstance(end, bool)
                and math.isfinite(end)
                and (end > 0.0)  # type: ignore[operator]
                else DEFAULT_DURATION
            )
        else:
            duration = check_real(episode_duration, "episode_duration", POSITIVE)
        n = sample_count(duration, self.rate_hz)  # inf for 1e308 s: refused below
        if n < 1:
            raise ParameterError(
                f"episode_duration must cover at least one sample period "
                f"({T:g} s), got {duration:g}"
            )
        if n > MAX_EPISODE_SAMPLES:
            raise ParameterError(
                f"episode_duration * rate_hz must be at most "
                f"{MAX_EPISODE_SAMPLES:g} samples, got {n:g}"
            )
        assert isinstance(n, int)  # (inf refused above)
        self.n = n
        self.duration = n * T
        self.residual = check_flag(residual, "residual")
        if controller_options is None:
            controller_options = {}
        elif not isinstance(controller_options, Mapping):
            raise ParameterError(
                f"controller_options must be a mapping of the controller's "
                f"options, got {controller_options!r}"
            )
        self.controller_name = controller
        controller_spec(controller)  # a registered name (the message lists them)
        self.vehicle = (
            VehicleParams()
            if vehicle is None
            else check_instance(vehicle, VehicleParams, "vehicle")
        )
        try:
            self.controller = make_controller(
                controller,
                self.reference,
                vehicle=self.vehicle,
                rate_hz=self.rate_hz,
                **dict(controller_options),
            )
        except TypeError as exc:  # an option the controller does not take
            raise ParameterError(f"controller_options: {exc}") from None
        self.controller_cls = type(self.controller)
        self.design = self.controller.design
        self.memory0 = self.controller.initial_memory()
        self.randomize = check_real(randomize_vehicle, "randomize_vehicle", _SPREAD)
        self._check_randomized()
        self.start_spread = _pair(
            start_spread, "start_spread", "(position m, heading rad): two numbers >= 0"
        )
        self.preview = _preview(preview)
        self.max_error = check_real(max_error, "max_error", POSITIVE)
        if (
            isinstance(reward_weights, (str, bytes))
            or not hasattr(reward_weights, "__len__")
            or len(reward_weights) != 3
        ):
            raise ParameterError(
                f"reward_weights must be (position 1/m^2, heading 1/rad^2, "
                f"voltage) weights: three numbers >= 0, got "
                f"{reward_weights!r}"
            )
        self.reward_weights = tuple(
            check_real(w, f"reward_weights[{j}]", _WEIGHT) for j, w in enumerate(reward_weights)
        )
        if render_mode is not None and render_mode != "ansi":
            raise ParameterError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode

        # the reference at every sample, as the controller object samples it (so that a
        # residual episode with zero action is agvsmc.simulate of the same case)
        t = np.arange(n + 1) * T
        self.ref = sample_reference(self.reference, t, vectorized=False)
        self.path = _path_motion(self.ref)
        P = len(self.preview)
        self.preview_grid = np.empty((n + 1, 2 * P))
        for j, tau in enumerate(self.preview):
            rows = sample_reference(self.reference, t + tau)
            self.preview_grid[:, 2 * j] = rows[:, 0]
            self.preview_grid[:, 2 * j + 1] = rows[:, 5]
        self.center = (float(self.ref[0, 0]), float(self.ref[0, 5]), float(self.path[0, 0]))

        # the nominal plant; a randomised vehicle is discretised on the same nodes, as a
        # vehicle of a batch is (agvsmc.sim.loop.vehicle_coefficients, plant_record)
        self.node_tau, self.node_w = quadrature_nodes(self.vehicle, T)
        nominal = DiscretePlant.from_params(self.vehicle, T)
        self.nominal_plant = nominal
        # (its arrays, as vehicle_coefficients gives them: the vector environment's store)
        self.nominal_coefficients = tuple(
            np.array(a, dtype=float)
            for a in (nominal.phi_v, nominal.gam_v, nominal.phi_a, nominal.gam_a, nominal.nodes)
        )
        self.nominal_phys = np.array(self.vehicle.physical, dtype=float)
        w_p, w_h, w_u = self.reward_weights
        self.spec = TrackingSpec(
            n=n,
            T=T,
            u_max=self.vehicle.u_max,
            residual=self.residual,
            randomized=self.randomize > 0.0,
            max_error=self.max_error,
            w_position=w_p,
            w_heading=w_h,
            w_voltage=w_u,
            n_preview=P,
            obs_limit=OBS_LIMIT,
        )
        self.draw_size = 3 + (len(PHYSICAL) if self.spec.randomized else 0)

        self.names = observation_names(P, self.residual)
        low = np.full(len(self.names), -OBS_LIMIT)
        high = np.full(len(self.names), OBS_LIMIT)
        low[2], high[2] = -math.pi, math.pi
        if self.residual:
            low[-2:], high[-2:] = -1.0, 1.0
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        u_max = self.vehicle.u_max
        self.action_space = spaces.Box(-u_max, u_max, shape=(2,), dtype=np.float64)
        self.owner = owner

    def _check_randomized(self) -> None:
        """Every vehicle the spread can draw is one :class:`VehicleParams` admits."""
        s = self.randomize
        if s == 0.0:
            return
        fields = {f.name: f for f in dataclasses.fields(VehicleParams)}
        for name in PHYSICAL:
            value = getattr(self.vehicle, name)
            c = fields[name].metadata["constraint"]
            for bound in (value * (1.0 - s), value * (1.0 + s)):
                if not c.contains(bound):
                    raise ParameterError(
                        f"randomize_vehicle: {s:g} can draw {name} = "
                        f"{bound:g}, which must be {c.describe()}"
                    )
        tau = self.vehicle.k_T * (1.0 - s) / (self.vehicle.k_R * (1.0 + s))
        if tau < MIN_ELECTRICAL_TIME_CONSTANT:
            raise ParameterError(
                f"randomize_vehicle: {s:g} can draw k_T/k_R = {tau:g} s, "
                f"which must be >= {MIN_ELECTRICAL_TIME_CONSTANT:g} s"
            )

    def start_from_draws(self, u: np.ndarray) -> tuple[tuple[float, float, float], np.ndarray]:
        """The start pose and the true physical parameters from the uniform draws ``u``
        (in ``[-1, 1)``, :attr:`draw_size` of them)."""
        sp, sh = self.start_spread
        X0, Y0, th0 = self.center
        pose = (
            X0 + sp * float(u[0]),
            Y0 + sp * float(u[1]),
            wrap_angle_scalar(th0 + sh * float(u[2])),
        )
        if self.spec.randomized:
            phys = self.nominal_phys * (1.0 + self.randomize * u[3 : 3 + len(PHYSICAL)])
        else:
            phys = self.nominal_phys.copy()
        return pose, phys

    def python_functions(self):
        """The sample functions as Python, ``controller_step`` bound to the base controller."""
        return _jit.bound(
            _ENV_FUNCTIONS,
            {"controller_step": _python_step(self.controller_cls.kernel_step)},
            tag="python",
            compiled=False,
        )

    def describe_state(self, t: float, x, u) -> str:
        """One line of text about a state (the ``ansi`` rendering)."""
        k = min(self.n, max(0, int(round(t / self.T))))
        e_a, e_l, e_th = _env_errors(State(*map(float, x)), k, self.ref, self.path)
        return (
            f"t = {t:8.3f} s  position error {math.hypot(e_a, e_l):.4f} m  heading error "
            f"{e_th:+.4f} rad  v = {x[3]:+.3f} m/s  omega = {x[5]:+.3f} rad/s  "
            f"u = ({u[0]:+.2f}, {u[1]:+.2f}) V"
        )


#: Seeds of :meth:`AGVTrackingEnv.reset` and the vector environment's: gymnasium's
#: convention, any integer >= 0 (``numpy`` integers too; not ``bool``).
SEED = Interval(0, math.inf, low_open=False)


def check_seed(seed: Any, name: str = "seed") -> int | None:
    """``seed`` as an ``int`` >= 0, or None (:data:`SEED`); ParameterError otherwise."""
    return None if seed is None else check_int(seed, name, SEED)


def _check_action(action, u_shape: tuple, name: str) -> np.ndarray:
    """``action`` as float64 numbers of shape ``u_shape``: real numbers only (not strings,
    ``bool`` or complex), finite (an integer beyond the float range is not)."""
    if np.iscomplexobj(action):
        raise ParameterError(f"{name} must be real numbers, got a complex array")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError, OverflowError):
        raw = None
    if (
        raw is None
        or raw.dtype.kind not in "iufO"
        or raw.dtype.kind == "O"
        and not all(
            isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)) for v in raw.flat
        )
    ):
        raise ParameterError(f"{name} must be numbers of shape {u_shape}, got {_show(action)}")
    if raw.shape != u_shape:
        raise ParameterError(f"{name} must have shape {u_shape}, got {raw.shape}")
    try:
        a = raw.astype(np.float64)
    except OverflowError:  # an integer beyond the float range
        raise ParameterError(f"{name} must be finite") from None
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite")
    return a


class _SetupView:
    """What the single and the vector environment read of their validated set-up."""

    _setup: _Setup

    @property
    def observation_names(self) -> tuple[str, ...]:
        """The names of an observation's entries, in order."""
        return self._setup.names

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return self._setup.T

    @property
    def max_steps(self) -> int:
        """Steps of a whole episode (it is truncated after them)."""
        return self._setup.n

    @property
    def reference(self):
        """The reference path."""
        return self._setup.reference

    @property
    def controller(self):
        """The base controller (a :class:`~agvsmc.control.Controller`, nominal design)."""
        return self._setup.controller


class AGVTrackingEnv(_SetupView, gym.Env):
    """Trajectory tracking of one differential-drive AGV (registered as
    ``agvsmc/AGVTracking-v0``).

    **Step.** ``t_k = k T`` with ``T = 1 / rate_hz``. The action ``a = (a_L, a_R)`` in
    ``[-u_max, u_max]^2`` (V) sets the armature voltages held over ``[t_k, t_{k+1})``:
    ``u = clip(a, +-u_max)``, or with ``residual=True``
    ``u = clip(u_base + a, +-u_max)``, ``u_base`` the base controller's voltages for
    the state at ``t_k`` (so a zero action is that controller; with the default
    ``"discrete"`` SMC the episode is :func:`agvsmc.simulate` of the same case). The plant
    is propagated exactly (:func:`agvsmc.plant.plant_step`).

    **Observation** (``float64``, names in :attr:`observation_names`), at ``t_{k+1}``:
    ``e_along, e_lateral`` (m), the reference position in the vehicle frame (ahead, to the
    left); ``e_theta`` (rad), the path heading minus the vehicle's, wrapped to
    ``(-pi, pi]``; ``v`` (m/s), ``omega`` (rad/s), ``dv_dt`` (m/s^2), ``domega_dt``
    (rad/s^2), the vehicle's speed and yaw rate and their rates (the drive's state);
    ``v_ref`` (m/s), ``omega_ref`` (rad/s), the path's own speed and yaw rate; per preview
    time ``tau_j``, ``preview{j}_along, preview{j}_lateral`` (m), the reference position
    at ``t + tau_j`` in the current vehicle frame; with ``residual=True`` also
    ``base_left, base_right``, the base controller's voltages for this state over
    ``u_max``. Entries are clipped to the box (+-:data:`OBS_LIMIT`; never reached in
    practice).

    **Reward** of the step to ``t_{k+1}``:
    ``-T (w_p |e|^2 + w_h e_theta^2 + w_u ((u_L/u_max)^2 + (u_R/u_max)^2))``, ``|e|`` the
    position error (m) and ``e_theta`` at ``t_{k+1}``, ``u`` the voltages applied, and
    ``(w_p, w_h, w_u) = reward_weights``. On termination it is further reduced by
    ``T w_p max_error^2 (n - k - 1)``, as if the error stayed at ``max_error`` to the end
    (ending an episode early never pays).

    **Termination** (``terminated``): the position error exceeds ``max_error`` (lost
    tracking), the state became non-finite, or (residual) the base controller's voltages
    did. **Truncation** (``truncated``): the episode's ``n = round(episode_duration *
    rate_hz)`` samples are done (a time limit: the observation carries no clock). For a
    waypoint route the default duration is its ``end_time``: the episode ends with the
    path. Stepping after either raises :class:`RuntimeError`; call :meth:`reset`.

    **Reset.** ``reset(seed=...)`` seeds :attr:`np_random` (gymnasium's convention) and
    draws ``u`` uniform in ``[-1, 1)``: 3 numbers, and 9 more with
    ``randomize_vehicle > 0``. The vehicle starts at rest at the reference's pose at
    ``t = 0`` (its position and path heading) offset by ``start_spread[0] * (u_0, u_1)`` m
    and ``start_spread[1] * u_2`` rad; each true physical parameter
    (:data:`agvsmc.plant.PHYSICAL`) is the nominal one times ``1 + randomize_vehicle u_j``
    (the controller keeps the nominal design). Same seed, same episode.

    ``info`` of :meth:`reset`: ``t`` (s), ``state`` (the 7 plant states, SI units),
    ``vehicle`` (the 9 true physical parameters); of :meth:`step`: ``t``, ``state``,
    ``voltages`` (V, applied), ``status`` (:data:`STATUS_NAMES`).

    Parameters
    ----------
    reference : str or Reference
        A built-in path or route name (:func:`agvsmc.make_trajectory`: ``"sine"``,
        ``"l-turn"`` ...) or any reference object (:class:`agvsmc.Trajectory`,
        :class:`agvsmc.WaypointPath`, a user's path).
    rate_hz : float
        Control rate, 10 Hz to 100 kHz (default 100 Hz).
    episode_duration : float, optional
        Episode length, s (default: the path's ``end_time`` for a route, else 20 s).
    residual : bool
        The action corrects the base controller's voltages (default False: the action
        is the voltages).
    controller : str
        The base controller of ``residual`` (a name of :data:`agvsmc.CONTROLLERS`,
        default ``"discrete"``, the SMC), designed for the nominal ``vehicle``.
    controller_options : mapping, optional
        Its options (e.g. ``{"gains": Gains(...)}``).
    vehicle : VehicleParams, optional
        The nominal vehicle (default: the paper's); ``u_max`` (V) bounds the action.
    randomize_vehicle : float
        Relative spread (0 to 0.5) of the true parameters, drawn per episode.
    start_spread : (float, float)
        Half-widths of the uniform start offsets: position (m, each axis), heading (rad);
        each 0 to 1000.
    preview : sequence of float
        Preview times, s (at most 16, each >= 0).
    max_error : float
        Lost tracking beyond this position error, m.
    reward_weights : (float, float, float)
        ``(w_p, w_h, w_u)``: position (1/(m^2 s)), heading (1/(rad^2 s)), voltage (1/s);
        each 0 to 1e6.
    render_mode : {None, "ansi"}
        ``"ansi"``: :meth:`render` returns one line of text.

    Raises
    ------
    ParameterError
        Any invalid argument (the message names it).
    """

    metadata = {"render_modes": ["ansi"], "render_fps": DEFAULT_RATE_HZ}

    def __init__(
        self,
        reference: Any = "sine",
        *,
        rate_hz: float = DEFAULT_RATE_HZ,
        episode_duration: float | None = None,
        residual: bool = False,
        controller: str = "discrete",
        controller_options: Mapping | None = None,
        vehicle: VehicleParams | None = None,
        randomize_vehicle: float = 0.0,
        start_spread: Sequence[float] = (0.5, 0.5),
        preview: Sequence[float] = (0.5, 1.0, 1.5),
        max_error: float = 2.0,
        reward_weights: Sequence[float] = (1.0, 0.1, 0.01),
        render_mode: str | None = None,
    ):
        s = self._setup = _Setup(
            "AGVTrackingEnv",
            reference,
            rate_hz,
            episode_duration,
            residual,
            controller,
            controller_options,
            vehicle,
            randomize_vehicle,
            start_spread,
            preview,
            max_error,
            reward_weights,
            render_mode,
        )
        self.observation_space = s.observation_space
        self.action_space = s.action_space
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": s.rate_hz}
        self._f = s.python_functions()
        self._plant = s.nominal_plant
        self._phys = s.nominal_phys.copy()
        self._x: State | None = None
        self._k = 0
        self._memory = s.memory0
        self._base = (0.0, 0.0)
        self._u = (0.0, 0.0)
        self._done = False

    # -- properties: those of _SetupView, and -------------------------------------

    @property
    def state(self) -> State:
        """The plant state now (SI units)."""
        if self._x is None:
            raise RuntimeError("AGVTrackingEnv: call reset() first")
        return self._x

    @property
    def time(self) -> float:
        """Time now, s."""
        return self._k * self._setup.T

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode (see the class documentation).

        Parameters
        ----------
        seed : int, optional
            Seeds :attr:`np_random`: any integer >= 0 (default: continue its stream).
        options : dict, optional
            None or empty (no options are defined).

        Returns
        -------
        observation : ndarray, float64
        info : dict
            ``t`` (s), ``state``, ``vehicle``.
        """
        super().reset(seed=check_seed(seed))
        if options is not None and not isinstance(options, Mapping):
            raise ParameterError(f"options must be a dict or None, got {options!r}")
        if options:
            raise ParameterError(f"options: AGVTrackingEnv takes none, got {sorted(options)}")
        s = self._setup
        u = self.np_random.uniform(-1.0, 1.0, size=s.draw_size)
        pose, phys = s.start_from_draws(u)
        self._phys = phys
        if s.spec.randomized:
            phi_v, gam_v, phi_a, gam_a, nodes = vehicle_coefficients(
                phys, s.T, s.node_tau, s.node_w
            )
            # (nodes as tuples of floats: the same numbers, faster in Python)
            self._plant = plant_record(
                s.T, phi_v, gam_v, phi_a, gam_a, tuple(tuple(map(float, row)) for row in nodes)
            )
        x = State(pose[0], pose[1], pose[2], 0.0, 0.0, 0.0, 0.0)
        b_l, b_r, memory, finite = self._f._env_control(s.spec, s.design, s.memory0, x, 0, s.ref)
        if not finite:
            raise NumericalError(
                f"{s.owner}: the base controller gives non-finite voltages at the start pose {pose}"
            )
        self._x, self._k, self._memory = x, 0, memory
        self._base, self._u, self._done = (b_l, b_r), (0.0, 0.0), False
        return self._observe(), {
            "t": 0.0,
            "state": np.array(x, dtype=float),
            "vehicle": phys.copy(),
        }

    def step(self, action):
        """Apply ``action`` over one sample period (see the class documentation).

        Parameters
        ----------
        action : array_like, shape (2,)
            ``(a_L, a_R)``: voltages, V (or, residual, corrections to the base
            controller's, V); the voltages are clipped to ``+-u_max``.

        Returns
        -------
        observation : ndarray, float64
        reward : float
        terminated : bool
        truncated : bool
        info : dict
            ``t`` (s), ``state``, ``voltages`` (V), ``status``.

        Raises
        ------
        ParameterError
            An action that is not 2 finite numbers.
        RuntimeError
            Before :meth:`reset`, or after the episode ended.
        """
        if self._x is None:
            raise RuntimeError("AGVTrackingEnv: call reset() before step()")
        if self._done:
            raise RuntimeError("AGVTrackingEnv: the episode has ended; call reset()")
        a = _check_action(action, (2,), "action")
        s = self._setup
        (x, memory, b_l, b_r, u_l, u_r, reward, terminated, truncated, status) = (
            self._f._env_advance(
                s.spec,
                s.design,
                self._memory,
                self._plant,
                self._x,
                self._k,
                self._base[0],
                self._base[1],
                float(a[0]),
                float(a[1]),
                s.ref,
                s.path,
            )
        )
        self._x, self._memory, self._k = x, memory, self._k + 1
        self._base, self._u = (b_l, b_r), (u_l, u_r)
        self._done = bool(terminated or truncated)
        info = {
            "t": self._k * s.T,
            "state": np.array(x, dtype=float),
            "voltages": np.array([u_l, u_r]),
            "status": STATUS_NAMES[status],
        }
        return self._observe(), float(reward), bool(terminated), bool(truncated), info

    def render(self):
        """The state as one line of text (``render_mode="ansi"``), else None.

        Returns
        -------
        str or None
        """
        if self.render_mode != "ansi":
            return None
        if self._x is None:
            return "(not reset)"
        return self._setup.describe_state(self.time, self._x, self._u)

    def _observe(self) -> np.ndarray:
        s = self._setup
        out = np.empty(len(s.names))
        self._f._env_observe(
            s.spec,
            self._x,
            self._k,
            self._base[0],
            self._base[1],
            s.ref,
            s.path,
            s.preview_grid,
            out,
        )
        return out
