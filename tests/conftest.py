"""Test configuration: deterministic property tests (no example database, fixed seed).

Run ``pytest --hypothesis-profile=explore`` for fresh random examples.
"""

import contextlib
import math
from typing import NamedTuple

import pytest
from hypothesis import settings

from agvsmc.control import ControlOutput, Controller

settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("deterministic")


@pytest.fixture
def cli(capsys):
    """``cli(*argv) -> (exit code, stdout, stderr)`` of one ``agvsmc`` command in-process."""
    from agvsmc.cli import main

    def run(*argv):
        code = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def energy_balance(p, voltages, T: float, n: int, load: float, sub: int) -> dict:
    """Energy conservation, independent of the energy metric's formula: the copper losses
    ``int R i^2 dt`` (R = k_R k_e), the change of the inductors' ``L i^2 / 2`` (L = k_T
    k_e), the kinetic energy gained and the work against the load (``i = T / k_e``, the
    motor torques ``T_L + T_R = S_v dv/dt + 2 T_load``, ``T_R - T_L = S_theta
    domega/dt``), integrated over ``sub`` sub-steps of each of ``n`` holds of ``T`` from
    rest, the terminal voltages of sub-step ``j`` of hold ``k`` being ``voltages(k, j)``:
    what the supply must have delivered, by term (their sum: ``total``)."""
    from scipy.integrate import trapezoid

    from agvsmc.plant import DiscretePlant, State, plant_step

    dp = DiscretePlant.from_params(p, T / sub)
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    R, L = p.k_R * p.k_e, p.k_T * p.k_e

    def currents(x):
        return (
            (0.5 * (p.S_v * x.dv_dt - p.S_theta * x.domega_dt) + load) / p.k_e,
            (0.5 * (p.S_v * x.dv_dt + p.S_theta * x.domega_dt) + load) / p.k_e,
        )

    i0 = currents(x)
    copper = distance = 0.0
    for k in range(n):
        loss, speed = [], []
        for j in range(sub + 1):
            i_l, i_r = currents(x)
            loss.append(R * (i_l**2 + i_r**2))
            speed.append(x.v)
            if j < sub:
                u_l, u_r = voltages(k, j)
                x = plant_step(dp, x, u_l - p.k_R * load, u_r - p.k_R * load)
        copper += trapezoid(loss, dx=T / sub)
        distance += trapezoid(speed, dx=T / sub)
    i1 = currents(x)
    inductors = 0.5 * L * (i1[0] ** 2 + i1[1] ** 2 - i0[0] ** 2 - i0[1] ** 2)
    kinetic = 0.5 * (p.S_v / p.r) * x.v**2 + 0.5 * (p.S_theta * p.l / (2 * p.r)) * x.omega**2
    work = load * 2.0 * distance / p.r  # both wheels turn through distance / r
    terms = {"copper": copper, "inductors": inductors, "kinetic": kinetic, "work": work}
    return {**terms, "total": copper + inductors + kinetic + work}


# --------------------------------------------------------------- an open-loop controller


class _OpenLoopDesign(NamedTuple):
    u: float
    until: float  # the voltage is on until then, s (0 V after)


class _OpenLoopMemory(NamedTuple):
    pass


def _open_loop_step(d, memory, t, x, xd, yd, hd):
    u = d.u if t < d.until else 0.0
    nan = math.nan
    return ControlOutput(u, u, xd[0], yd[0], 0.0, 0.0, nan, nan, nan, nan, nan, nan), memory


class OpenLoop(Controller):
    """The same voltage on both wheels (open loop)."""

    kernel_step = staticmethod(_open_loop_step)

    def __init__(self, reference, *, vehicle=None, rate_hz=1000.0, u=0.0, until=math.inf):
        super().__init__(reference, vehicle=vehicle, rate_hz=rate_hz)
        self._design = _OpenLoopDesign(u, until)
        self.reset()

    @property
    def design(self):
        return self._design

    def initial_memory(self):
        return _OpenLoopMemory()


@contextlib.contextmanager
def open_loop_controllers(names: dict):
    """Register :class:`OpenLoop` controllers ``{name: {"u": V, "until": s}}`` for the
    block (the same voltage on both wheels), then remove them."""
    from agvsmc.control import CONTROLLERS, register_controller

    for name, kw in names.items():
        register_controller(name, OpenLoop, description="test", **kw)
    try:
        yield
    finally:
        for name in names:
            CONTROLLERS.pop(name)
