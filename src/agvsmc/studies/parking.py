"""The closed loop at rest: its linearisation at a route's goal (eigenvalues).

A vehicle parked at the goal of a route is at an equilibrium of the sampled closed loop:
the plant at rest at the goal pose, the controller's memory at its fixed point. Whether
that equilibrium is stable shows in the eigenvalues of the one-sample map's Jacobian,
the map being ``(x_k, m_k) -> (x_{k+1}, m_{k+1})`` -- the controller's ``kernel_step``
with the reference at rest, then the exact zero-order-hold plant step (the same functions
the simulator runs). :func:`rest_modes` computes it by central differences.

Two things to know when reading the eigenvalues (docs/controller.md, "Parking"):

* **The lateral offset is neutral, for every smooth controller.** At rest a differential
  drive cannot move sideways: to first order ``dY/dt = v sin(theta) ~ v theta`` is of second
  order at ``v = 0``. The linearisation cannot move that mode, whatever the controller
  (Brockett's condition: no smooth time-invariant feedback stabilises a unicycle to a
  point). A parking law accepts a lateral offset of the size it arrives with rather than
  turning toward it; that mode's eigenvalue is exactly 1 and its eigenvector the lateral
  position. Every other mode must lie inside the unit circle.
* **Finite-time reaching laws are not differentiable at** ``s = 0`` (``|s|^beta`` with
  ``beta < 1``), so the Jacobian depends on the size of the perturbation: the differences
  are taken at ``amplitude`` (default 1e-9, in the units of each state). The reaching
  law's secant there is steeper than any linear law's, so those modes are faster, not
  slower, than at larger amplitudes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import ParameterError
from ..paths.base import is_setpoint, path_end_time, reference_at
from ..plant.discrete import DiscretePlant, plant_step
from ..plant.vehicle import State

__all__ = ["RestModes", "rest_modes"]


class RestModes(NamedTuple):
    """The linearised closed loop at rest at a route's goal."""

    eigenvalues: np.ndarray  #: of the one-sample map, sorted by decreasing modulus
    eigenvectors: np.ndarray  #: columns, in the order of ``eigenvalues``
    names: tuple  #: the state entries: plant, then the controller's memory
    jacobian: np.ndarray  #: the one-sample map's Jacobian
    lateral: int  #: index (in ``eigenvalues``) of the lateral-offset mode

    @property
    def largest_other(self) -> float:
        """The largest modulus among the modes other than the lateral offset."""
        others = np.delete(np.abs(self.eigenvalues), self.lateral)
        return float(np.max(others)) if others.size else 0.0


def _floats(memory) -> list[int]:
    """Indices of the memory record's float fields (flags and counters stay fixed)."""
    return [j for j, v in enumerate(memory) if type(v) is float]


def rest_modes(
    controller, plant=None, *, amplitude: float = 1e-9, settle: int = 2000, load: float = 0.0
) -> RestModes:
    """The eigenvalues of the closed loop parked at the goal of ``controller``'s route.

    Parameters
    ----------
    controller : Controller
        A controller built for a path that comes to rest (a route, with ``end_time``).
    plant : VehicleParams, optional
        The true vehicle (default: the controller's nominal one).
    amplitude : float
        Size of the perturbations of the central differences (SI units of each entry).
    settle : int
        Samples run at rest from the goal before linearising, so that the controller's
        memory reaches its fixed point (a load's estimate, a held heading).
    load : float
        A constant load torque on each wheel, N m (the voltage ``-k_R T``).

    Returns
    -------
    RestModes

    Raises
    ------
    ParameterError
        A setpoint, or a path that never comes to rest.
    """
    ref = controller.reference
    end = None if is_setpoint(ref) else path_end_time(ref)
    if end is None:
        raise ParameterError("rest_modes: needs a path that comes to rest (a route)")
    true = controller.vehicle if plant is None else plant
    T = controller.dt
    dp = DiscretePlant.from_params(true, T)
    kernel, design = controller.kernel_step, controller.design
    t = end + 1.0
    xd, yd, hd = reference_at(ref, t)
    # the loop is invariant to translation: linearise about the goal at the origin (the
    # differences of positions of order 1 m would cost digits)
    xd, yd = (0.0,) + tuple(xd[1:]), (0.0,) + tuple(yd[1:])
    if not hd[0] == hd[0]:
        raise ParameterError(
            "rest_modes: the path has no heading channel at rest (a route has one)"
        )
    heading = hd[0]
    drop = true.k_R * load

    def step(x: State, memory):
        out, memory = kernel(design, memory, t, x, xd, yd, hd)
        return plant_step(dp, x, out.u_left - drop, out.u_right - drop), memory

    x = State(xd[0], yd[0], heading, 0.0, 0.0, 0.0, 0.0)
    memory = controller.initial_memory()
    for _ in range(settle):
        x, memory = step(x, memory)
    fields = _floats(memory)
    n_x = len(x)
    names = tuple(State._fields) + tuple(type(memory)._fields[j] for j in fields)

    def pack(x, memory) -> np.ndarray:
        return np.array([*x, *(memory[j] for j in fields)], dtype=float)

    def unpack(v):
        m = list(memory)
        for i, j in enumerate(fields):
            m[j] = float(v[n_x + i])
        return State(*map(float, v[:n_x])), type(memory)(*m)

    base = pack(x, memory)
    J = np.empty((base.size, base.size))
    for i in range(base.size):
        d = np.zeros(base.size)
        d[i] = amplitude
        plus = pack(*step(*unpack(base + d)))
        minus = pack(*step(*unpack(base - d)))
        J[:, i] = (plus - minus) / (2.0 * amplitude)
    mu, vec = np.linalg.eig(J)
    order = np.argsort(-np.abs(mu), kind="stable")
    mu, vec = mu[order], vec[:, order]
    lateral_dir = np.zeros(base.size)
    lateral_dir[0], lateral_dir[1] = -math.sin(heading), math.cos(heading)
    lateral = int(np.argmax(np.abs(vec.T.conj() @ lateral_dir) / np.linalg.norm(vec, axis=0)))
    return RestModes(mu, vec, names, J, lateral)
