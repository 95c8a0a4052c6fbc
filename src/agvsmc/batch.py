"""Batch engine: many vehicles, one controller design, compiled.

:func:`run_kernel` is written once, in plain Python over plain numbers, calling the same
scalar functions as the controller object (:func:`agvsmc.controller.control_law`), the
simulator (:func:`agvsmc.vehicle.zoh_advance`) and the metrics
(:mod:`agvsmc.metrics`). :mod:`agvsmc._jit` compiles it with numba (``parallel=True``:
vehicles in parallel, time inside); called as Python it is the reference
implementation. :func:`run_batch` prepares its inputs for the nominal case;
:mod:`agvsmc.montecarlo` for uncertain vehicles with disturbances and noise.

Each vehicle has its own true parameters (hence its own exact discretisation, computed in
the kernel), initial pose, load-torque disturbance and noise, drawn from its own seed, so
the results do not depend on the number of threads or on how vehicles are chunked.
"""

from __future__ import annotations

import math

import numpy as np

from .controller import SMCController
from .errors import ParameterError
from .vehicle import quadrature_nodes

__all__ = ["run_kernel", "run_batch", "SERIES", "DIST_NONE", "DIST_CONSTANT", "DIST_SINE",
           "DIST_RANDOM"]

prange = range  # the compiled twin sees numba.prange here

#: Columns of the recorded series.
SERIES = ("t", "x", "y", "theta", "v", "omega", "e_x", "e_y", "s3", "s4", "u_left", "u_right")
DIST_NONE, DIST_CONSTANT, DIST_SINE, DIST_RANDOM = 0, 1, 2, 3


def matrix2(a):
    """A (2, 2) array as nested tuples (what the scalar functions take)."""
    return ((a[0, 0], a[0, 1]), (a[1, 0], a[1, 1]))


def matrix3(a):
    """A (3, 3) array as nested tuples."""
    return ((a[0, 0], a[0, 1], a[0, 2]), (a[1, 0], a[1, 1], a[1, 2]),
            (a[2, 0], a[2, 1], a[2, 2]))


def run_kernel(ref, x0, phys, seeds, n, T, ff, discrete, gains, motor, ddv_coef, law_code,
               law_params, phi_v, gam_v, phi_a, gam_a, node_tau, node_w, dist_kind,
               dist_amp, dist_freq, volt_noise, meas_noise, n_record, decimate, series_out,
               metrics_out, final_out, failed_out):
    """Simulate ``len(x0)`` vehicles for ``n`` samples of period ``T``.

    Parameters
    ----------
    ref : ndarray, shape (n + 1, 10)
        Reference derivatives at the samples: ``X_d .. X_d'''', Y_d .. Y_d''''``.
    x0 : ndarray, shape (N, 3)
        Initial poses; every vehicle starts at rest.
    phys : ndarray, shape (N, 9)
        True ``(r, l, J, M, m, J_z, k_T, k_R, k_e)`` of each simulated vehicle.
    seeds : ndarray of int64, shape (N,)
        Per-vehicle seeds of the disturbance and noise draws.
    gains .. gam_a
        The controller design (nominal), as for :func:`agvsmc.controller.control_law`.
    node_tau, node_w : ndarray
        Quadrature nodes of the position over one hold (:func:`agvsmc.vehicle.quadrature_nodes`).
    dist_kind, dist_amp, dist_freq
        Load torque on each wheel, N m: none, constant ``amp``, ``amp sin(2 pi freq t)`` or
        white ``amp N(0, 1)`` (independent per wheel), held over each sample; it enters
        the motor equation as the voltage ``k_R T_load``.
    volt_noise : float
        Std of additive voltage noise on each wheel, V.
    meas_noise : ndarray, shape (7,)
        Std of the noise on each state entry fed to the controller (SI units).
    n_record, decimate : int
        Vehicles ``0 .. n_record-1`` write every ``decimate``-th sample of :data:`SERIES`
        into ``series_out`` (shape ``(n_record, n // decimate + 1, 12)``).
    metrics_out : ndarray, shape (N, len(METRIC_NAMES)); final_out : (N, 7); failed_out : (N,)
        Outputs (NaN metrics and ``failed = 1`` for a vehicle whose run diverged).
    """
    noisy = volt_noise > 0.0 or dist_kind == DIST_RANDOM
    for j in range(7):
        if meas_noise[j] > 0.0:
            noisy = True
    u_max = motor[7]
    for i in prange(x0.shape[0]):
        # arrays in, tuples for the scalar functions (a parallel loop cannot take tuples)
        g = (gains[0], gains[1], gains[2], gains[3], gains[4])
        mo = (motor[0], motor[1], motor[2], motor[3], motor[4], motor[5], motor[6], motor[7])
        dd = (ddv_coef[0], ddv_coef[1], ddv_coef[2])
        lp = (law_params[0], law_params[1], law_params[2], law_params[3], law_params[4],
              law_params[5])
        pv = matrix2(phi_v)
        gv = (gam_v[0], gam_v[1])
        pa = matrix3(phi_a)
        ga = (gam_a[0], gam_a[1], gam_a[2])
        # this vehicle's own plant
        coef = model_coefficients(phys[i, 0], phys[i, 1], phys[i, 2], phys[i, 3],  # noqa: F821
                                  phys[i, 4], phys[i, 5], phys[i, 6], phys[i, 7], phys[i, 8])
        qphi_v, qgam_v, qphi_a, qgam_a, nodes = plant_coefficients(coef, T, node_tau, node_w)  # noqa: F821
        qv = matrix2(qphi_v)
        hv = (qgam_v[0], qgam_v[1])
        qa = matrix3(qphi_a)
        ha = (qgam_a[0], qgam_a[1], qgam_a[2])
        k_R_true = phys[i, 7]
        if noisy:
            np.random.seed(seeds[i])
        acc = np.zeros(N_ACC)  # noqa: F821
        X, Y, th = x0[i, 0], x0[i, 1], x0[i, 2]
        v = dv = w = dw = 0.0
        has_prev = False
        prev = 0.0
        failed = False
        for k in range(n + 1):
            t = k * T
            xd = (ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3], ref[k, 4])
            yd = (ref[k, 5], ref[k, 6], ref[k, 7], ref[k, 8], ref[k, 9])
            mX, mY, mth, mv, mdv, mw, mdw = X, Y, th, v, dv, w, dw
            if noisy:  # draw only for the entries that have noise
                if meas_noise[0] > 0.0:
                    mX += meas_noise[0] * np.random.standard_normal()
                if meas_noise[1] > 0.0:
                    mY += meas_noise[1] * np.random.standard_normal()
                if meas_noise[2] > 0.0:
                    mth += meas_noise[2] * np.random.standard_normal()
                if meas_noise[3] > 0.0:
                    mv += meas_noise[3] * np.random.standard_normal()
                if meas_noise[4] > 0.0:
                    mdv += meas_noise[4] * np.random.standard_normal()
                if meas_noise[5] > 0.0:
                    mw += meas_noise[5] * np.random.standard_normal()
                if meas_noise[6] > 0.0:
                    mdw += meas_noise[6] * np.random.standard_normal()
            out = control_law(mX, mY, mth, mv, mdv, mw, mdw, xd, yd, has_prev, prev, False,  # noqa: F821
                              (0.0, 0.0), ff, discrete, T, g, mo, dd, law_code, lp,
                              pv, gv, pa, ga)
            has_prev = True
            prev = out[4]
            if not (math.isfinite(out[0]) and math.isfinite(out[1])):
                failed = True
                break
            # tracking errors of the true vehicle
            e_x = X - xd[0]
            e_y = Y - yd[0]
            e_th = wrap_angle_scalar(th - out[4])  # noqa: F821
            e_v = v - out[5]
            if k == 0:
                metrics_start(acc, 0.0, T, 0.5 * n * T, e_v, e_th, u_max, True)  # noqa: F821
            metrics_step(acc, t, e_x, e_y, e_th, e_v, out[10], out[11], out[0], out[1])  # noqa: F821
            if i < n_record and k % decimate == 0:
                r = k // decimate
                series_out[i, r, 0] = t
                series_out[i, r, 1] = X
                series_out[i, r, 2] = Y
                series_out[i, r, 3] = wrap_angle_scalar(th)  # noqa: F821
                series_out[i, r, 4] = v
                series_out[i, r, 5] = w
                series_out[i, r, 6] = e_x
                series_out[i, r, 7] = e_y
                series_out[i, r, 8] = out[10]
                series_out[i, r, 9] = out[11]
                series_out[i, r, 10] = out[0]
                series_out[i, r, 11] = out[1]
            if k < n:
                u_l, u_r = out[0], out[1]
                if volt_noise > 0.0:
                    u_l += volt_noise * np.random.standard_normal()
                    u_r += volt_noise * np.random.standard_normal()
                if dist_kind == DIST_CONSTANT:
                    u_l -= k_R_true * dist_amp
                    u_r -= k_R_true * dist_amp
                elif dist_kind == DIST_SINE:
                    load = dist_amp * math.sin(2.0 * math.pi * dist_freq * t)
                    u_l -= k_R_true * load
                    u_r -= k_R_true * load
                elif dist_kind == DIST_RANDOM:
                    u_l -= k_R_true * dist_amp * np.random.standard_normal()
                    u_r -= k_R_true * dist_amp * np.random.standard_normal()
                X, Y, th, v, dv, w, dw = zoh_advance(qv, hv, qa, ha, nodes,  # noqa: F821
                                                     X, Y, th, v, dv, w, dw, u_l, u_r)
                if not math.isfinite(X + Y + th + v + dv + w + dw):
                    failed = True
                    break
        if failed:
            for j in range(metrics_out.shape[1]):
                metrics_out[i, j] = math.nan
            failed_out[i] = 1
        else:
            res = metrics_result(acc)  # noqa: F821
            for j in range(metrics_out.shape[1]):
                metrics_out[i, j] = res[j]
            failed_out[i] = 0
        final_out[i, 0] = X
        final_out[i, 1] = Y
        final_out[i, 2] = th
        final_out[i, 3] = v
        final_out[i, 4] = dv
        final_out[i, 5] = w
        final_out[i, 6] = dw


def kernel_inputs(ctrl: SMCController, reference, duration: float):
    """Arrays describing the controller design and the reference for :func:`run_kernel`."""
    n = int(round(duration * ctrl.rate_hz))
    t = np.arange(n + 1) * ctrl.dt
    ref = np.ascontiguousarray(reference.evaluate(t).reshape(10, n + 1).T)
    node_tau, node_w = quadrature_nodes(ctrl.vehicle, ctrl.dt)
    arr = np.asarray
    design = (ctrl.feedforward, ctrl._discrete, arr(ctrl._g), arr(ctrl._motor),
              arr(ctrl._ddv_coef), ctrl._law_code, arr(ctrl._law_params), arr(ctrl._phi_v),
              arr(ctrl._gam_v), arr(ctrl._phi_a), arr(ctrl._gam_a), node_tau, node_w)
    return n, ref, design


def kernel(compiled: bool = True):
    """The compiled kernel, or the Python one (the reference implementation)."""
    if compiled:
        import numba

        from ._jit import compiled as twins

        fast = twins().run_kernel

        def run(*args):
            # dynamic scheduling in blocks of 16 vehicles: runs differ in cost (a vehicle
            # that saturates or fails), so a static split would leave a thread idle
            with numba.parallel_chunksize(16):
                fast(*args)
        return run
    from . import controller, metrics, vehicle, frames

    env = globals()
    for mod, names in ((controller, ["control_law"]), (vehicle, ["zoh_advance",
                       "model_coefficients", "plant_coefficients"]),
                       (metrics, ["metrics_start", "metrics_step", "metrics_result", "N_ACC"]),
                       (frames, ["wrap_angle_scalar"])):
        for name in names:
            env.setdefault(name, getattr(mod, name))
    return run_kernel


def run_batch(reference, x0, *, law=None, vehicle=None, gains=None, rate_hz=1000.0,
              duration=20.0, feedforward=True, controller="discrete", n_record=1,
              compiled=True):
    """Nominal vehicles from the initial poses ``x0`` (shape ``(N, 3)``), no noise.

    Returns
    -------
    final : ndarray, shape (N, 7)
    metrics : ndarray, shape (N, len(METRIC_NAMES))
    series : ndarray, shape (n_record, n + 1, len(SERIES))
    """
    from .metrics import METRIC_NAMES

    ctrl = SMCController(reference, law=law, vehicle=vehicle, gains=gains, rate_hz=rate_hz,
                         feedforward=feedforward, controller=controller)
    if ctrl._setpoint:
        raise ParameterError("run_batch: setpoint references are not supported yet")
    x0 = np.ascontiguousarray(np.atleast_2d(np.asarray(x0, dtype=float)))
    if x0.ndim != 2 or x0.shape[1] != 3 or not np.all(np.isfinite(x0)):
        raise ParameterError(f"x0 must be finite poses of shape (N, 3), got {x0.shape}")
    n, ref, design = kernel_inputs(ctrl, reference, duration)
    N = len(x0)
    phys = np.tile(np.asarray(ctrl.vehicle.physical), (N, 1))
    n_record = min(int(n_record), N)
    series = np.zeros((n_record, n + 1, len(SERIES)))
    metrics = np.zeros((N, len(METRIC_NAMES)))
    final = np.zeros((N, 7))
    failed = np.zeros(N, dtype=np.int64)
    kernel(compiled)(ref, x0, phys, np.zeros(N, dtype=np.int64), n, ctrl._T, *design,
                     DIST_NONE, 0.0, 0.0, 0.0, np.zeros(7), n_record, 1, series, metrics,
                     final, failed)
    return final, metrics, series
