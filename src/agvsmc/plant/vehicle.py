"""The differential-drive AGV with DC motors (paper Eq 3-4, 17-33).

State vector, everywhere in agvsmc: :class:`State` ``(X, Y, theta, v, dv/dt, omega,
domega/dt)`` in m, m, rad, m/s, m/s^2, rad/s, rad/s^2. Inputs: armature voltages
``(u_L, u_R)`` in V. The dynamic part (Eq 33) is linear and splits into a speed channel
``[v, dv/dt]`` driven by ``u'_1 = u_L + u_R`` and an attitude channel
``[theta, omega, domega/dt]`` driven by ``u'_2 = u_R - u_L``; only the position
``(X, Y)`` (Eq 3-4) is nonlinear. The exact discrete-time propagation is in
:mod:`agvsmc.plant.discrete`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _jit
from ..errors import ParameterError
from ..validation import Interval, Validated, param

__all__ = [
    "VehicleParams",
    "State",
    "PHYSICAL",
    "STATE_NAMES",
    "speed_inertia",
    "attitude_inertia",
    "model_coefficients",
    "linear_model",
    "state_derivative",
    "MIN_ELECTRICAL_TIME_CONSTANT",
]


class State(NamedTuple):
    """The plant state (SI units): position (m), heading (rad), speed (m/s) and its rate
    (m/s^2), yaw rate (rad/s) and its rate (rad/s^2)."""

    X: float
    Y: float
    theta: float
    v: float
    dv_dt: float
    omega: float
    domega_dt: float


STATE_NAMES = State._fields

#: Shortest electrical time constant ``k_T / k_R`` accepted, s: below it the exact
#: discretisation loses accuracy (the matrix exponential of a stiffness above ~1e7).
MIN_ELECTRICAL_TIME_CONSTANT = 1e-7


def _range(low: float, high: float) -> Interval:
    return Interval(low, high, low_open=False, high_open=False)


@dataclass(frozen=True, kw_only=True)
class VehicleParams(Validated):
    """Physical parameters of the AGV (Sec IV-B) and its motors.

    The body and wheel values are the paper's. The paper gives no motor constants or
    voltage limit; the defaults are ours (docs/paper-notes.md, V3): an electrical time
    constant ``k_T / k_R = 1 ms``, and 5 V per wheel for 1 m/s.

    The motor model is ``u = k_T dT/dt + k_R T + k_e omega_wheel`` (Eq 25-26); for an
    armature ``u = L di/dt + R i + K_e omega``, ``T = K_t i``: ``k_T = L/K_t``,
    ``k_R = R/K_t``, ``k_e = K_e``.

    Every value must lie in a physically plausible range that the numerics honour (see
    :meth:`parameter_docs`); the electrical time constant ``k_T / k_R`` must be at least
    :data:`MIN_ELECTRICAL_TIME_CONSTANT`.
    """

    label = "vehicle"

    r: float = param(0.1, _range(1e-3, 10.0), "wheel radius, m")
    l: float = param(0.8, _range(1e-2, 100.0), "track: distance between the driven wheels, m")
    J: float = param(0.005, _range(1e-9, 1e6), "wheel moment of inertia, kg m^2")
    M: float = param(20.0, _range(1e-3, 1e6), "body mass, kg")
    m: float = param(1.0, _range(1e-6, 1e6), "wheel mass, kg")
    J_z: float = param(6.4, _range(1e-6, 1e8), "body yaw moment of inertia, kg m^2")
    k_T: float = param(0.002, _range(1e-9, 1e3), "motor constant k_T = L/K_t, V s/(N m)")
    k_R: float = param(2.0, _range(1e-6, 1e6), "motor constant k_R = R/K_t, V/(N m)")
    k_e: float = param(0.5, _range(1e-6, 1e3), "back-EMF constant, V s/rad")
    u_max: float = param(
        24.0, Interval(0.0, 1e4, high_open=False), "supply limit on each armature voltage, V"
    )
    current_max: float = param(
        0.0,
        Interval(0.0, 1e5, low_open=False, high_open=False),
        "the motor driver's current limit, A per motor (0: none)",
    )
    speed_max: float = param(
        0.0,
        Interval(0.0, 1e5, low_open=False, high_open=False),
        "the motor driver's wheel-speed limit, rad/s (0: none)",
    )

    def _check(self) -> None:
        tau = self.k_T / self.k_R
        if tau < MIN_ELECTRICAL_TIME_CONSTANT:
            raise ParameterError(
                f"vehicle: the electrical time constant k_T/k_R = {tau:g} s must be >= "
                f"{MIN_ELECTRICAL_TIME_CONSTANT:g} s (k_T={self.k_T:g}, k_R={self.k_R:g})"
            )

    @classmethod
    def from_datasheet(cls, **datasheet) -> "VehicleParams":
        """The model's parameters from what the data sheets give: motor (terminal
        resistance and inductance, torque constant, rotor inertia), gearbox (ratio,
        efficiency), wheels, total mass, footprint or yaw inertia, supply voltage
        (:class:`agvsmc.plant.datasheet.Datasheet`, whose defaults are a usual 24 V AGV
        hub drive; the mapping in docs/plant.md).

        Parameters
        ----------
        **datasheet
            Fields of :class:`~agvsmc.plant.datasheet.Datasheet` (SI units).

        Returns
        -------
        VehicleParams

        Raises
        ------
        ParameterError
            An unknown or invalid field, or a mapped value outside the model's ranges.

        Examples
        --------
        >>> VehicleParams.from_datasheet(gear_ratio=20.0, torque_constant=0.06).k_e
        1.2
        """
        from .datasheet import Datasheet

        return Datasheet.from_dict(datasheet).vehicle()

    @property
    def S_v(self) -> float:
        """``S_v = 2 J/r + 2 m r + r M`` (kg m): derived sign, see docs/paper-notes.md V1."""
        return speed_inertia(self.r, self.J, self.M, self.m)

    @property
    def S_theta(self) -> float:
        """``S_theta = J l/r + r m l + 2 r J_z / l`` (kg m^2): derived sign."""
        return attitude_inertia(self.r, self.l, self.J, self.m, self.J_z)

    @property
    def physical(self) -> tuple[float, ...]:
        """``(r, l, J, M, m, J_z, k_T, k_R, k_e)``: the arguments of :func:`model_coefficients`."""
        return (self.r, self.l, self.J, self.M, self.m, self.J_z, self.k_T, self.k_R, self.k_e)

    @property
    def torque_max(self) -> float:
        """The current limit as a motor torque per wheel, ``k_e current_max`` (the model's
        ``i = T / k_e``), N m (inf: none)."""
        return self.k_e * self.current_max if self.current_max > 0.0 else math.inf

    @property
    def wheel_speed_max(self) -> float:
        """The wheel-speed limit, rad/s (inf: none)."""
        return self.speed_max if self.speed_max > 0.0 else math.inf

    @property
    def electrical_time_constant(self) -> float:
        """``k_T / k_R``, s."""
        return self.k_T / self.k_R


#: Names of :attr:`VehicleParams.physical`, in order.
PHYSICAL = ("r", "l", "J", "M", "m", "J_z", "k_T", "k_R", "k_e")


@_jit.twin
def speed_inertia(r: float, J: float, M: float, m: float) -> float:
    """``S_v = 2 J/r + 2 m r + r M`` (Eq 29 with the derived sign), kg m.

    Parameters
    ----------
    r, J, M, m : float
        Wheel radius (m), wheel inertia (kg m^2), body and wheel mass (kg).

    Returns
    -------
    float
    """
    return 2.0 * J / r + 2.0 * m * r + r * M


@_jit.twin
def attitude_inertia(r: float, l: float, J: float, m: float, J_z: float) -> float:
    """``S_theta = J l/r + r m l + 2 r J_z / l`` (Eq 30 with the derived sign), kg m^2.

    Parameters
    ----------
    r, l, J, m, J_z : float
        Wheel radius and track (m), wheel inertia (kg m^2), wheel mass (kg), body yaw
        inertia (kg m^2).

    Returns
    -------
    float
    """
    return J * l / r + r * m * l + 2.0 * r * J_z / l


@_jit.twin
def model_coefficients(r, l, J, M, m, J_z, k_T, k_R, k_e) -> tuple[float, ...]:
    """Coefficients of Eq 31-32: ``(a_v, b, g_v, a_a, g_a)`` with

    ``d2v/dt2 = -a_v v - b dv/dt + g_v u'_1`` and
    ``d3theta/dt3 = -a_a omega - b domega/dt + g_a u'_2``.

    Parameters
    ----------
    r, l, J, M, m, J_z, k_T, k_R, k_e : float
        :attr:`VehicleParams.physical`.

    Returns
    -------
    tuple of 5 floats
    """
    S_v = speed_inertia(r, J, M, m)
    S_th = attitude_inertia(r, l, J, m, J_z)
    return (
        2.0 * k_e / (r * k_T * S_v),
        k_R / k_T,
        1.0 / (k_T * S_v),
        k_e * l / (r * k_T * S_th),
        1.0 / (k_T * S_th),
    )


def linear_model(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Eq 33 (with the derived signs of ``S_v``, ``S_theta``) as matrices.

    ``d/dt [v, dv/dt, theta, omega, domega/dt] = A [...] + B [u_L, u_R]``.

    Parameters
    ----------
    p : VehicleParams
        The vehicle.

    Returns
    -------
    A : ndarray, shape (5, 5)
    B : ndarray, shape (5, 2)
    """
    a_v, b, g_v, a_a, g_a = model_coefficients(*p.physical)
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 0] = -a_v
    A[1, 1] = -b
    A[2, 3] = 1.0
    A[3, 4] = 1.0
    A[4, 3] = -a_a
    A[4, 4] = -b
    B = np.zeros((5, 2))
    B[1, :] = g_v
    B[4, 0] = -g_a
    B[4, 1] = g_a
    return A, B


def state_derivative(p: VehicleParams, state, u_left: float, u_right: float) -> np.ndarray:
    """The full plant: Eq 3-4 and Eq 33.

    Parameters
    ----------
    p : VehicleParams
        The vehicle.
    state : array_like, shape (7,)
        ``(X, Y, theta, v, dv/dt, omega, domega/dt)``.
    u_left, u_right : float
        Armature voltages, V (taken as given: no saturation here).

    Returns
    -------
    ndarray, shape (7,)
        d(state)/dt.
    """
    X, Y, theta, v, dv, w, dw = state
    A, B = linear_model(p)
    lin = A @ np.array([v, dv, theta, w, dw]) + B @ np.array([u_left, u_right])
    return np.array(
        [v * math.cos(theta), v * math.sin(theta), lin[2], lin[0], lin[1], lin[3], lin[4]]
    )
