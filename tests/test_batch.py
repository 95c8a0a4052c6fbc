"""The batch engine: the compiled closed loop is the single-run simulator, vehicle by vehicle."""

from __future__ import annotations

import numpy as np
import pytest

from agvsmc import ParameterError, Setpoint, make_trajectory, simulate
from agvsmc._jit import compiled, twins
from agvsmc.laws import LAWS, rate_by_code
from agvsmc.sim import COLUMNS, METRIC_NAMES, run_batch


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_one_vehicle_equals_the_single_run_simulator(mode):
    ref = make_trajectory("function")
    r = simulate(ref, duration=2.0, controller=mode, x0=(0.1, -0.2, 0.3))
    b = run_batch(ref, [[0.1, -0.2, 0.3]], duration=2.0, controller=mode)
    assert np.array_equal(b.t, r.t)
    for j, name in enumerate(COLUMNS):
        assert np.max(np.abs(b.data[0, :, j] - getattr(r, name))) <= 1e-12, name
    np.testing.assert_allclose(b.final[0], r.final[0], rtol=0, atol=1e-12)
    for name, value in zip(METRIC_NAMES, b.metric_table[0]):
        expected = r.metrics[name]
        if expected is None:
            assert np.isnan(value), name
        else:
            assert value == pytest.approx(expected, rel=1e-12, abs=1e-15), name


def test_each_vehicle_is_its_own_run_and_threads_do_not_matter():
    ref = make_trajectory("sine")
    x0 = np.array([[0.0, 0.0, 0.0], [0.5, -0.3, 1.0], [-1.0, 0.2, -2.5]])
    from agvsmc.sim import RunConfig, run_vehicles

    config = RunConfig(reference=ref, duration=1.0, runs=3)
    params = np.tile(np.asarray(config.vehicle.physical), (3, 1))
    seeds = np.zeros(3, dtype=np.int64)
    one = run_vehicles(config, x0, params, seeds, record=3, decimate=1, threads=1, chunk=1)
    many = run_vehicles(config, x0, params, seeds, record=3, decimate=1, threads=2, chunk=1)
    assert np.array_equal(one.final, many.final) and np.array_equal(one.data, many.data)
    for i in range(3):
        r = simulate(ref, duration=1.0, x0=tuple(x0[i]))
        assert np.max(np.abs(one.u_left[i] - r.u_left)) <= 1e-12


def test_python_kernel_equals_compiled_kernel():
    ref = make_trajectory("circle")
    a = run_batch(ref, [[0.2, 0.1, 0.0]], duration=0.5, compiled=True)
    b = run_batch(ref, [[0.2, 0.1, 0.0]], duration=0.5, compiled=False)
    assert np.max(np.abs(a.data - b.data)) <= 1e-12 and np.max(np.abs(a.final - b.final)) <= 1e-12
    np.testing.assert_allclose(a.metric_table, b.metric_table, rtol=1e-12, atol=1e-15)


def test_setpoints_run_in_the_batch_engine_too():
    sp = Setpoint(v_d=1.0, theta_d=0.5)
    r = simulate(sp, duration=1.0, rate_hz=500.0)
    from agvsmc.sim import RunConfig, run_vehicles

    config = RunConfig(reference=sp, duration=1.0, rate_hz=500.0)
    b = run_vehicles(
        config,
        np.zeros((1, 3)),
        np.asarray([config.vehicle.physical]),
        np.zeros(1, dtype=np.int64),
        record=1,
        decimate=1,
    )
    assert np.max(np.abs(b.s3[0] - r.s3)) <= 1e-12 and np.max(np.abs(b.s4[0] - r.s4)) <= 1e-12
    assert np.all(np.isnan(b.x_d[0]))


@pytest.mark.parametrize("name", list(LAWS))
def test_compiled_rate_twins_equal_python(name):
    law = LAWS[name]()
    fast = compiled().rate_by_code
    for s in (-1e12, -3.0, -1e-9, 0.0, 0.4, 1.0, 7.5, 1e12):
        expected = law.rate(s)
        assert rate_by_code(law.code, law.kernel_params, s) == expected
        assert fast(law.code, law.kernel_params, s) == expected


def test_rate_by_code_refuses_an_unknown_code():
    law = LAWS["improved"]()
    with pytest.raises(ParameterError) as exc:
        rate_by_code(len(LAWS), law.kernel_params, 1.0)
    assert (
        str(exc.value)
        == f"unknown reaching-law code {len(LAWS)}; the codes are 0 to {len(LAWS) - 1}"
    )
    with pytest.raises(ValueError, match="unknown reaching-law code"):
        compiled().rate_by_code(len(LAWS), law.kernel_params, 1.0)
    with pytest.raises(ValueError, match="unknown reaching-law code"):
        compiled().rate_by_code(-1, law.kernel_params, 1.0)


def test_every_twin_is_built_from_the_original_code():
    ns = compiled()
    for fn in twins():
        assert getattr(ns, fn.__name__).py_func.__code__ is fn.__code__, fn.__name__
    run_batch(make_trajectory("sine"), [[0.0, 0.0, 0.0]], duration=0.01)
    from agvsmc.control import SMCController
    from agvsmc.sim import loop, loop_for

    kernel = loop_for(SMCController, compiled=True).run_chunk
    assert kernel.py_func.__code__ is loop.run_chunk.__code__
    assert kernel.signatures  # compiled (or loaded from the cache) and run


def test_bad_batch_input():
    with pytest.raises(ParameterError) as exc:
        run_batch(make_trajectory("sine"), [[0.0, 0.0]], duration=0.1)
    assert str(exc.value) == "x0 must be finite poses of shape (N, 3), got (1, 2)"
    with pytest.raises(ParameterError) as exc:
        run_batch(make_trajectory("sine"), [["a", 0.0, 0.0]], duration=0.1)
    assert str(exc.value) == "x0 must be finite poses of shape (N, 3), got [['a', 0.0, 0.0]]"
    with pytest.raises(ParameterError) as exc:
        run_batch(make_trajectory("sine"), [[0.0, 0.0, 0.0]], duration=0.1, record=1.5)
    assert str(exc.value) == "record must be an integer, got 1.5"


def _one_vehicle_kernel(duration):
    from agvsmc.sim import RunConfig, loop_for
    from agvsmc.sensing.estimator_kernel import estimator_memory
    from agvsmc.sim.engine import _estimator, _reference_grid, _spec
    from agvsmc.sim.loop import Truth
    from agvsmc.sim.metrics import N_ACC
    from agvsmc.plant import DiscretePlant, State

    config = RunConfig(reference=make_trajectory("sine"), duration=duration)
    ctrl = config.build_controller()
    ref = _reference_grid(config, np.arange(config.samples + 1) * config.dt, True)
    plant = DiscretePlant.from_params(config.vehicle, config.dt)
    nodes = np.array(plant.nodes)  # (apart from the record, as run_chunk passes them)
    plant = plant._replace(nodes=())
    v = config.vehicle
    estimator, slots = _estimator(config, array_nodes=True)
    run_vehicle = loop_for(type(ctrl), compiled=True).run_vehicle

    def run(stop):
        return run_vehicle(
            _spec(config, 1),
            ctrl.design,
            ctrl.initial_memory(),
            plant,
            Truth.of(v),
            State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            ref,
            0,
            np.zeros((0, len(COLUMNS))),
            np.zeros(N_ACC),
            stop,
            estimator,
            estimator_memory(estimator.slots),
            np.zeros((slots + 1, 5)),
            plant,
            plant,
            0.0,
            nodes,
            len(nodes),
            0,
        )

    return run


def test_the_stop_flag_ends_a_running_vehicle():
    from agvsmc.sim.loop import INTERRUPTED, OK, STOP_EVERY

    run = _one_vehicle_kernel(1.0)
    done = run(np.zeros(1, dtype=np.int64))
    assert (done.status, done.k) == (OK, 1000)
    stopped = run(np.ones(1, dtype=np.int64))
    assert (stopped.status, stopped.k) == (INTERRUPTED, 0)
    assert STOP_EVERY & (STOP_EVERY - 1) == 0


class _Interrupt(Exception):
    pass


@pytest.mark.parametrize("threads", [1, 2])
def test_ctrl_c_stops_even_one_compiled_vehicle_at_once(threads):
    import signal
    import threading
    import time

    from agvsmc import run_montecarlo

    ref = make_trajectory("sine")
    run_montecarlo(ref, runs=1, duration=0.01)  # compiled (or loaded) before the clock runs
    sent = []

    def on_sigint(signum, frame):
        raise _Interrupt()

    def fire():
        # once the compiled vehicle runs (its worker thread exists; the reference has been
        # sampled), not while the main thread is still in a long numpy call
        while not any(t.name.startswith("agvsmc-") for t in threading.enumerate()):
            time.sleep(0.005)
        time.sleep(0.2)
        sent.append(time.perf_counter())
        signal.raise_signal(signal.SIGINT)

    previous = signal.signal(signal.SIGINT, on_sigint)
    timer = threading.Timer(0.0, fire)
    try:
        timer.start()
        # one vehicle of 5e6 samples (the most a run may have): 2-3 s of work on a fast day
        with pytest.raises(_Interrupt):
            run_montecarlo(ref, runs=1, duration=4999.0, threads=threads)
        latency = time.perf_counter() - sent[0]
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert latency < 0.5
