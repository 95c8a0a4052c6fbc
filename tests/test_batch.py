"""Batch engine groundwork: the compiled kernel is the single-run simulator, vehicle by vehicle."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from agvsmc import ParameterError, Setpoint, make_trajectory, simulate
from agvsmc._jit import TWINNED, compiled
from agvsmc.batch import SERIES, run_batch
from agvsmc.metrics import METRIC_NAMES
from agvsmc.reaching import LAWS, rate_by_code


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_one_vehicle_equals_the_single_run_simulator(mode):
    ref = make_trajectory("function")
    r = simulate(ref, duration=2.0, controller=mode, x0=(0.1, -0.2, 0.3))
    final, metrics, series = run_batch(ref, [[0.1, -0.2, 0.3]], duration=2.0, controller=mode)
    u = series[..., [SERIES.index("u_left"), SERIES.index("u_right")]]
    assert np.max(np.abs(u[0, :, 0] - r.u_left)) <= 1e-12
    assert np.max(np.abs(u[0, :, 1] - r.u_right)) <= 1e-12
    assert final[0, 0] == pytest.approx(r.x[-1], abs=1e-12)
    assert final[0, 1] == pytest.approx(r.y[-1], abs=1e-12)
    for name, value in zip(METRIC_NAMES, metrics[0]):
        expected = r.metrics[name]
        if expected is None:
            assert np.isnan(value), name
        else:
            assert value == pytest.approx(expected, rel=1e-12, abs=1e-15), name


def test_each_vehicle_is_its_own_run_and_threads_do_not_matter():
    ref = make_trajectory("sine")
    x0 = np.array([[0.0, 0.0, 0.0], [0.5, -0.3, 1.0], [-1.0, 0.2, -2.5]])
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one, _, u1 = run_batch(ref, x0, duration=1.0, n_record=3)
        numba.set_num_threads(max(1, numba.config.NUMBA_NUM_THREADS))
        many, _, u2 = run_batch(ref, x0, duration=1.0, n_record=3)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(one, many) and np.array_equal(u1, u2)
    for i in range(3):
        r = simulate(ref, duration=1.0, x0=tuple(x0[i]))
        assert np.max(np.abs(u1[i, :, SERIES.index("u_left")] - r.u_left)) <= 1e-12


def test_python_kernel_equals_compiled_kernel():
    ref = make_trajectory("circle")
    a, ma, ua = run_batch(ref, [[0.2, 0.1, 0.0]], duration=0.5, compiled=True)
    b, mb, ub = run_batch(ref, [[0.2, 0.1, 0.0]], duration=0.5, compiled=False)
    assert np.max(np.abs(ua - ub)) <= 1e-12 and np.max(np.abs(a - b)) <= 1e-12
    np.testing.assert_allclose(ma, mb, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", list(LAWS))
def test_compiled_rate_twins_equal_python(name):
    law = LAWS[name]()
    fast = compiled().rate_by_code
    for s in (-1e12, -3.0, -1e-9, 0.0, 0.4, 1.0, 7.5, 1e12):
        assert fast(law.code, law.kernel_params, s) == rate_by_code(law.code, law.kernel_params, s)


def test_every_twin_is_built_from_the_original_code():
    import importlib

    twins = compiled()
    for mod, fn in TWINNED:
        original = getattr(importlib.import_module(f"agvsmc.{mod}"), fn)
        assert getattr(twins, fn).py_func.__code__ is original.__code__, fn
    run_batch(make_trajectory("sine"), [[0.0, 0.0, 0.0]], duration=0.01)
    assert twins.run_kernel.signatures  # compiled (or loaded from the cache) and run


def test_bad_batch_input():
    with pytest.raises(ParameterError) as exc:
        run_batch(make_trajectory("sine"), [[0.0, 0.0]], duration=0.1)
    assert str(exc.value) == "x0 must be finite poses of shape (N, 3), got (1, 2)"
    with pytest.raises(ParameterError) as exc:
        run_batch(Setpoint(), [[0.0, 0.0, 0.0]], duration=0.1)
    assert str(exc.value) == "run_batch: setpoint references are not supported yet"
