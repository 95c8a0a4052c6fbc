"""A gain rule for the SMC (docs/design-rule.md): the surfaces and the outer loop from the
sample rate and the drive, as the baselines' bandwidth rule chooses theirs
(docs/baselines.md).

One inner bandwidth ``omega_i`` sets both sliding surfaces: the speed surface's error
decays as ``exp(-c0 t)`` with ``c0 = omega_i`` (Eq 45), the attitude surface's as a double
pole at ``-omega_i`` (``p^2 + c2 p + c1``, Eq 46: ``c2 = 2 omega_i``, ``c1 = omega_i^2``).
The outer loop (Eq 7-8) runs :data:`OUTER_SEPARATION` times slower: ``kx = ky = omega_i /
10``. ``omega_i`` is the smaller of

- ``SAMPLES_FRACTION * rate_hz``: about 20 samples per period at the bandwidth
  (``omega_i T = 0.3``; Astrom and Wittenmark, *Computer-Controlled Systems*, Sec 7.2), the
  baselines' cap;
- ``k_R / (DRIVE_SEPARATION * k_T)``: a decade below the motor's electrical corner
  ``k_R / k_T`` (1000 1/s on the paper's drive), which the surfaces do not shape.

On the paper's vehicle: 15 1/s at 50 Hz, 30 1/s at 100 Hz, 100 1/s at 1 kHz and above.

The continuous designs (``mode = "continuous"``: the paper's Eq 49-50 emulated, sampled
with a hold they do not model) take :data:`EMULATED_FRACTION` of the rate instead: with
their extended state observer the loop at rest at 100 Hz has a growing mode from
``omega_i T = 0.15`` on (measured: the largest mode 1.006 at 15 1/s, 1.020 at 30 1/s;
0.9985 at 10 1/s). At 1 kHz and above both caps give the drive's 100 1/s.

With a measured state (sensors other than exact: the estimator's estimate,
docs/estimation.md) the surfaces would turn the estimate's noise into voltage; ``omega_i``
is then at most ``SAMPLES_FRACTION`` times the pose-fix rate (the rate at which the
estimate is corrected; :data:`MEASURED_RATE_HZ` without fixes): 6 1/s with the default
20 Hz fixes. The outer loop is never slower than :data:`MIN_POSITION_RATE` (the baselines'
position rate).
"""

from __future__ import annotations

from ..plant.vehicle import VehicleParams
from ..sensing.sensors import Sensors
from ..validation import Interval, check_flag, check_instance, check_real

__all__ = [
    "SAMPLES_FRACTION",
    "EMULATED_FRACTION",
    "DRIVE_SEPARATION",
    "OUTER_SEPARATION",
    "MEASURED_RATE_HZ",
    "MIN_POSITION_RATE",
    "inner_bandwidth",
    "rule_gains",
]

#: ``omega_i T`` at the sampling cap (about 20 samples per period at the bandwidth).
SAMPLES_FRACTION = 0.3
#: ``omega_i T`` of the continuous designs, which are emulated (module text).
EMULATED_FRACTION = 0.1
#: How far below the motor's electrical corner ``k_R / k_T`` the surfaces stay.
DRIVE_SEPARATION = 10.0
#: How much slower the outer loop is than the surfaces.
OUTER_SEPARATION = 10.0
#: The rate a measured state is corrected at when there are no pose fixes, Hz (the default
#: fix rate, docs/estimation.md).
MEASURED_RATE_HZ = 20.0
#: The slowest outer loop, 1/s (the baselines' ``position_rate``, docs/baselines.md).
MIN_POSITION_RATE = 1.0

_RATE = Interval(10.0, 1e5, low_open=False, high_open=False)


def inner_bandwidth(
    rate_hz: float,
    vehicle: VehicleParams | None = None,
    sensors: Sensors | None = None,
    *,
    emulated: bool = False,
) -> float:
    """The surfaces' bandwidth ``omega_i`` of the rule, 1/s.

    Parameters
    ----------
    rate_hz : float
        Controller rate, 10 Hz to 100 kHz.
    vehicle : VehicleParams, optional
        The nominal vehicle of the design (default: the paper's).
    sensors : Sensors, optional
        What the controller is given (default: the exact state).
    emulated : bool, optional
        For a continuous design (default False: the discrete one): ``EMULATED_FRACTION``
        of the rate instead of ``SAMPLES_FRACTION``.

    Returns
    -------
    float
        ``min(SAMPLES_FRACTION * rate_hz, k_R / (DRIVE_SEPARATION * k_T))``, and with a
        measured state at most ``SAMPLES_FRACTION`` times the fix rate.
    """
    rate = check_real(rate_hz, "rate_hz", _RATE)
    vehicle = (
        VehicleParams() if vehicle is None else check_instance(vehicle, VehicleParams, "vehicle")
    )
    fraction = EMULATED_FRACTION if check_flag(emulated, "emulated") else SAMPLES_FRACTION
    omega = min(fraction * rate, vehicle.k_R / (DRIVE_SEPARATION * vehicle.k_T))
    if sensors is not None and not check_instance(sensors, Sensors, "sensors").exact:
        fixes = sensors.pose_rate if sensors.pose else MEASURED_RATE_HZ
        omega = min(omega, SAMPLES_FRACTION * fixes)
    return omega


def rule_gains(
    rate_hz: float,
    vehicle: VehicleParams | None = None,
    sensors: Sensors | None = None,
    *,
    emulated: bool = False,
) -> dict[str, float]:
    """The rule's surface and outer-loop gains (:class:`~agvsmc.control.Gains` fields).

    Parameters
    ----------
    rate_hz : float
        Controller rate, 10 Hz to 100 kHz.
    vehicle : VehicleParams, optional
        The nominal vehicle of the design (default: the paper's).
    sensors : Sensors, optional
        What the controller is given (default: the exact state).
    emulated : bool, optional
        For a continuous design (:func:`inner_bandwidth`).

    Returns
    -------
    dict
        ``kx``, ``ky`` (1/s), ``c0`` (1/s), ``c1`` (1/s^2), ``c2`` (1/s).
    """
    w = inner_bandwidth(rate_hz, vehicle, sensors, emulated=emulated)
    k = max(w / OUTER_SEPARATION, MIN_POSITION_RATE)
    return {"kx": k, "ky": k, "c0": w, "c1": w * w, "c2": 2.0 * w}
