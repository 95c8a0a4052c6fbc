"""agvsmc.interop.control: the drive as control.ss (continuous and exact ZOH), the plant and
every registered controller as discrete-time control.nlsys blocks, and their
interconnection reproducing agvsmc.simulate."""

from __future__ import annotations

import math
import subprocess
import sys
from typing import NamedTuple

import numpy as np
import pytest

ct = pytest.importorskip("control")

from agvsmc import Disturbance, ParameterError, Setpoint, make_trajectory, simulate  # noqa: E402
from agvsmc.control import CONTROLLERS, ControlOutput, Controller  # noqa: E402
from agvsmc.errors import NumericalError  # noqa: E402
from agvsmc.interop import control as ic  # noqa: E402
from agvsmc.plant import (  # noqa: E402
    STATE_NAMES,
    DiscretePlant,
    State,
    VehicleParams,
    linear_model,
    plant_step,
    wrap_angle,
)
from agvsmc.sim import RunConfig  # noqa: E402

#: The recorded series of simulate compared with the loop's outputs (simulate records the
#: heading wrapped; the loop's is not).
COMPARED = (
    ("x", "X"),
    ("y", "Y"),
    ("theta", "theta"),
    ("v", "v"),
    ("omega", "omega"),
    ("u_left", "u_left"),
    ("u_right", "u_right"),
)
TOL = 1e-12


def _controller(name, reference, **config):
    """The registered controller built as the simulator builds it; a controller that does
    not build for this reference with default options fails the test with its message."""
    try:
        return RunConfig(reference=reference, controller=name, **config).build_controller()
    except Exception as exc:  # noqa: BLE001 - reported, not skipped
        pytest.fail(
            f"controller {name!r} does not build for {reference!r} with default "
            f"options: {type(exc).__name__}: {exc}"
        )


def _respond(system, ctrl, n, x0=(0.0, 0.0, 0.0), U=0.0):
    T = np.arange(n + 1) * ctrl.dt  # t_k = k T, as the simulator's samples
    return ct.input_output_response(system, T, U, ic.initial_state(ctrl, x0))


def _worst(result, resp, outputs=COMPARED):
    """Largest difference between simulate's series and the loop's outputs, each relative
    to max(1, |series|)."""
    labels = list(resp.output_labels)
    worst = {}
    for series, label in outputs:
        a = np.asarray(getattr(result, series))
        b = resp.outputs[labels.index(label)]
        if label in ("theta", "theta_d"):
            b = wrap_angle(b)
        assert a.shape == b.shape
        worst[series] = float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a))))
    return worst


# --- the linear drive ---------------------------------------------------------------------


def test_drive_ss_is_the_linear_model_with_named_signals():
    p = VehicleParams(M=24.0)
    sys_c = ic.drive_ss(p)
    A, B = linear_model(p)
    assert sys_c.dt == 0 and sys_c.name == "drive"
    np.testing.assert_array_equal(sys_c.A, A)
    np.testing.assert_array_equal(sys_c.B, B)
    np.testing.assert_array_equal(sys_c.C, np.eye(5))
    np.testing.assert_array_equal(sys_c.D, np.zeros((5, 2)))
    assert sys_c.state_labels == list(ic.DRIVE_STATES) == sys_c.output_labels
    assert sys_c.input_labels == ["u_left", "u_right"]
    assert ic.drive_ss().A[1, 0] == linear_model(VehicleParams())[0][1, 0]


@pytest.mark.parametrize(
    "vehicle",
    [VehicleParams(), VehicleParams(M=24.0, k_T=0.01)],
    ids=["nominal", "heavy-slow-motor"],
)
@pytest.mark.parametrize("dt", [1e-4, 1e-3, 2e-2])
def test_drive_ss_discrete_is_the_discrete_plant(vehicle, dt):
    sys_d = ic.drive_ss_discrete(vehicle, dt=dt, name="zoh")
    dp = DiscretePlant.from_params(vehicle, dt)
    assert sys_d.dt == dt and sys_d.name == "zoh"
    assert sys_d.state_labels == list(ic.DRIVE_STATES) and sys_d.input_labels == [
        "u_left",
        "u_right",
    ]
    A = np.zeros((5, 5))
    A[:2, :2] = dp.phi_v
    A[2:, 2:] = dp.phi_a
    B = np.zeros((5, 2))
    B[:2, 0] = B[:2, 1] = dp.gam_v
    B[2:, 0] = -np.array(dp.gam_a)
    B[2:, 1] = dp.gam_a
    # every non-zero entry to 1e-12 relative, the structural zeros exactly
    nz = A != 0.0
    assert np.max(np.abs(sys_d.A[nz] - A[nz]) / np.abs(A[nz])) < 1e-12
    assert np.all(sys_d.A[~nz] == 0.0)
    nzb = B != 0.0
    assert np.max(np.abs(sys_d.B[nzb] - B[nzb]) / np.abs(B[nzb])) < 1e-12
    assert np.all(sys_d.B[~nzb] == 0.0)
    np.testing.assert_array_equal(sys_d.C, np.eye(5))


def test_drive_ss_discrete_propagates_the_linear_channels_as_plant_step():
    p = VehicleParams(M=24.0)
    dt = 1e-3
    sys_d = ic.drive_ss_discrete(p, dt=dt)
    dp = DiscretePlant.from_params(p, dt)
    rng = np.random.default_rng(7)
    for _ in range(20):
        x = State(*rng.normal(size=7))
        u = rng.uniform(-24.0, 24.0, size=2)
        new = plant_step(dp, x, float(u[0]), float(u[1]))
        lin = sys_d.A @ np.array([x.v, x.dv_dt, x.theta, x.omega, x.domega_dt]) + sys_d.B @ u
        want = np.array([new.v, new.dv_dt, new.theta, new.omega, new.domega_dt])
        assert np.max(np.abs(lin - want) / np.maximum(1.0, np.abs(want))) < 1e-12


# --- the plant block ----------------------------------------------------------------------


def test_plant_system_updates_by_plant_step_and_outputs_its_state():
    p = VehicleParams(M=24.0)
    dt = 1e-3
    P = ic.plant_system(p, dt=dt)
    dp = DiscretePlant.from_params(p, dt)
    assert P.dt == dt and P.name == "plant" and P.nstates == 7
    assert P.state_labels == list(STATE_NAMES) == P.output_labels
    assert P.input_labels == ["u_left", "u_right"]
    x = np.array([0.3, -0.2, 2.9, 0.8, -1.5, 0.4, 3.0])
    u = np.array([5.0, -7.5])
    assert P.dynamics(0.0, x, u).tolist() == list(plant_step(dp, State(*x), 5.0, -7.5))
    np.testing.assert_array_equal(P.output(0.0, x, u), x)
    loaded = ic.plant_system(p, dt=dt, load=True, name="truck")
    assert loaded.input_labels == ["u_left", "u_right", "load_left", "load_right"]
    assert loaded.name == "truck"
    got = loaded.dynamics(0.0, x, np.array([5.0, -7.5, 0.5, -0.25]))
    assert got.tolist() == list(plant_step(dp, State(*x), 5.0 - p.k_R * 0.5, -7.5 + p.k_R * 0.25))


# --- the controller block -----------------------------------------------------------------


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_controller_system_is_the_controller_objects_step(name):
    """Driven by a measured trajectory, the block's outputs and state are those of the
    controller object's step_detail and memory, sample by sample, exactly."""
    ref = make_trajectory("sine")
    ctrl = _controller(name, ref, rate_hz=1000.0)
    signals = ic.SIGNALS
    C = ic.controller_system(ctrl, signals=signals)
    assert C.input_labels == list(STATE_NAMES) and C.output_labels == list(signals)
    assert C.dt == ctrl.dt and C.nstates == len(ic.memory_vector(ctrl))
    # a measured trajectory: the object's own closed loop on a heavier plant
    n = 60
    dp = DiscretePlant.from_params(VehicleParams(M=24.0), ctrl.dt)
    ctrl.reset()
    x = State(0.05, -0.1, 0.2, 0.0, 0.0, 0.0, 0.0)
    states, outs, memories = [], [], [ic.memory_vector(ctrl)]
    for k in range(n + 1):
        out = ctrl.step_detail(k * ctrl.dt, x)
        states.append(x)
        outs.append(out)
        memories.append(ic.memory_vector(ctrl, ctrl.memory))
        x = plant_step(dp, x, out.u_left, out.u_right)
    T = np.arange(n + 1) * ctrl.dt
    resp = ct.input_output_response(C, T, np.array(states).T, memories[0])
    want = np.array(outs).T
    got = resp.outputs
    same = (got == want) | (np.isnan(got) & np.isnan(want))
    assert same.all(), f"{name}: outputs differ at {np.argwhere(~same)[:3].tolist()}"
    if C.nstates:
        np.testing.assert_array_equal(resp.states, np.array(memories[:-1]).T)
        assert ic.memory_from_vector(ctrl, memories[-1]) == ctrl.memory


# --- the closed loop against simulate -----------------------------------------------------


def test_closed_loop_of_the_default_smc_reproduces_simulate():
    """The main case: the default SMC on the sine path at 1 kHz for 2 s, from rest at the
    origin, with the controller's sliding variables and desired heading as outputs."""
    ref = make_trajectory("sine")
    duration, rate = 2.0, 1000.0
    ctrl = _controller("discrete", ref, rate_hz=rate)
    signals = ("u_left", "u_right", "theta_d", "v_d", "s3", "s4")
    loop = ic.closed_loop(ctrl, signals=signals)
    assert loop.dt == ctrl.dt and loop.ninputs == 0
    assert loop.output_labels == list(STATE_NAMES) + list(signals)
    assert loop.nstates == 7 + len(ic.memory_vector(ctrl))
    result = simulate(ref, controller="discrete", rate_hz=rate, duration=duration)
    resp = _respond(loop, ctrl, len(result.t) - 1)
    np.testing.assert_array_equal(resp.time, result.t)
    worst = _worst(
        result,
        resp,
        COMPARED + (("theta_d", "theta_d"), ("v_d", "v_d"), ("s3", "s3"), ("s4", "s4")),
    )
    assert max(worst.values()) <= TOL, worst
    # the vehicle moved and the controller worked: not a trivial agreement
    assert result.x[-1] > 1.0 and np.max(np.abs(result.u_right)) > 5.0
    # the memory is decoded with its field types
    memory = ic.memory_from_vector(ctrl, resp.states[7:, -1])
    assert type(memory) is type(ctrl.initial_memory())
    assert type(memory.held) is bool and type(memory.n_est) is int and memory.held


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_closed_loop_of_every_controller_reproduces_simulate(name):
    ref = make_trajectory("sine")
    ctrl = _controller(name, ref, rate_hz=1000.0)
    result = simulate(ref, controller=name, rate_hz=1000.0, duration=0.2)
    resp = _respond(ic.closed_loop(ctrl), ctrl, len(result.t) - 1)
    worst = _worst(result, resp)
    assert max(worst.values()) <= TOL, (name, worst)
    assert np.max(np.abs(result.u_left)) > 0.0


@pytest.mark.parametrize(
    "name",
    [
        "discrete",
        "continuous",
        *[n for n in CONTROLLERS if CONTROLLERS[n].cls.__name__ != "SMCController"][:1],
    ],
)
def test_closed_loop_with_a_plant_that_is_not_the_nominal_vehicle(name):
    """The controller designed for the nominal vehicle, the plant heavier (M = 24 kg): the
    loop's plant block is the true vehicle, as simulate's ``plant``."""
    ref = make_trajectory("sine")
    true = VehicleParams(M=24.0)
    ctrl = _controller(name, ref, rate_hz=1000.0)
    assert ctrl.vehicle != true
    result = simulate(ref, controller=name, rate_hz=1000.0, duration=0.5, plant=true)
    resp = _respond(ic.closed_loop(ctrl, plant=true), ctrl, len(result.t) - 1)
    assert max(_worst(result, resp).values()) <= TOL
    nominal = _respond(ic.closed_loop(ctrl), ctrl, len(result.t) - 1)
    assert np.max(np.abs(nominal.outputs[0] - resp.outputs[0])) > 1e-6  # the plant matters


def test_closed_loop_with_a_load_input_reproduces_a_constant_disturbance():
    ref = make_trajectory("sine")
    ctrl = _controller("discrete", ref, rate_hz=1000.0)
    load = 0.8  # N m on each wheel
    result = simulate(
        ref,
        controller="discrete",
        rate_hz=1000.0,
        duration=0.5,
        disturbance=Disturbance(kind="constant", amplitude=load),
    )
    loop = ic.closed_loop(ctrl, load=True)
    assert loop.input_labels == ["load_left", "load_right"]
    n = len(result.t) - 1
    resp = _respond(loop, ctrl, n, U=np.full((2, n + 1), load))
    assert max(_worst(result, resp).values()) <= TOL


def test_closed_loop_on_a_setpoint_and_from_another_pose_reproduces_simulate():
    sp = Setpoint(v_d=0.8, theta_d=-2.5)
    ctrl = _controller("discrete", sp, rate_hz=500.0)
    x0 = (1.0, -2.0, 7.0)  # the heading is wrapped, as simulate does
    result = simulate(sp, controller="discrete", rate_hz=500.0, duration=0.4, x0=x0)
    resp = _respond(ic.closed_loop(ctrl), ctrl, len(result.t) - 1, x0=x0)
    assert max(_worst(result, resp).values()) <= TOL
    assert ic.initial_state(ctrl, x0)[2] == pytest.approx(7.0 - 2.0 * math.pi, abs=1e-15)


# --- any controller: memories of bools, ints, floats and nested tuples ----------------------


class _Counters(NamedTuple):
    steps: int
    odd: bool


class _Nested(NamedTuple):
    counters: _Counters
    last: tuple  # (v, omega) at the previous sample
    integral: float


class _Gain(NamedTuple):
    k: float


def _nested_step(d, memory, t, x, xd, yd, hd):
    e_v = x.v - 1.0
    integral = memory.integral + e_v
    bias = 0.5 if memory.counters.odd else 0.0
    u = -d.k * e_v - 0.01 * integral + 0.1 * memory.last[0] + bias
    steer = -2.0 * x.omega + 0.01 * memory.counters.steps % 3
    nan = math.nan
    out = ControlOutput(u - steer, u + steer, xd[0], yd[0], nan, 1.0, nan, nan, nan, e_v, nan, nan)
    steps = memory.counters.steps + 1
    return out, _Nested(_Counters(steps, steps % 2 == 1), (x.v, x.omega), integral)


class _NestedController(Controller):
    """A test controller whose memory nests a record and a tuple (not registered)."""

    kernel_step = staticmethod(_nested_step)

    def __init__(self, reference, *, vehicle=None, rate_hz=1000.0):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        self.reset()

    @property
    def design(self):
        return _Gain(20.0)

    def initial_memory(self):
        return _Nested(_Counters(0, False), (0.0, 0.0), 0.0)


def test_a_nested_memory_is_a_state_and_comes_back_with_its_types():
    ref = make_trajectory("line")
    ctrl = _NestedController(ref)
    C = ic.controller_system(ctrl)
    assert C.state_labels == ["counters_steps", "counters_odd", "last[0]", "last[1]", "integral"]
    np.testing.assert_array_equal(ic.memory_vector(ctrl), np.zeros(5))
    n = 50
    resp = _respond(ic.closed_loop(ctrl, plant=VehicleParams(M=24.0)), ctrl, n)
    # the object's own loop
    dp = DiscretePlant.from_params(VehicleParams(M=24.0), ctrl.dt)
    ctrl.reset()
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(n + 1):
        out = ctrl.step_detail(k * ctrl.dt, x)
        assert resp.outputs[7, k] == out.u_left and resp.outputs[8, k] == out.u_right
        assert tuple(resp.outputs[:7, k]) == tuple(x)
        if k < n:
            x = plant_step(dp, x, out.u_left, out.u_right)
            back = ic.memory_from_vector(ctrl, resp.states[7:, k + 1])
            assert back == ctrl.memory
            assert type(back.counters.steps) is int and type(back.counters.odd) is bool
            assert type(back.last) is tuple and type(back.integral) is float
    assert ctrl.memory.counters.steps == n + 1


# --- bad input ----------------------------------------------------------------------------


class _Labelled(NamedTuple):
    label: str


class _StringMemory(_NestedController):
    def initial_memory(self):
        return _Labelled("x")


def _message(call):
    with pytest.raises(ParameterError) as info:
        call()
    text = str(info.value)
    assert "\n" not in text
    return text


def test_bad_input_is_named_in_one_line():
    ref = make_trajectory("sine")
    ctrl = _controller("discrete", ref)
    assert _message(lambda: ic.controller_system("discrete")) == (
        "controller must be a Controller instance (e.g. RunConfig(...).build_controller()), "
        "got 'discrete'"
    )
    assert _message(lambda: ic.closed_loop(None)).endswith("got None")
    assert _message(lambda: ic.plant_system(dt=0.0)) == "dt must be > 0, got 0"
    assert _message(lambda: ic.plant_system(dt=-1e-3)) == "dt must be > 0, got -0.001"
    assert _message(lambda: ic.drive_ss_discrete(dt="0.001")) == (
        "dt must be a real number, got '0.001'"
    )
    assert _message(lambda: ic.drive_ss_discrete(dt=math.inf)) == "dt must be finite, got inf"
    assert _message(lambda: ic.drive_ss(3)) == "vehicle must be a VehicleParams, got 3"
    assert _message(lambda: ic.plant_system(dt=1000.0)) == (
        "dt must be in [1e-05, 0.1] s (10 Hz to 100 kHz), got 1000"
    )
    assert _message(lambda: ic.drive_ss_discrete(dt=1e300)) == (
        "dt must be in [1e-05, 0.1] s (10 Hz to 100 kHz), got 1e+300"
    )
    assert _message(lambda: ic.drive_ss(name="a.b")) == (
        "name must not contain '.' (python-control's separator of system and signal), got 'a.b'"
    )
    assert _message(lambda: ic.closed_loop(ctrl, plant="heavy")) == (
        "plant must be a VehicleParams, got 'heavy'"
    )
    assert _message(lambda: ic.plant_system(dt=1e-3, load=1)) == (
        "load must be True or False, got 1"
    )
    assert _message(lambda: ic.plant_system(dt=1e-3, name="")) == (
        "name must be a non-empty string, got ''"
    )
    fields = ", ".join(ControlOutput._fields)
    assert _message(lambda: ic.controller_system(ctrl, signals=("u_left", "bogus"))) == (
        f"signals: unknown signal 'bogus'; choose from {fields}"
    )
    assert _message(lambda: ic.controller_system(ctrl, signals="u_left")) == (
        f"signals must be a non-empty sequence of names from {fields}; got 'u_left'"
    )
    assert _message(lambda: ic.controller_system(ctrl, signals=("s3", "s3"))) == (
        "signals must not repeat a name, got ('s3', 's3')"
    )
    assert _message(lambda: ic.closed_loop(ctrl, signals=("u_left", "s3"))) == (
        "signals of a closed loop must include u_left and u_right (the plant's inputs), "
        "got ('u_left', 's3')"
    )
    assert _message(lambda: ic.initial_state(ctrl, (0.0, 0.0))) == (
        "x0 must be X,Y,THETA (3 numbers) or a State (7), got 2 entries"
    )
    assert _message(lambda: ic.initial_state(ctrl, (0.0, 0.0, math.nan))) == (
        "x0 entry theta must be finite, got nan"
    )
    n = len(ic.memory_vector(ctrl))
    assert _message(lambda: ic.memory_from_vector(ctrl, [1.0])) == (
        f"vector must have {n} entries (the controller's memory), got 1"
    )
    assert _message(lambda: ic.memory_from_vector(ctrl, [math.nan] * n)) == (
        "vector entry held must be finite, got nan"
    )
    assert _message(lambda: ic.memory_vector(ctrl, (1.0, 2.0))) == (
        f"controller: the memory has 2 entries, the initial memory {n}"
    )
    assert _message(lambda: ic.memory_vector(ctrl, ("held",))) == (
        "controller: a memory must hold numbers and tuples of them, got ('held',)"
    )
    assert _message(lambda: ic.controller_system(_StringMemory(ref))) == (
        "controller: memory entry label is str; a state holds numbers (bool, int, float) "
        "and tuples of them"
    )


def _overflowing_step(d, memory, t, x, xd, yd, hd):
    u = math.exp(x.v)  # OverflowError for v > 709.78
    return ControlOutput(u, u, *([math.nan] * 10)), memory


class _Overflowing(_NestedController):
    kernel_step = staticmethod(_overflowing_step)


def test_an_overflowing_law_gives_nan_outputs_and_a_numerical_error_on_update():
    ctrl = _Overflowing(make_trajectory("line"))
    C = ic.controller_system(ctrl, signals=("u_left", "u_right", "s3"))
    x = ic.memory_vector(ctrl)
    fine = np.zeros(7)
    np.testing.assert_array_equal(C.output(0.0, x, fine)[:2], [1.0, 1.0])
    np.testing.assert_array_equal(C.dynamics(0.0, x, fine), x)
    huge = np.array([0.0, 0.0, 0.0, 1e3, 0.0, 0.0, 0.0])
    assert np.isnan(C.output(0.5, x, huge)).all()
    with pytest.raises(
        NumericalError,
        match=r"^controller: non-finite voltages at "
        r"t = 0.5 s for state X=0, Y=0, theta=0, v=1000,",
    ):
        C.dynamics(0.5, x, huge)


# --- the optional dependency --------------------------------------------------------------


def test_agvsmc_imports_without_python_control_and_the_bridge_says_how_to_install_it():
    code = (
        "import sys\n"
        "sys.modules['control'] = None  # python-control not installed\n"
        "import agvsmc, agvsmc.interop, agvsmc.cli\n"
        "try:\n"
        "    import agvsmc.interop.control\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
        "else:\n"
        "    raise SystemExit('imported without python-control')\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    message = run.stdout.strip()
    assert "\n" not in message and "pip install agvsmc[control]" in message


def _line_controller(name: str, rate: float):
    options = {"delay": 0.0} if name == "discrete" else {}  # (the SMC told no delay)
    config = RunConfig(
        reference=make_trajectory("line"),
        rate_hz=rate,
        controller={"name": name, "options": options},
    )
    return config, config.build_controller()


def _holds(config, delay: float) -> bool:
    """The simulated loop with the delay: no time at the voltage limit after 1 s and a
    late error under 1 mm (past the margin it breaks into a bang-bang oscillation)."""
    from agvsmc.plant.effects import PlantEffects
    from agvsmc.sim import run_montecarlo

    c = config.controller
    res = run_montecarlo(
        config.reference, runs=1, controller=c.name, rate_hz=config.rate_hz,
        duration=30.0, effects=PlantEffects(delay=delay), **c.options.as_dict(),
    )  # fmt: skip
    m = res.metrics
    return m["saturation_time_after_1s"][0] == 0.0 and m["position_error_late_max"][0] < 1e-3


@pytest.mark.parametrize("name", ["kanayama", "lqr"])
def test_the_common_delay_margin_of_a_baseline_is_where_the_simulated_loop_breaks(name):
    """The linearised margin against the nonlinear plant with a transport delay: held at
    0.95 of it, broken at 1.05 (100 Hz, where its crossovers lie well below Nyquist's)."""
    config, ctrl = _line_controller(name, 100.0)
    m = ic.loop_margins(ctrl)
    both = m["both"].delay_samples
    assert 1.0 < both < 5.0
    # a delay common to both channels breaks the loop no later than either alone (the
    # LQR's channels are decoupled: equal, to the accuracy of the eigenvalues' loci, 1e-6)
    assert both <= min(m["speed"].delay_samples, m["attitude"].delay_samples) * (1 + 1e-6)
    assert _holds(config, 0.95 * both) and not _holds(config, 1.05 * both)
    for ch in ("speed", "attitude"):
        lm = m[ch]
        assert lm.delay_margin == pytest.approx(math.radians(lm.phase_margin % 360) / lm.crossover)
        assert lm.delay_samples == pytest.approx(lm.delay_margin * 100.0)


def test_the_smc_s_classical_delay_margin_is_a_lower_bound_and_a_whole_sample_breaks_it():
    """Its crossovers near Nyquist's frequency make a delay inside the hold more than a
    phase lag (docs/margins.md): the classical margin holds, one sample does not."""
    config, ctrl = _line_controller("discrete", 100.0)
    both = ic.loop_margins(ctrl)["both"].delay_samples
    assert 0.3 < both < 1.0
    assert _holds(config, both) and not _holds(config, 1.0)


def test_a_delay_in_one_channel_alone_breaks_kanayama_sooner_than_in_both():
    """At 1 kHz a delay of the attitude channel alone breaks Kanayama's loop below 2.5
    samples, one of both channels only above 5; the simulation (both late) holds 5."""
    config, ctrl = _line_controller("kanayama", 1000.0)
    m = ic.loop_margins(ctrl)
    assert m["attitude"].delay_samples < 2.5 < 5.0 < m["both"].delay_samples
    assert _holds(config, 5.0)


def test_loop_margins_refuses_bad_input():
    _, ctrl = _line_controller("kanayama", 100.0)
    with pytest.raises(ParameterError) as err:
        ic.loop_margins(ctrl, settle=-1.0)
    assert str(err.value) == "settle must be in (0, 1000], got -1"
    with pytest.raises(ParameterError) as err:
        ic.loop_margins(ctrl, settle=1e9)  # (not a run of 1e11 samples)
    assert str(err.value) == "settle must be in (0, 1000], got 1e+09"
    with pytest.raises(ParameterError):
        ic.loop_margins("kanayama")
