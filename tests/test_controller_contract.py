"""The controller contract: a new controller is one class and a registration, and runs in
simulate, in the controller object's own loop and in the batch engine (Python and compiled)."""

from __future__ import annotations

import math
import pickle
import re
from typing import NamedTuple

import numpy as np
import pytest

from agvsmc import DivergenceError, ParameterError, make_trajectory, run_batch, simulate
from agvsmc.control import CONTROLLERS, ControlOutput, Controller, register_controller, twin
from agvsmc.control import SMCController
from agvsmc.plant import DiscretePlant, VehicleParams
from agvsmc.sim import COLUMNS, METRIC_NAMES, RunConfig


class SpeedDesign(NamedTuple):
    k: float  # proportional gain on the speed error, V/(m/s)
    ki: float  # integral gain, V/(m/s)/sample
    v_d: float  # desired speed, m/s
    u_limit: float  # clip, V
    nan_after: float  # output NaN from this time on, s (to test divergence)


class SpeedMemory(NamedTuple):
    integral: float


@twin
def speed_step(d, memory, t, x, xd, yd, hd):
    """A wheel-speed PI loop that drives straight at ``v_d`` (no steering)."""
    e_v = x.v - d.v_d
    integral = memory.integral + e_v
    u = -d.k * e_v - d.ki * integral
    if u > d.u_limit:
        u = d.u_limit
    elif u < -d.u_limit:
        u = -d.u_limit
    if t >= d.nan_after:
        u = math.nan
    nan = math.nan
    out = ControlOutput(
        u, u, xd[0], yd[0], 0.0, d.v_d, x.X - xd[0], x.Y - yd[0], nan, e_v, nan, nan
    )
    return out, SpeedMemory(integral)


class SpeedController(Controller):
    """Drives straight at ``v_d`` with a PI loop on the speed."""

    kernel_step = staticmethod(speed_step)

    def __init__(
        self,
        reference,
        *,
        vehicle=None,
        rate_hz=1000.0,
        v_d=1.0,
        k=40.0,
        ki=0.05,
        u_limit=None,
        nan_after=math.inf,
    ):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        limit = self.vehicle.u_max if u_limit is None else u_limit
        self._design = SpeedDesign(k, ki, v_d, limit, nan_after)
        self.reset()

    @property
    def design(self):
        return self._design

    def initial_memory(self):
        return SpeedMemory(0.0)


@pytest.fixture
def registered():
    names = {
        "test-speed": {},
        "test-nan": {"nan_after": 0.5},
        "test-wild": {"k": 1e300, "u_limit": 1e308},
    }
    for name, options in names.items():
        register_controller(name, SpeedController, description="test", **options)
    try:
        yield
    finally:
        for name in names:
            CONTROLLERS.pop(name)


LINE = "line"


def test_a_new_controller_runs_in_simulate_and_settles(registered):
    r = simulate(make_trajectory(LINE), controller="test-speed", duration=5.0)
    assert r.config["controller"] == {"name": "test-speed", "options": {}}
    assert r.v[-1] == pytest.approx(1.0, abs=1e-3)  # the PI loop holds v_d
    assert np.max(np.abs(r.theta)) < 1e-12 and np.max(np.abs(r.y)) < 1e-12  # straight


def test_the_object_loop_reproduces_simulate_bit_for_bit(registered):
    ref = make_trajectory(LINE)
    r = simulate(ref, controller="test-speed", duration=1.0, rate_hz=500.0)
    ctrl = SpeedController(ref, rate_hz=500.0)
    plant = DiscretePlant.from_params(VehicleParams(), ctrl.dt)
    state = (0.0,) * 7
    for k in range(len(r.t)):
        u = ctrl.step(k * ctrl.dt, state)
        assert u == (r.u_left[k], r.u_right[k])
        state = plant.step(state, *u)
    assert ctrl.memory.integral != 0.0
    ctrl.reset()
    assert ctrl.memory == SpeedMemory(0.0)


@pytest.mark.parametrize("compiled", [False, True])
def test_the_batch_engine_runs_it_too(registered, compiled):
    ref = make_trajectory(LINE)
    r = simulate(ref, controller="test-speed", duration=1.0, x0=(0.2, -0.1, 0.0))
    b = run_batch(ref, [[0.2, -0.1, 0.0]], controller="test-speed", duration=1.0, compiled=compiled)
    for j, name in enumerate(COLUMNS):
        np.testing.assert_allclose(
            b.data[0, :, j], getattr(r, name), rtol=0, atol=1e-12, equal_nan=True, err_msg=name
        )
    for name in METRIC_NAMES:
        expected = r.metrics[name]
        value = b.metrics[name][0]
        assert (
            np.isnan(value)
            if expected is None
            else value == pytest.approx(expected, rel=1e-12, abs=1e-15)
        ), name


def test_non_finite_voltages_are_a_divergence_naming_time_and_state(registered):
    with pytest.raises(DivergenceError) as exc:
        simulate(make_trajectory(LINE), controller="test-nan", duration=1.0)
    assert re.fullmatch(
        r"simulation diverged at t = 0\.5 s: controller: non-finite voltages "
        r"at t = 0\.5 s for state X=[0-9.e+-]+, Y=0, theta=0, v=[0-9.e+-]+, "
        r"dv_dt=[0-9.e+-]+, omega=0, domega_dt=0",
        str(exc.value),
    ), str(exc.value)
    b = run_batch(make_trajectory(LINE), [[0.0, 0.0, 0.0]], controller="test-nan", duration=1.0)
    assert b.failed.tolist() == [True] and np.all(np.isnan(b.metric_table))
    assert b.status.tolist() == [1]


def test_a_non_finite_state_is_a_divergence_too(registered):
    with pytest.raises(DivergenceError) as exc:
        simulate(make_trajectory(LINE), controller="test-wild", duration=1.0)
    assert re.fullmatch(
        r"simulation diverged at t = [0-9.e+-]+ s: the state became non-finite "
        r"\(last finite state at t = [0-9.e+-]+ s: X=.*; voltages "
        r"u_left=[-0-9.e+]+ V, u_right=[-0-9.e+]+ V\)",
        str(exc.value),
    ), str(exc.value)
    b = run_batch(make_trajectory(LINE), [[0.0, 0.0, 0.0]], controller="test-wild", duration=1.0)
    assert b.status.tolist() == [2] and np.all(np.isfinite(b.final))


def test_registry_errors(registered):
    with pytest.raises(RuntimeError, match="registered twice"):
        register_controller("test-speed", SpeedController, description="again")
    with pytest.raises(TypeError):
        register_controller("not-a-controller", dict, description="no")
    with pytest.raises(ParameterError) as exc:
        RunConfig(reference=make_trajectory(LINE), controller="nope")
    assert str(exc.value).startswith("unknown controller 'nope'; choose from discrete, ")
    assert str(exc.value).endswith(", smc-boundary, test-speed, test-nan, test-wild")
    with pytest.raises(ParameterError) as exc:
        SpeedController(__import__("agvsmc").Setpoint())
    assert str(exc.value) == "SpeedController needs a path, not a setpoint"


def test_controllers_and_references_pickle():
    ctrl = SMCController(make_trajectory("sine"), rate_hz=200.0)
    state = (0.1, 0.0, 0.2, 0.3, 0.0, 0.1, 0.0)
    copy = pickle.loads(pickle.dumps(ctrl))
    assert copy.step(0.5, state) == ctrl.step(0.5, state)
    ref = pickle.loads(pickle.dumps(make_trajectory("function")))
    assert ref.derivatives(1.3) == make_trajectory("function").derivatives(1.3)


def test_a_users_own_reference_object_works_everywhere():
    class Arc:
        """X = 2 sin(t/2), Y = 2 - 2 cos(t/2): derivatives by hand, nothing else."""

        def derivatives(self, t):
            s, c = math.sin(0.5 * t), math.cos(0.5 * t)
            return (
                (2 * s, c, -0.5 * s, -0.25 * c, 0.125 * s),
                (2 - 2 * c, s, 0.5 * c, -0.25 * s, -0.125 * c),
            )

    mine = simulate(Arc(), duration=2.0)
    builtin = simulate(make_trajectory("circle"), duration=2.0)
    np.testing.assert_allclose(mine.x, builtin.x, rtol=0, atol=1e-12)
    assert mine.config["reference"] == {"name": "Arc"}
    b = run_batch(Arc(), [[0.0, 0.0, 0.0]], duration=2.0)
    np.testing.assert_allclose(b.x[0], mine.x, rtol=0, atol=1e-12)
    ctrl = SMCController(Arc())
    assert ctrl.step(0.0, (0.0,) * 7) == (mine.u_left[0], mine.u_right[0])
