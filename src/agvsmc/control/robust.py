"""Robust sliding mode control: the lumped disturbance in the sliding variables.

With a plant that differs from the nominal model (parameter errors, a load torque), each
sliding variable obeys ``ds/dt = R(s) + D(t)`` (continuous design) or
``s_{k+1} = s_k + T R(s_k) + delta_k`` (discrete design) instead of the reaching law: the
controller cancels the nominal model only. ``D`` (``delta``) is the *lumped disturbance*;
it is matched (it enters where the control does). docs/robust.md derives each of the
remedies here and states their limits.

* **Disturbance estimation** (discrete design, Su, Drakunov and Ozguner 2000): what the
  exact nominal ZOH model predicted for this sample, with the voltages actually applied,
  against what was measured, is ``delta`` one sample late; it is predicted one sample
  ahead and subtracted from the reaching-law target (:func:`delay_prediction`).
* **Switching gain** (continuous design): ``R(s) - K sgn(s)`` with ``K`` above the bound
  of ``|D|``, or ``- K sat(s / phi)`` with a boundary layer (:func:`switching_term`,
  :func:`disturbance_bounds`).
* **Extended state observer** (continuous design): an observer of ``(s, D)`` from the
  measured ``s`` and the rate the control asked for, ``D`` compensated
  (:func:`eso_update`, :func:`eso_gains`).

Plain-float kernels, compiled for the batch engine like every equation.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..plant.discrete import channel_inputs
from ..validation import Interval, NON_NEGATIVE, Validated, param
from .inner_loop import attitude_input_gain, speed_input_gain

__all__ = [
    "RobustTuning",
    "switching_term",
    "delay_prediction",
    "bounded_estimate",
    "estimate_bound",
    "eso_update",
    "eso_gains",
    "estimate_filter_gain",
    "disturbance_bounds",
    "Envelope",
    "SLOPE_WEIGHT",
    "HELD_GAIN_RATIO",
    "input_gain_ratios",
    "vehicle_input_gains",
]

_BOUNDED = Interval(0.0, 1e9, low_open=False, high_open=False)
_GAIN_SCALE = Interval(0.1, 10.0, low_open=False, high_open=False)

#: The largest ratio of a vehicle's input gain to the one the discrete design inverts
#: that its delayed estimate holds with margin (docs/robust.md, "Input-gain errors"): the
#: linearised loop is stable up to 2; with the 24 V limit, vehicles of the sine's
#: Monte Carlo are lost from about 1.9 on.
HELD_GAIN_RATIO = 1.85

#: Weight of the slope in the one-sample-ahead prediction of the disturbance estimate,
#: ``p_k = f_k + SLOPE_WEIGHT (f_k - f_{k-2})``: the slope over two samples, so that a
#: disturbance that ramps is predicted without lag, and the prediction has no gain at the
#: Nyquist frequency, where the estimate's feedback through an input-gain error would
#: oscillate (docs/robust.md, stability).
SLOPE_WEIGHT = 0.5


@dataclass(frozen=True, kw_only=True)
class RobustTuning(Validated):
    """Tuning of the robust SMC designs (each design uses only what it needs).

    The input gains the discrete design with the delayed estimate inverts default to the
    nominal model's (scale 1); a vehicle whose input gain may be more than about
    :data:`HELD_GAIN_RATIO` times nominal needs a larger one (:func:`input_gain_ratios`,
    docs/robust.md; a design without the estimate inverts the nominal gain: nothing
    would make up what a larger one withholds). The
    switching gains default to :func:`disturbance_bounds` for the paper's vehicle with
    +-20 % on every physical parameter and a 0.1 N m load on the sine, with the envelope of
    the paper's gains (the rule's, the default gains, give 14020 and 31290), plus 10 %
    (docs/robust.md; a test recomputes them); the boundary layer is one sample of the
    switching term (``phi = boundary_layer K T``: the thinnest layer whose linear gain
    ``K / phi = 1 / T`` the sampled loop still follows without chattering); the
    disturbance estimate is not filtered; the observer's bandwidth is half the Nyquist
    frequency (as fast as the sampling allows: the lumped disturbance moves with the
    motors' electrical time constant).
    """

    label = "robust"

    K_speed: float = param(5290.0, _BOUNDED, "switching gain on s3, m/s^3")
    K_attitude: float = param(6620.0, _BOUNDED, "switching gain on s4, rad/s^3")
    boundary_layer: float = param(
        1.0,
        Interval(0.0, 1e6, low_open=False, high_open=False),
        "boundary layer, in samples of the switching term (phi = boundary_layer K T; 0: sign)",
    )
    estimate_bandwidth: float = param(
        0.0, NON_NEGATIVE, "low-pass of the disturbance estimate, rad/s (0: none)"
    )
    input_gain_speed: float = param(
        1.0,
        _GAIN_SCALE,
        "input gain on s3 the discrete design with the delayed estimate inverts, times "
        "the nominal model's (a vehicle up to about 1.85 times it is held)",
    )
    input_gain_attitude: float = param(
        1.0,
        _GAIN_SCALE,
        "input gain on s4 the discrete design with the delayed estimate inverts, times "
        "the nominal model's",
    )
    observer_bandwidth: float = param(
        0.0,
        NON_NEGATIVE,
        "bandwidth of the extended "
        "state observer, rad/s (0: half the Nyquist "
        "frequency, pi rate / 2)",
    )


def estimate_filter_gain(bandwidth: float, T: float) -> float:
    """The per-sample gain ``alpha = 1 - exp(-bandwidth T)`` of the disturbance estimate's
    low-pass (1 for ``bandwidth = 0``: no filter).

    Parameters
    ----------
    bandwidth : float
        rad/s, 0 for none.
    T : float
        Sample period, s.

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        If ``bandwidth`` is at or above the Nyquist frequency ``pi / T``.
    """
    if bandwidth == 0.0:
        return 1.0
    _check_nyquist("estimate_bandwidth", bandwidth, T)
    return -math.expm1(-bandwidth * T)


def eso_gains(bandwidth: float, T: float) -> tuple[float, float]:
    """Gains ``(l1, l2)`` of the discrete extended state observer with both poles at
    ``exp(-bandwidth T)`` (:func:`eso_update`).

    Parameters
    ----------
    bandwidth : float
        Observer bandwidth, rad/s, below the Nyquist frequency ``pi / T``; 0 for the
        default, half the Nyquist frequency.
    T : float
        Sample period, s.

    Returns
    -------
    tuple of 2 floats
        ``l1 = 1 - p^2`` (dimensionless) and ``l2 = (1 - p)^2 / T`` (1/s).

    Raises
    ------
    ParameterError
        If ``bandwidth`` is not in ``(0, pi / T)``.
    """
    if bandwidth == 0.0:
        bandwidth = 0.5 * math.pi / T
    _check_nyquist("observer_bandwidth", bandwidth, T)
    p = math.exp(-bandwidth * T)
    return 1.0 - p * p, (1.0 - p) ** 2 / T


def _check_nyquist(name: str, bandwidth: float, T: float) -> None:
    nyquist = math.pi / T
    if bandwidth >= nyquist:
        raise ParameterError(
            f"robust: {name} must be below the Nyquist frequency "
            f"pi * rate = {nyquist:g} rad/s, got {bandwidth:g}"
        )


@_jit.twin
def switching_term(s: float, K: float, phi: float) -> float:
    """``-K sgn(s)``, or ``-K sat(s / phi)`` with a boundary layer ``phi > 0``.

    Parameters
    ----------
    s : float
        Sliding variable.
    K : float
        Switching gain (unit of s per second), ``>= 0``.
    phi : float
        Boundary layer (unit of s), 0 for the sign function.

    Returns
    -------
    float
    """
    if K == 0.0:
        return 0.0
    if phi > 0.0:
        x = s / phi
        if x > 1.0:
            x = 1.0
        elif x < -1.0:
            x = -1.0
        return -K * x
    if s > 0.0:
        return -K
    if s < 0.0:
        return K
    return 0.0


@_jit.twin
def bounded_estimate(value: float, bound: float) -> float:
    """A disturbance estimate clipped to what the drive can cancel, ``[-bound, bound]``
    (``bound = inf``: unbounded).

    The anti-windup of the delayed estimate (docs/design-rule.md, "The saturated start"):
    ``bound`` is the change of ``s`` over one sample that the whole voltage range gives,
    ``2 u_max |ds'/du'|`` (:func:`estimate_bound`). An estimate beyond it cannot be
    cancelled by any voltage; one that grows there while the voltage is clipped only
    delays the recovery.

    Parameters
    ----------
    value : float
        The estimate (unit of ``s``).
    bound : float
        Its largest magnitude, > 0.

    Returns
    -------
    float
    """
    if value > bound:
        return bound
    if value < -bound:
        return -bound
    return value


def estimate_bound(input_gain: float, u_max: float) -> float:
    """The bound of :func:`bounded_estimate` for a channel whose ``s`` at the next sample
    moves by ``input_gain`` per volt of ``u'_1 = u_L + u_R`` (or ``u'_2 = u_R - u_L``),
    each in ``[-2 u_max, 2 u_max]``: ``2 u_max |input_gain|``.

    Parameters
    ----------
    input_gain : float
        ``ds'/du'`` of the exact ZOH model (:func:`~agvsmc.control.inner_loop.speed_input_gain`
        for ``s3``, :func:`~agvsmc.control.inner_loop.attitude_input_gain` for ``s4``), 1/V in
        the unit of ``s``.
    u_max : float
        Voltage limit per wheel, V.

    Returns
    -------
    float
    """
    return 2.0 * u_max * abs(input_gain)


@_jit.twin
def delay_prediction(delta: float, f1: float, f2: float, n: int, alpha: float):
    """The disturbance estimate of a discrete channel, predicted one sample ahead.

    ``delta`` is this sample's measured ``s`` minus the nominal model's prediction of it:
    the disturbance of the last sample. It is low-passed (``f_k = f_{k-1} +
    alpha (delta - f_{k-1})``, ``alpha = 1``: not filtered) and predicted with the slope
    over two samples, ``p = f_k + SLOPE_WEIGHT (f_k - f_{k-2})``.

    Parameters
    ----------
    delta : float
        Measured disturbance of the last sample (unit of s).
    f1, f2 : float
        The filtered estimates of the last two samples.
    n : int
        Estimates before this one (0, 1, 2 or more).
    alpha : float
        Per-sample gain of the low-pass, in ``(0, 1]``.

    Returns
    -------
    p, f : float
        The prediction for the next sample and this sample's filtered estimate.
    """
    if n == 0:
        f = delta
    else:
        f = f1 + alpha * (delta - f1)
    if n < 2:
        return f, f
    return f + SLOPE_WEIGHT * (f - f2), f


@_jit.twin
def eso_update(
    started: bool, z: float, w: float, rate: float, s: float, l1: float, l2: float, T: float
):
    """One step of the extended state observer of ``ds/dt = rate + D``.

    Predict ``z^- = z + T (rate + w)``, correct with the measured ``s``:
    ``z = z^- + l1 (s - z^-)``, ``w = w + l2 (s - z^-)`` (:func:`eso_gains`). At the first
    sample (not ``started``) the observer starts at ``z = s``, ``w = 0``.

    Parameters
    ----------
    started : bool
        Whether ``z``, ``w`` and ``rate`` are those of a previous sample.
    z, w : float
        Estimates of ``s`` and ``D`` at the last sample.
    rate : float
        ``ds/dt`` the nominal model gave over the last sample (the reaching rate asked
        for, corrected for clipped voltages).
    s : float
        The measured sliding variable now.
    l1, l2 : float
        Observer gains.
    T : float
        Sample period, s.

    Returns
    -------
    z, w : float
    """
    if not started:
        return s, 0.0
    z_pred = z + T * (rate + w)
    e = s - z_pred
    return z_pred + l1 * e, w + l2 * e


@dataclass(frozen=True)
class Envelope:
    """The operating range over which the disturbance is bounded (SI units): the largest
    ``|v|``, ``|dv/dt|``, ``|d2v/dt2|``, ``|omega|``, ``|domega/dt|`` and ``|d3theta/dt3|``
    of the nominal closed loop on the reference."""

    v: float
    dv: float
    ddv: float
    omega: float
    domega: float
    dddtheta: float

    @classmethod
    def of(cls, result) -> "Envelope":
        """The envelope of a nominal run (rates by differences of the recorded samples).

        Parameters
        ----------
        result : SimulationResult
            A single run.

        Returns
        -------
        Envelope
        """
        dt = float(result.t[1] - result.t[0])
        v, w = np.asarray(result.v), np.asarray(result.omega)
        dv, dw = np.diff(v) / dt, np.diff(w) / dt
        return cls(
            float(np.max(np.abs(v))),
            float(np.max(np.abs(dv))),
            float(np.max(np.abs(np.diff(dv) / dt))),
            float(np.max(np.abs(w))),
            float(np.max(np.abs(dw))),
            float(np.max(np.abs(np.diff(dw) / dt))),
        )


def disturbance_bounds(vehicle, rel: float, load: float, envelope: Envelope) -> tuple[float, float]:
    """Bounds of the lumped disturbance ``|D|`` of the continuous design (m/s^3, rad/s^3).

    With the control of Eq 49, a true drive (primed) instead of the nominal one gives
    ``ds3/dt = R(s3) + D3``,
    ``D3 = (g_v'/g_v - 1) Q3 + g_v' (k_R S_v - k_R' S_v') dv/dt
    + g_v' (2 k_e / r - 2 k_e' / r') v - 2 g_v' k_R' T_load``, ``g_v = 1 / (k_T S_v)``,
    where ``Q3`` is the nominal model's ``d2v/dt2`` (Eq 31), and likewise (Eq 50)
    ``D4 = (g_a'/g_a - 1) Q4 + g_a' (k_R S_th - k_R' S_th') domega/dt
    + g_a' (k_e l / r - k_e' l' / r') omega``, ``Q4`` the nominal ``d3theta/dt3`` (a load
    equal on both wheels does not turn the vehicle). Each term is bounded over the
    operating ``envelope`` and the bound is maximised over the corners of the parameter
    box (each of the nine physical parameters at ``1 -+ rel`` times nominal: 512 corners).

    Parameters
    ----------
    vehicle : VehicleParams
        Nominal vehicle.
    rel : float
        Relative error of every physical parameter (half-width), ``0 <= rel < 1``.
    load : float
        Largest load torque on each wheel, N m.
    envelope : Envelope
        The operating range.

    Returns
    -------
    tuple of 2 floats
        ``(max |D3|, max |D4|)``.
    """
    from ..plant.vehicle import attitude_inertia, speed_inertia

    def terms(p):
        r, l, J, M, m, J_z, k_T, k_R, k_e = p
        S_v, S_th = speed_inertia(r, J, M, m), attitude_inertia(r, l, J, m, J_z)
        return (
            1.0 / (k_T * S_v),
            1.0 / (k_T * S_th),
            k_R * S_v,
            k_R * S_th,
            2.0 * k_e / r,
            k_e * l / r,
            k_R,
        )

    g_v, g_a, rs_v, rs_a, emf_v, emf_a, _ = terms(vehicle.physical)
    nominal = np.asarray(vehicle.physical, dtype=float)
    d3 = d4 = 0.0
    for signs in itertools.product((-1.0, 1.0), repeat=len(nominal)):
        tg_v, tg_a, trs_v, trs_a, temf_v, temf_a, tk_R = terms(
            tuple(nominal * (1.0 + rel * np.asarray(signs)))
        )
        e3 = (
            abs(tg_v / g_v - 1.0) * envelope.ddv
            + tg_v * abs(rs_v - trs_v) * envelope.dv
            + tg_v * abs(emf_v - temf_v) * envelope.v
            + 2.0 * tg_v * tk_R * abs(load)
        )
        e4 = (
            abs(tg_a / g_a - 1.0) * envelope.dddtheta
            + tg_a * abs(rs_a - trs_a) * envelope.domega
            + tg_a * abs(emf_a - temf_a) * envelope.omega
        )
        d3, d4 = max(d3, e3), max(d4, e4)
    return d3, d4


@_jit.twin
def vehicle_input_gains(coefs, T, c0, c1, c2, out) -> None:
    """Each vehicle's ``ds3'/du'_1`` and ``ds4'/du'_2`` of its exact ZOH model
    (:func:`~agvsmc.plant.discrete.channel_inputs`,
    :func:`~agvsmc.control.inner_loop.speed_input_gain`,
    :func:`~agvsmc.control.inner_loop.attitude_input_gain`), into ``out``.

    Parameters
    ----------
    coefs : ndarray, shape (N, 5)
        The vehicles' model coefficients (:func:`~agvsmc.plant.vehicle.model_coefficients`).
    T : float
        Sample period, s.
    c0, c1, c2 : float
        Surface coefficients of the design.
    out : ndarray, shape (N, 2)
        Written: the gains on ``s3`` and on ``s4``.
    """
    for i in range(coefs.shape[0]):
        gam_v, gam_a = channel_inputs(coefs[i], T)
        out[i, 0] = speed_input_gain(gam_v, c0)
        out[i, 1] = attitude_input_gain(gam_a, c1, c2)


def input_gain_ratios(vehicle, params, T: float, c0: float, c1: float, c2: float):
    """How much more each vehicle's drive moves the next sample's sliding variables per
    volt than the nominal vehicle's: ``ds3'/du'_1`` and ``ds4'/du'_2`` of the exact
    zero-order-hold model of each (:func:`~agvsmc.control.inner_loop.speed_input_gain`,
    :func:`~agvsmc.control.inner_loop.attitude_input_gain`), over the nominal's
    (:func:`vehicle_input_gains`, compiled: 20,000 vehicles in 35-60 ms).

    The discrete designs invert the nominal gain (times ``input_gain_speed``,
    ``input_gain_attitude`` of :class:`RobustTuning`); their delayed estimate holds a
    vehicle whose ratio to the inverted gain is below 2 (docs/robust.md, "Input-gain
    errors").

    Parameters
    ----------
    vehicle : VehicleParams
        The nominal vehicle.
    params : array_like, shape (N, 9)
        True physical parameters (:data:`agvsmc.plant.PHYSICAL` order).
    T : float
        Sample period, s.
    c0, c1, c2 : float
        Surface coefficients of the design.

    Returns
    -------
    (ndarray, ndarray)
        The ratios on ``s3`` and on ``s4``, shape (N,) each.
    """
    from ..plant.vehicle import model_coefficients

    params = np.atleast_2d(np.asarray(params, dtype=float))
    coefs = np.stack(model_coefficients(*params.T), axis=1)
    nominal = np.asarray([model_coefficients(*vehicle.physical)], dtype=float)
    g = np.empty((len(coefs), 2))
    n = np.empty((1, 2))
    input_gains = _jit.compiled_twin(vehicle_input_gains)
    input_gains(coefs, float(T), float(c0), float(c1), float(c2), g)
    input_gains(nominal, float(T), float(c0), float(c1), float(c2), n)
    g3, g4, n3, n4 = g[:, 0], g[:, 1], n[:, 0], n[:, 1]
    return g3 / n3[0], g4 / n4[0]
