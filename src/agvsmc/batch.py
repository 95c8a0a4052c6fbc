"""Batch engine (groundwork): many vehicles, one controller design, compiled.

:func:`run_kernel` is written once, in plain Python over plain numbers, calling the same
scalar functions as the controller object (:func:`agvsmc.controller.control_law`) and
the simulator (:func:`agvsmc.vehicle.zoh_advance`). :mod:`agvsmc._jit` compiles it with
numba (``parallel=True``: vehicles in parallel, time inside); called as Python it is the
reference implementation. :func:`run_batch` prepares its inputs.

Status: nominal plant, per-vehicle initial pose, trajectory references. Parameter
uncertainty, disturbances, noise and streaming metrics are the next steps (issue 5).
"""

from __future__ import annotations

import math

import numpy as np

from .controller import SMCController
from .errors import ParameterError
from .vehicle import DiscretePlant

__all__ = ["run_kernel", "run_batch"]

prange = range  # the compiled twin sees numba.prange here


def run_kernel(ref, x0, n, T, ff, discrete, gains, motor, ddv_coef, law_code, law_params,
               phi_v, gam_v, phi_a, gam_a, plant_phi_v, plant_gam_v, plant_phi_a, plant_gam_a,
               nodes, n_record, u_out, final):
    """Simulate ``len(x0)`` vehicles for ``n`` samples.

    Parameters
    ----------
    ref : ndarray, shape (n + 1, 10)
        Reference derivatives at the samples: ``X_d .. X_d'''', Y_d .. Y_d''''``.
    x0 : ndarray, shape (N, 3)
        Initial poses; every vehicle starts at rest.
    n_record : int
        Vehicles ``0 .. n_record - 1`` have their voltages written to ``u_out``
        (shape ``(n_record, n + 1, 2)``).
    final : ndarray, shape (N, 7)
        Output: the state of each vehicle after ``n`` samples.

    The other arguments are those of :func:`agvsmc.controller.control_law` (``phi_v`` ..
    ``gam_a``: the controller's design model) and :func:`agvsmc.vehicle.zoh_advance`
    (``plant_phi_v`` .. ``plant_gam_a``, ``nodes``: the simulated plant).
    """
    for i in prange(x0.shape[0]):
        # arrays in, tuples for the scalar functions (a parallel loop cannot take tuples)
        g = (gains[0], gains[1], gains[2], gains[3], gains[4])
        mo = (motor[0], motor[1], motor[2], motor[3], motor[4], motor[5], motor[6], motor[7])
        dd = (ddv_coef[0], ddv_coef[1], ddv_coef[2])
        lp = (law_params[0], law_params[1], law_params[2], law_params[3], law_params[4],
              law_params[5])
        pv = ((phi_v[0, 0], phi_v[0, 1]), (phi_v[1, 0], phi_v[1, 1]))
        gv = (gam_v[0], gam_v[1])
        pa = ((phi_a[0, 0], phi_a[0, 1], phi_a[0, 2]), (phi_a[1, 0], phi_a[1, 1], phi_a[1, 2]),
              (phi_a[2, 0], phi_a[2, 1], phi_a[2, 2]))
        ga = (gam_a[0], gam_a[1], gam_a[2])
        qv = ((plant_phi_v[0, 0], plant_phi_v[0, 1]), (plant_phi_v[1, 0], plant_phi_v[1, 1]))
        hv = (plant_gam_v[0], plant_gam_v[1])
        qa = ((plant_phi_a[0, 0], plant_phi_a[0, 1], plant_phi_a[0, 2]),
              (plant_phi_a[1, 0], plant_phi_a[1, 1], plant_phi_a[1, 2]),
              (plant_phi_a[2, 0], plant_phi_a[2, 1], plant_phi_a[2, 2]))
        ha = (plant_gam_a[0], plant_gam_a[1], plant_gam_a[2])
        X, Y, th = x0[i, 0], x0[i, 1], x0[i, 2]
        v = dv = w = dw = 0.0
        has_prev = False
        prev = 0.0
        for k in range(n + 1):
            xd = (ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], ref[k, 4])
            yd = (ref[k, 5], ref[k, 6], ref[k, 7], ref[k, 8], ref[k, 9])
            out = control_law(X, Y, th, v, dv, w, dw, xd, yd, has_prev, prev, False,  # noqa: F821
                              (0.0, 0.0), ff, discrete, T, g, mo, dd, law_code, lp,
                              pv, gv, pa, ga)
            has_prev = True
            prev = out[4]
            if i < n_record:
                u_out[i, k, 0] = out[0]
                u_out[i, k, 1] = out[1]
            if k < n:
                X, Y, th, v, dv, w, dw = zoh_advance(qv, hv, qa, ha, nodes,  # noqa: F821
                                                     X, Y, th, v, dv, w, dw, out[0], out[1])
        final[i, 0] = X
        final[i, 1] = Y
        final[i, 2] = th
        final[i, 3] = v
        final[i, 4] = dv
        final[i, 5] = w
        final[i, 6] = dw


def run_batch(reference, x0, *, law=None, vehicle=None, gains=None, rate_hz=1000.0,
              duration=20.0, feedforward=True, controller="discrete", n_record=1,
              compiled=True):
    """Run :func:`run_kernel` for the initial poses ``x0`` (shape ``(N, 3)``).

    Returns
    -------
    final : ndarray, shape (N, 7)
        Final states.
    u : ndarray, shape (n_record, n + 1, 2)
        Voltages of the first ``n_record`` vehicles.
    """
    ctrl = SMCController(reference, law=law, vehicle=vehicle, gains=gains, rate_hz=rate_hz,
                         feedforward=feedforward, controller=controller)
    if ctrl._setpoint:
        raise ParameterError("run_batch: setpoint references are not supported yet")
    x0 = np.ascontiguousarray(np.atleast_2d(np.asarray(x0, dtype=float)))
    if x0.ndim != 2 or x0.shape[1] != 3 or not np.all(np.isfinite(x0)):
        raise ParameterError(f"x0 must be finite poses of shape (N, 3), got {x0.shape}")
    n = int(round(duration * ctrl.rate_hz))
    t = np.arange(n + 1) * ctrl.dt
    ref = np.ascontiguousarray(reference.evaluate(t).reshape(10, n + 1).T)
    plant = DiscretePlant.from_params(ctrl.vehicle, ctrl.dt)
    n_record = min(int(n_record), len(x0))
    u_out = np.zeros((n_record, n + 1, 2))
    final = np.zeros((len(x0), 7))
    arr = np.asarray
    args = (ref, x0, n, ctrl._T, ctrl.feedforward, ctrl._discrete, arr(ctrl._g), arr(ctrl._motor),
            arr(ctrl._ddv_coef), ctrl._law_code, arr(ctrl._law_params), arr(ctrl._phi_v),
            arr(ctrl._gam_v), arr(ctrl._phi_a), arr(ctrl._gam_a), arr(plant.phi_v),
            arr(plant.gam_v), arr(plant.phi_a), arr(plant.gam_a), arr(plant.nodes))
    if compiled:
        from ._jit import compiled as twins

        twins().run_kernel(*args, n_record, u_out, final)
    else:
        from . import controller as _c, vehicle as _v

        globals().setdefault("control_law", _c.control_law)
        globals().setdefault("zoh_advance", _v.zoh_advance)
        run_kernel(*args, n_record, u_out, final)
    return final, u_out
