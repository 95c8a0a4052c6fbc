"""Thousands of :class:`~agvsmc.envs.AGVTrackingEnv` at compiled speed:
:class:`AGVTrackingVectorEnv`, a :class:`gymnasium.vector.VectorEnv`.

Every sub-environment is the single environment's task (same options, same observation,
reward, termination; docs/gym.md). All of them are stepped in one call of the compiled
kernel :func:`_vector_step`: a plain-Python loop over the vehicles that calls the single
environment's sample functions (:mod:`agvsmc.envs.tracking`), compiled with numba by
:func:`agvsmc._jit.bound` from the same code (``controller_step`` bound to the base
controller's ``kernel_step``; cached on disk). ``compiled=False`` runs the same kernel
as Python (for checks).

**Autoreset**: gymnasium's default, ``next-step`` (``metadata["autoreset_mode"]``): the
step at which a sub-environment terminates or truncates returns its last observation; the
next :meth:`~AGVTrackingVectorEnv.step` resets it (its action is ignored) and returns the
first observation of the new episode with reward 0 and both flags False. Resets draw from
the sub-environment's own generator, as the single environment does: ``reset(seed=s)``
seeds sub-environment ``i`` with ``s + i`` (a list gives each its seed), so sub-environment
``i`` replays :class:`~agvsmc.envs.AGVTrackingEnv` reset with ``seed=s + i`` and reset
again at each episode's end.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import _jit
from ..control.base import Controller
from ..errors import NumericalError, ParameterError
from ..plant.vehicle import State, VehicleParams
from ..sim.loop import plant_record, vehicle_coefficients
from ..validation import Interval, check_flag, check_int
from .tracking import (
    _ENV_FUNCTIONS,
    DEFAULT_RATE_HZ,
    ENV_STATUS_CONTROL,
    ENV_STATUS_OK,
    _check_action,
    _env_advance,
    _env_control,
    _env_observe,
    _python_step,
    _Setup,
    _SetupView,
    check_seed,
)

__all__ = ["AGVTrackingVectorEnv", "vector_kernel", "MAX_ENVS", "MAX_BYTES"]

#: Most sub-environments of one vector environment.
MAX_ENVS = 1_000_000
#: Most memory the state of one vector environment may take, bytes.
MAX_BYTES = 4 * 2**30


def _vector_step(
    spec,
    design,
    memory0,
    memories,
    state,
    k,
    base,
    voltages,
    plants,
    node_tau,
    node_w,
    next_pose,
    next_phys,
    pending,
    ref,
    path,
    preview,
    actions,
    obs,
    reward,
    terminated,
    truncated,
    status,
    reset_done,
    reset_only,
):
    """Step every vehicle one sample, or reset those ``pending`` (all arrays by vehicle).

    ``plants`` are the exact discretisations, the arrays of
    :func:`agvsmc.sim.loop.vehicle_coefficients` by vehicle (one, the nominal vehicle's,
    without ``spec.randomized``). A vehicle with ``pending`` set starts a new episode at
    ``next_pose`` (at rest; with ``spec.randomized`` discretised anew from ``next_phys``,
    as a vehicle of a batch is), its observation written and
    ``reset_done`` set; the others, unless ``reset_only``, take the step of ``actions``
    (:func:`~agvsmc.envs.tracking._env_advance`) and become ``pending`` when their episode
    ends. Outputs: ``obs``, ``reward``, ``terminated``, ``truncated``, ``status``, and the
    state, sample, base voltages, applied voltages and controller memory of each vehicle.
    """
    T = spec.T
    for i in range(state.shape[0]):
        reset_done[i] = False
        if pending[i]:
            if spec.randomized:
                phi_v, gam_v, phi_a, gam_a, nodes = vehicle_coefficients(
                    next_phys[i], T, node_tau, node_w
                )
                plants[0][i] = phi_v
                plants[1][i] = gam_v
                plants[2][i] = phi_a
                plants[3][i] = gam_a
                plants[4][i] = nodes
            x = State(
                float(next_pose[i, 0]),
                float(next_pose[i, 1]),
                float(next_pose[i, 2]),
                0.0,
                0.0,
                0.0,
                0.0,
            )
            b_l, b_r, memory, finite = _env_control(spec, design, memory0, x, 0, ref)
            if not finite:
                b_l = 0.0
                b_r = 0.0
            memories[i] = memory
            state[i, 0] = x.X
            state[i, 1] = x.Y
            state[i, 2] = x.theta
            for q in range(3, 7):
                state[i, q] = 0.0
            k[i] = 0
            base[i, 0] = b_l
            base[i, 1] = b_r
            voltages[i, 0] = 0.0
            voltages[i, 1] = 0.0
            status[i] = ENV_STATUS_OK if finite else ENV_STATUS_CONTROL
            _env_observe(spec, x, 0, b_l, b_r, ref, path, preview, obs[i])
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = False
            pending[i] = False
            reset_done[i] = True
            continue
        if reset_only:
            continue
        j = i if spec.randomized else 0
        plant = plant_record(
            T, plants[0][j], plants[1][j], plants[2][j], plants[3][j], plants[4][j]
        )
        x = State(
            float(state[i, 0]),
            float(state[i, 1]),
            float(state[i, 2]),
            float(state[i, 3]),
            float(state[i, 4]),
            float(state[i, 5]),
            float(state[i, 6]),
        )
        ki = int(k[i])
        memory = memories[i] if spec.residual else memory0  # (unused without residual)
        (new, memory, b_l, b_r, u_l, u_r, r, term, trunc, st) = _env_advance(
            spec,
            design,
            memory,
            plant,
            x,
            ki,
            float(base[i, 0]),
            float(base[i, 1]),
            float(actions[i, 0]),
            float(actions[i, 1]),
            ref,
            path,
        )
        if spec.residual:
            memories[i] = memory
        state[i, 0] = new.X
        state[i, 1] = new.Y
        state[i, 2] = new.theta
        state[i, 3] = new.v
        state[i, 4] = new.dv_dt
        state[i, 5] = new.omega
        state[i, 6] = new.domega_dt
        k[i] = ki + 1
        base[i, 0] = b_l
        base[i, 1] = b_r
        voltages[i, 0] = u_l
        voltages[i, 1] = u_r
        status[i] = st
        _env_observe(spec, new, ki + 1, b_l, b_r, ref, path, preview, obs[i])
        reward[i] = r
        terminated[i] = term
        truncated[i] = trunc
        if term or trunc:
            pending[i] = True


_FUNCTIONS = (_vector_step,) + _ENV_FUNCTIONS


def vector_kernel(controller_cls: type[Controller], *, compiled: bool):
    """The kernel :func:`_vector_step` for a base controller class.

    Parameters
    ----------
    controller_cls : type
        A :class:`~agvsmc.control.Controller` subclass (its ``kernel_step`` is bound).
    compiled : bool
        numba-compiled (cached on disk; the first use compiles it) or plain Python.

    Returns
    -------
    callable
    """
    kernel = controller_cls.kernel_step
    if compiled:
        tag = "gym_" + _jit.kernel_tag(controller_cls.__name__, kernel)
        return _jit.bound(
            _FUNCTIONS, {"controller_step": kernel}, tag=tag, compiled=True
        )._vector_step
    return _jit.bound(
        _FUNCTIONS, {"controller_step": _python_step(kernel)}, tag="python", compiled=False
    )._vector_step


class AGVTrackingVectorEnv(_SetupView, VectorEnv):
    """``num_envs`` independent :class:`~agvsmc.envs.AGVTrackingEnv`, stepped together
    in one compiled call (gymnasium ``make_vec("agvsmc/AGVTracking-v0", num_envs=N)``).

    Observations ``(num_envs, d)``, actions ``(num_envs, 2)``, rewards and flags
    ``(num_envs,)``, as the single environment documents them; ``infos`` is empty (the
    states, voltages, vehicles and statuses are the attributes below). Autoreset
    ``next-step`` and the seeding are described in the module documentation.

    Parameters
    ----------
    num_envs : int
        Number of sub-environments, 1 to 1,000,000.
    reference, rate_hz, episode_duration, residual, controller, controller_options, vehicle, randomize_vehicle, start_spread, preview, max_error, reward_weights
        As for :class:`~agvsmc.envs.AGVTrackingEnv` (the same for every sub-environment).
    render_mode : {None, "ansi"}
        ``"ansi"``: :meth:`render` returns one line of text per sub-environment.
    compiled : bool
        The numba kernel (default; the first use in a fresh cache compiles it, about
        20 s) or the same code as Python (slow; for checks).

    Raises
    ------
    ParameterError
        Any invalid argument (the message names it).
    """

    metadata = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["ansi"],
        "render_fps": DEFAULT_RATE_HZ,
    }

    def __init__(
        self,
        num_envs: int = 1,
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
        compiled: bool = True,
    ):
        N = self.num_envs = check_int(
            num_envs, "num_envs", Interval(1, MAX_ENVS, low_open=False, high_open=False)
        )
        self._compiled = check_flag(compiled, "compiled")
        s = self._setup = _Setup(
            "AGVTrackingVectorEnv",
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
        self.single_observation_space = s.observation_space
        self.single_action_space = s.action_space
        self.observation_space = batch_space(s.observation_space, N)
        self.action_space = batch_space(s.action_space, N)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": s.rate_hz}
        self._kernel = vector_kernel(s.controller_cls, compiled=self._compiled)
        M = N if s.spec.randomized else 1
        need = M * sum(a.nbytes for a in s.nominal_coefficients) + N * 8 * (
            s.observation_space.shape[0] + 32
        )
        if need > MAX_BYTES:
            raise ParameterError(
                f"num_envs: {N} sub-environments need about "
                f"{need / 2**30:.3g} GiB, more than "
                f"{MAX_BYTES / 2**30:g} GiB (fewer, or without "
                "randomize_vehicle: one plant for all)"
            )
        # the plants by vehicle: the nominal one's arrays, M times
        self._plants = tuple(np.repeat(a[None], M, axis=0) for a in s.nominal_coefficients)
        if self._compiled:
            from numba.typed import List

            self._memories = List([s.memory0] * N)
        else:
            self._memories = [s.memory0] * N
        self._state = np.zeros((N, 7))
        self._k = np.zeros(N, dtype=np.int64)
        self._base = np.zeros((N, 2))
        self._voltages = np.zeros((N, 2))
        self._next_pose = np.zeros((N, 3))
        self._next_phys = np.tile(s.nominal_phys, (N, 1))
        self._phys = self._next_phys.copy()
        self._pending = np.zeros(N, dtype=np.bool_)
        self._obs = np.zeros((N, len(s.names)))
        self._reward = np.zeros(N)
        self._terminated = np.zeros(N, dtype=np.bool_)
        self._truncated = np.zeros(N, dtype=np.bool_)
        self._status = np.zeros(N, dtype=np.int64)
        self._reset_done = np.zeros(N, dtype=np.bool_)
        self._no_actions = np.zeros((N, 2))
        self._rngs: list = [None] * N
        self._started = False

    # -- properties: those of _SetupView, and -------------------------------------
    @property
    def states(self) -> np.ndarray:
        """The plant states now, shape ``(num_envs, 7)`` (a copy; SI units)."""
        return self._state.copy()

    @property
    def times(self) -> np.ndarray:
        """Time within each episode now, s (a copy)."""
        return self._k * self._setup.T

    @property
    def voltages(self) -> np.ndarray:
        """The voltages applied over the last step, V, shape ``(num_envs, 2)`` (zeros
        after a reset)."""
        return self._voltages.copy()

    @property
    def vehicles(self) -> np.ndarray:
        """Each sub-environment's true physical parameters
        (:data:`agvsmc.plant.PHYSICAL`), shape ``(num_envs, 9)``."""
        return self._phys.copy()

    @property
    def statuses(self) -> np.ndarray:
        """The status code of each sub-environment's last step (an index of
        :data:`~agvsmc.envs.tracking.STATUS_NAMES`)."""
        return self._status.copy()

    # -- gymnasium API ----------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        """Reset every sub-environment (or those of ``options["reset_mask"]``).

        Parameters
        ----------
        seed : int or sequence of int or None, optional
            ``s``: sub-environment ``i`` is seeded with ``s + i``; a sequence gives each
            its seed (None: continue its stream); None continues every stream (a
            sub-environment never seeded gets a random seed). Seeds are integers >= 0,
            of any size, as for :class:`~agvsmc.envs.AGVTrackingEnv` (gymnasium's
            convention).
        options : dict, optional
            ``reset_mask``: a boolean array of shape ``(num_envs,)``, the
            sub-environments to reset (the others are left as they are).

        Returns
        -------
        observations : ndarray, shape (num_envs, d)
        infos : dict
            Empty.
        """
        N = self.num_envs
        mask = np.ones(N, dtype=np.bool_)
        if options is not None and not isinstance(options, Mapping):
            raise ParameterError(f"options must be a dict or None, got {options!r}")
        options = dict(options or {})
        if "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (N,)):
                raise ParameterError(
                    f"options['reset_mask'] must be a boolean array of shape ({N},)"
                )
            if not self._started and not mask.all():
                raise ParameterError(
                    "options['reset_mask']: the first reset resets every sub-environment"
                )
        if options:
            raise ParameterError(f"options: unknown {sorted(options)} (only reset_mask)")
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            first = check_seed(seed)
            assert first is not None  # (seed is not None)
            seeds = [first + i for i in range(N)]
            super().reset(seed=first)
        else:
            if isinstance(seed, (bool, str, bytes)) or not hasattr(seed, "__len__"):
                raise ParameterError(
                    f"seed must be an integer >= 0, a sequence of them (or "
                    f"None) or None, got {seed!r}"
                )
            if len(seed) != N:
                raise ParameterError(
                    f"seed: a sequence of seeds must have num_envs = {N} entries, got {len(seed)}"
                )
            seeds = [check_seed(v, f"seed[{i}]") for i, v in enumerate(seed)]
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
                self._draw(i)
            elif self._rngs[i] is None:
                self._rngs[i] = seeding.np_random()[0]
                self._draw(i)
            # else: the draws for its next episode are made already
        self._pending[mask] = True
        self._run(self._no_actions, True)
        self._started = True
        return self._obs.copy(), {}

    def step(self, actions):
        """Step every sub-environment (resetting those whose episode ended at the last
        step: next-step autoreset).

        Parameters
        ----------
        actions : array_like, shape (num_envs, 2)
            Each sub-environment's action (see :class:`~agvsmc.envs.AGVTrackingEnv`).

        Returns
        -------
        observations : ndarray, shape (num_envs, d)
        rewards : ndarray, shape (num_envs,)
        terminations, truncations : ndarray of bool, shape (num_envs,)
        infos : dict
            Empty.

        Raises
        ------
        ParameterError
            Actions of another shape, or not finite.
        RuntimeError
            Before :meth:`reset`.
        """
        if not self._started:
            raise RuntimeError("AGVTrackingVectorEnv: call reset() before step()")
        a = np.ascontiguousarray(_check_action(actions, (self.num_envs, 2), "actions"))
        self._run(a, False)
        return (
            self._obs.copy(),
            self._reward.copy(),
            self._terminated.copy(),
            self._truncated.copy(),
            {},
        )

    def render(self):
        """One line of text per sub-environment (``render_mode="ansi"``), else None.

        Returns
        -------
        tuple of str or None
        """
        if self.render_mode != "ansi":
            return None
        s = self._setup
        return tuple(
            s.describe_state(float(self._k[i]) * s.T, self._state[i], self._voltages[i])
            for i in range(self.num_envs)
        )

    # -- internals --------------------------------------------------------------------
    def _draw(self, i: int | np.integer) -> None:
        """Draw sub-environment ``i``'s next start pose and vehicle from its generator."""
        s = self._setup
        pose, phys = s.start_from_draws(self._rngs[i].uniform(-1.0, 1.0, size=s.draw_size))
        self._next_pose[i] = pose
        self._next_phys[i] = phys

    def _run(self, actions: np.ndarray, reset_only: bool) -> None:
        s = self._setup
        self._kernel(
            s.spec,
            s.design,
            s.memory0,
            self._memories,
            self._state,
            self._k,
            self._base,
            self._voltages,
            self._plants,
            s.node_tau,
            s.node_w,
            self._next_pose,
            self._next_phys,
            self._pending,
            s.ref,
            s.path,
            s.preview_grid,
            actions,
            self._obs,
            self._reward,
            self._terminated,
            self._truncated,
            self._status,
            self._reset_done,
            reset_only,
        )
        done = np.flatnonzero(self._reset_done)
        if done.size:
            self._phys[done] = self._next_phys[done]
            failed = done[self._status[done] == ENV_STATUS_CONTROL]
            if failed.size:
                i = int(failed[0])
                raise NumericalError(
                    f"AGVTrackingVectorEnv: the base controller gives "
                    f"non-finite voltages at the start pose "
                    f"{tuple(self._next_pose[i])} of sub-environment {i}"
                )
            for j in done:
                self._draw(int(j))
