"""A vehicle from its data sheets: motor, gearbox, wheels and body as a user knows them,
mapped to the model's lumped parameters (docs/plant.md, "A vehicle from its data
sheets").

The model's motor equation is ``u = k_T dT/dt + k_R T + k_e omega_wheel`` with ``T`` the
wheel torque. An armature ``u = L di/dt + R i + K_e,m omega_motor`` behind a gearbox of
ratio ``N`` (motor turns per wheel turn) and efficiency ``eta`` gives the wheel
``T = eta N K_t,m i`` and ``omega_motor = N omega_wheel``, so

* ``K_t = eta N K_t,m`` (N m/A at the wheel), ``k_T = L / K_t``, ``k_R = R / K_t``;
* ``k_e = N K_e,m`` (V s/rad at the wheel; ``K_e,m = K_t,m`` in SI units unless given);
* ``J = J_wheel + N^2 J_rotor`` (each wheel with its motor's rotor, reflected);
* ``M = m_total - 2 m_wheel`` (the body: everything but the two driven wheels),
  ``m = m_wheel``;
* ``J_z`` the body's yaw inertia, given, or that of a uniform rectangle of the footprint,
  ``M (length^2 + width^2) / 12``;
* ``u_max`` the supply voltage.

The gearbox loss lowers the torque per ampere and leaves the back-EMF: the dynamics are
exact. The model reads a current as ``T / k_e`` (the current sensors and the energy
metric), which with ``eta < 1`` is ``eta`` times the armature current.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ParameterError
from ..validation import Interval, Validated, param
from .vehicle import VehicleParams

__all__ = ["Datasheet"]


def _range(low: float, high: float, *, low_open: bool = False) -> Interval:
    return Interval(low, high, low_open=low_open, high_open=False)


_POS = _range(0.0, 1e6, low_open=True)


@dataclass(frozen=True, kw_only=True)
class Datasheet(Validated):
    """What the data sheets of a differential-drive AGV give (SI units, motor-shaft
    values for the motor). :meth:`vehicle` maps it to :class:`VehicleParams`.

    The defaults are a usual 24 V AGV hub drive (docs/plant.md: the worked example).
    """

    label = "vehicle.datasheet"

    resistance: float = param(0.3, _POS, "motor terminal resistance, ohm")
    inductance: float = param(5e-4, _range(1e-9, 10.0), "motor terminal inductance, H")
    torque_constant: float = param(0.06, _range(1e-6, 100.0), "motor torque constant, N m/A")
    back_emf_constant: float | None = param(
        None,
        _range(1e-6, 100.0),
        "motor back-EMF constant, V s/rad (default: the torque constant, SI)",
        optional=True,
    )
    gear_ratio: float = param(20.0, _range(1.0, 1e4), "motor turns per wheel turn")
    gear_efficiency: float = param(0.85, _range(0.0, 1.0, low_open=True), "gearbox efficiency")
    rotor_inertia: float = param(1.2e-5, _range(0.0, 1e3), "motor rotor inertia, kg m^2")
    wheel_radius: float = param(0.1, _range(1e-3, 10.0), "driven wheel radius, m")
    track: float = param(0.5, _range(1e-2, 100.0), "distance between the driven wheels, m")
    total_mass: float = param(60.0, _range(1e-3, 1e6), "the whole vehicle's mass, kg")
    wheel_mass: float = param(1.5, _range(1e-6, 1e5), "mass of each driven wheel, kg")
    wheel_inertia: float | None = param(
        None,
        _range(1e-9, 1e6),
        "each driven wheel's inertia about its axle, kg m^2 (default: a disc, m r^2 / 2)",
        optional=True,
    )
    yaw_inertia: float | None = param(
        None,
        _range(1e-6, 1e8),
        "the body's yaw inertia, kg m^2 (default: the footprint's, M (L^2 + W^2) / 12)",
        optional=True,
    )
    length: float = param(0.8, _range(1e-2, 100.0), "footprint length, m")
    width: float = param(0.6, _range(1e-2, 100.0), "footprint width, m")
    supply_voltage: float = param(24.0, _range(0.0, 1e4, low_open=True), "supply voltage, V")
    encoder_counts: float = param(
        4096.0, _range(1.0, 1e9), "encoder counts per motor revolution (after decoding)"
    )

    def _check(self) -> None:
        if self.total_mass <= 2.0 * self.wheel_mass:
            raise ParameterError(
                f"vehicle.datasheet: total_mass {self.total_mass:g} kg must exceed the two "
                f"driven wheels' {2.0 * self.wheel_mass:g} kg"
            )

    @property
    def wheel_torque_constant(self) -> float:
        """``K_t = eta N K_t,m``, N m/A at the wheel."""
        return self.gear_efficiency * self.gear_ratio * self.torque_constant

    @property
    def wheel_encoder_counts(self) -> float:
        """Encoder counts per wheel revolution (``Sensors.encoder_counts``)."""
        return self.encoder_counts * self.gear_ratio

    def vehicle(self) -> VehicleParams:
        """The model's parameters (the module's mapping).

        Returns
        -------
        VehicleParams

        Raises
        ------
        ParameterError
            A mapped value outside the model's ranges (named as the model's parameter).
        """
        K_t = self.wheel_torque_constant
        K_e = self.gear_ratio * (
            self.torque_constant if self.back_emf_constant is None else self.back_emf_constant
        )
        r = self.wheel_radius
        J_wheel = (
            0.5 * self.wheel_mass * r * r if self.wheel_inertia is None else self.wheel_inertia
        )
        M = self.total_mass - 2.0 * self.wheel_mass
        J_z = self.yaw_inertia
        if J_z is None:
            J_z = M * (self.length**2 + self.width**2) / 12.0
        try:
            return self._mapped(K_t, K_e, J_wheel, M, J_z)
        except ParameterError as exc:
            raise ParameterError(
                f"vehicle.datasheet: it maps to a vehicle the model refuses: {exc}"
            ) from None

    def _mapped(self, K_t: float, K_e: float, J_wheel: float, M: float, J_z: float):
        r = self.wheel_radius
        return VehicleParams(
            r=r,
            l=self.track,
            J=J_wheel + self.gear_ratio**2 * self.rotor_inertia,
            M=M,
            m=self.wheel_mass,
            J_z=J_z,
            k_T=self.inductance / K_t,
            k_R=self.resistance / K_t,
            k_e=K_e,
            u_max=self.supply_voltage,
        )

    @property
    def top_speed(self) -> float:
        """The no-load speed at the supply voltage, m/s (``u_max r / k_e``)."""
        return self.supply_voltage * self.wheel_radius / self.vehicle().k_e
