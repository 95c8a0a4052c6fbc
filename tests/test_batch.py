"""Batch engine groundwork: the compiled kernel is the single-run simulator, vehicle by vehicle."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from agvsmc import ParameterError, Setpoint, make_trajectory, simulate
from agvsmc._jit import TWINNED, compiled
from agvsmc.batch import run_batch
from agvsmc.reaching import LAWS, rate_by_code


@pytest.mark.parametrize("mode", ["discrete", "continuous"])
def test_one_vehicle_equals_the_single_run_simulator(mode):
    ref = make_trajectory("function")
    r = simulate(ref, duration=2.0, controller=mode, x0=(0.1, -0.2, 0.3))
    final, u = run_batch(ref, [[0.1, -0.2, 0.3]], duration=2.0, controller=mode)
    assert np.max(np.abs(u[0, :, 0] - r.u_left)) <= 1e-12
    assert np.max(np.abs(u[0, :, 1] - r.u_right)) <= 1e-12
    assert final[0, 0] == pytest.approx(r.x[-1], abs=1e-12)
    assert final[0, 1] == pytest.approx(r.y[-1], abs=1e-12)


def test_each_vehicle_is_its_own_run_and_threads_do_not_matter():
    ref = make_trajectory("sine")
    x0 = np.array([[0.0, 0.0, 0.0], [0.5, -0.3, 1.0], [-1.0, 0.2, -2.5]])
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one, u1 = run_batch(ref, x0, duration=1.0, n_record=3)
        numba.set_num_threads(max(1, numba.config.NUMBA_NUM_THREADS))
        many, u2 = run_batch(ref, x0, duration=1.0, n_record=3)
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(one, many) and np.array_equal(u1, u2)
    for i in range(3):
        r = simulate(ref, duration=1.0, x0=tuple(x0[i]))
        assert np.max(np.abs(u1[i, :, 0] - r.u_left)) <= 1e-12


def test_python_kernel_equals_compiled_kernel():
    ref = make_trajectory("circle")
    a, ua = run_batch(ref, [[0.2, 0.1, 0.0]], duration=0.5, compiled=True)
    b, ub = run_batch(ref, [[0.2, 0.1, 0.0]], duration=0.5, compiled=False)
    assert np.max(np.abs(ua - ub)) <= 1e-12 and np.max(np.abs(a - b)) <= 1e-12


@pytest.mark.parametrize("name", list(LAWS))
def test_compiled_rate_twins_equal_python(name):
    law = LAWS[name]()
    fast = compiled().rate_by_code
    for s in (-1e12, -3.0, -1e-9, 0.0, 0.4, 1.0, 7.5, 1e12):
        assert fast(law.code, law.kernel_params, s) == rate_by_code(law.code, law.kernel_params, s)


def test_every_twin_compiles_from_its_source():
    twins = compiled()
    assert all(hasattr(twins, fn) for _, fn in TWINNED)


def test_bad_batch_input():
    with pytest.raises(ParameterError) as exc:
        run_batch(make_trajectory("sine"), [[0.0, 0.0]], duration=0.1)
    assert str(exc.value) == "x0 must be finite poses of shape (N, 3), got (1, 2)"
    with pytest.raises(ParameterError) as exc:
        run_batch(Setpoint(), [[0.0, 0.0, 0.0]], duration=0.1)
    assert str(exc.value) == "run_batch: setpoint references are not supported yet"
