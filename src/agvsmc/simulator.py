"""Sampled-data closed-loop simulation.

The controller (:class:`agvsmc.controller.SMCController`) runs at a fixed rate; its
voltages are held between samples (zero-order hold), and the plant is propagated
exactly over each hold interval (:class:`agvsmc.vehicle.DiscretePlant`). One row is
recorded per controller sample, ``t_k = k / rate`` for ``k = 0 .. n``.
"""

from __future__ import annotations

import math
import os
from array import array
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .controller import Gains, SMCController, Setpoint
from .errors import NumericalError, ParameterError
from .frames import wrap_angle
from .metrics import N_ACC, metrics_dict, metrics_result, metrics_start, metrics_step
from .reaching import ImprovedLaw, ReachingLaw
from .validation import check_real
from .vehicle import STATE_NAMES, DiscretePlant, VehicleParams, zoh_step

__all__ = ["SimulationResult", "DivergenceError", "simulate", "COLUMNS"]

#: Recorded time series, in this order (SI units: s, m, rad, m/s, rad/s, V).
COLUMNS = ("t", "x", "y", "theta", "v", "omega", "x_d", "y_d", "theta_d", "v_d",
           "e_x", "e_y", "e_theta", "e_v", "s3", "s4", "u_left", "u_right")

#: Longest run, in controller samples. Memory is about 0.3 kB per sample (the 18 recorded
#: series plus a working copy), so the limit is about 1.5 GB; a CSV of it is as large again.
MAX_SAMPLES = 5_000_000


class DivergenceError(NumericalError):
    """The closed loop diverged: the state or the controller's voltages became non-finite."""


@dataclass(frozen=True)
class SimulationResult:
    """Time series of a run, its configuration and its metrics.

    Attributes
    ----------
    t, x, y, theta, v, omega, x_d, y_d, theta_d, v_d, e_x, e_y, e_theta, e_v, s3, s4,
    u_left, u_right : ndarray, shape (n + 1,)
        One value per controller sample (see :data:`COLUMNS`). Angles are wrapped to
        ``(-pi, pi]``; ``x_d, y_d, e_x, e_y`` are NaN for inner-loop-only runs.
    config : dict
        Everything the run was configured with (JSON-ready).
    metrics : dict
        The metrics of the run (:mod:`agvsmc.metrics`).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    x_d: np.ndarray
    y_d: np.ndarray
    theta_d: np.ndarray
    v_d: np.ndarray
    e_x: np.ndarray
    e_y: np.ndarray
    e_theta: np.ndarray
    e_v: np.ndarray
    s3: np.ndarray
    s4: np.ndarray
    u_left: np.ndarray
    u_right: np.ndarray
    config: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)

    def to_frame(self):
        """The time series as a :class:`pandas.DataFrame` (columns :data:`COLUMNS`)."""
        import pandas as pd

        return pd.DataFrame({name: getattr(self, name) for name in COLUMNS})

    def to_csv(self, path: str | os.PathLike | None = None) -> str | None:
        """Write (or, without ``path``, return) the time series as CSV with a header row.

        Numbers are written with full double precision (shortest round-trip form).
        """
        data = self.csv_bytes()
        if path is None:
            return data.decode("ascii")
        with open(path, "wb") as fh:
            fh.write(data)
        return None

    def csv_bytes(self) -> bytes:
        """The CSV of :meth:`to_csv` as bytes (what `agvsmc simulate` writes)."""
        import io

        import pyarrow as pa
        import pyarrow.csv as pacsv

        table = pa.table({name: getattr(self, name) for name in COLUMNS})
        buf = io.BytesIO()
        buf.write((",".join(COLUMNS) + "\n").encode("ascii"))
        pacsv.write_csv(table, buf, pacsv.WriteOptions(include_header=False,
                                                       quoting_style="none"))
        return buf.getvalue()

    def summary(self) -> dict:
        """``{"config": ..., "metrics": ...}`` (JSON-ready)."""
        return {"config": self.config, "metrics": self.metrics}

    def plot(self):
        """Path against the reference, errors and voltages; a matplotlib Figure."""
        from .plots import plot_tracking

        return plot_tracking(self)


def _x0(x0: Sequence[float]) -> tuple[float, float, float]:
    if len(x0) != 3:
        raise ParameterError(f"x0 must be X,Y,THETA (3 numbers), got {len(x0)}")
    return tuple(check_real(v, n) for v, n in zip(x0, ("x0.X", "x0.Y", "x0.theta")))


def simulate(reference, *, law: ReachingLaw | None = None,
             vehicle: VehicleParams | None = None, gains: Gains | None = None,
             rate_hz: float = 1000.0, duration: float = 20.0,
             x0: Sequence[float] = (0.0, 0.0, 0.0), feedforward: bool = True,
             plant: VehicleParams | None = None, controller: str = "discrete") -> SimulationResult:
    """Simulate the closed loop from rest at the pose ``x0``.

    Parameters
    ----------
    reference : Trajectory or Setpoint
    law : ReachingLaw, optional
        Default: the improved law with the paper's parameters.
    vehicle : VehicleParams, optional
        Nominal parameters the controller is designed with (and, unless ``plant`` is
        given, the plant simulated).
    gains : Gains, optional
    rate_hz : float
        Controller rate, 10 Hz to 100 kHz (default 1 kHz).
    duration : float
        Length of the run, s; ``duration * rate_hz`` is rounded to whole samples.
    x0 : (X, Y, theta)
        Initial pose, m, m, rad; the vehicle starts at rest.
    feedforward : bool
        Exact derivatives of ``v_d``, ``theta_d`` (default) or none.
    plant : VehicleParams, optional
        True parameters of the simulated vehicle, if they differ from ``vehicle``.
    controller : {"discrete", "continuous"}
        Controller design (default discrete; see :class:`agvsmc.controller.SMCController`).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ParameterError
        Invalid input, or a reference not finite at a sample time (the controller
        samples it nowhere else).
    DivergenceError
        If the state, or the controller's voltages, become non-finite during the run
        (message: time and state).
    NumericalError
        If the controller cannot be evaluated at the initial state (e.g. overflow).
    """
    law = ImprovedLaw() if law is None else law
    vehicle = VehicleParams() if vehicle is None else vehicle
    gains = Gains() if gains is None else gains
    plant_params = vehicle if plant is None else plant
    ctrl = SMCController(reference, law=law, vehicle=vehicle, gains=gains, rate_hz=rate_hz,
                         feedforward=feedforward, controller=controller)
    duration = check_real(duration, "duration")
    if duration <= 0:
        raise ParameterError(f"duration must be > 0, got {duration:g}")
    n = int(round(duration * ctrl.rate_hz))
    if n < 1:
        raise ParameterError(f"duration must cover at least one sample period "
                             f"({ctrl.dt:g} s), got {duration:g}")
    if n > MAX_SAMPLES:
        raise ParameterError(f"duration * rate_hz must be at most {MAX_SAMPLES:g} samples, "
                             f"got {n:g}")
    X0, Y0, th0 = _x0(x0)
    th0 = wrap_angle(th0)  # a heading of 1e17 rad would leave no digits for the motion
    dt = ctrl.dt
    t_grid = np.arange(n + 1) * dt
    if not isinstance(reference, Setpoint):
        reference.check_finite(t_grid)
    if plant is None and ctrl.design_plant is not None:
        dplant = ctrl.design_plant  # the same nominal model, already discretised
    else:
        dplant = DiscretePlant.from_params(plant_params, dt)

    state = (X0, Y0, th0, 0.0, 0.0, 0.0, 0.0)
    rows = array("d")  # 17 floats per sample, packed
    acc = [0.0] * N_ACC
    has_position = not isinstance(reference, Setpoint)
    step_detail = ctrl.step_detail
    for k in range(n + 1):
        t = k * dt
        try:
            d = step_detail(t, state)
        except NumericalError as exc:
            if k == 0:
                raise
            raise DivergenceError(f"simulation diverged at t = {t:.6g} s: {exc}") from None
        if k == 0:
            metrics_start(acc, 0.0, dt, 0.5 * n * dt, d[9], d[8], vehicle.u_max, has_position)
        metrics_step(acc, t, d[6], d[7], d[8], d[9], d[10], d[11], d[0], d[1])
        rows.extend((state[0], state[1], state[2], state[3], state[5], *d[2:], d[0], d[1]))
        if k < n:
            new = zoh_step(dplant, *state, d[0], d[1])
            if not math.isfinite(sum(new)):
                shown = ", ".join(f"{nm}={val:.6g}" for nm, val in zip(STATE_NAMES, state))
                raise DivergenceError(
                    f"simulation diverged at t = {t + dt:.6g} s: the state became non-finite "
                    f"(last finite state at t = {t:.6g} s: {shown}; voltages "
                    f"u_left={d[0]:.6g} V, u_right={d[1]:.6g} V)")
            state = new

    data = np.frombuffer(rows, dtype=float).reshape(n + 1, len(COLUMNS) - 1)
    cols = {name: data[:, j].copy() for j, name in enumerate(COLUMNS[1:])}
    del data, rows
    cols["t"] = t_grid
    cols["theta"] = wrap_angle(cols["theta"])
    cols["theta_d"] = wrap_angle(cols["theta_d"])
    traj_cfg: dict[str, Any]
    if isinstance(reference, Setpoint):
        traj_cfg = {"setpoint": {"v_d": reference.v_d, "theta_d": reference.theta_d}}
    else:
        traj_cfg = {"name": reference.name, "x": reference.x, "y": reference.y}
    config = {
        "reference": traj_cfg,
        "law": {"name": law.name, "params": law.as_dict()},
        "vehicle": vehicle.as_dict(),
        "plant": plant_params.as_dict(),
        "gains": gains.as_dict(),
        "controller": ctrl.mode,
        "rate_hz": ctrl.rate_hz,
        "duration": n * dt,
        "feedforward": ctrl.feedforward,
        "x0": [X0, Y0, th0],
    }
    metrics = metrics_dict(metrics_result(acc))
    return SimulationResult(**{name: cols[name] for name in COLUMNS}, config=config,
                            metrics=metrics)
