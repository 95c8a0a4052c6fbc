"""Monte Carlo robustness studies: N uncertain vehicles under one nominal controller design.

:func:`run_montecarlo` draws each vehicle's true parameters, initial pose and seed from
one :class:`numpy.random.Generator` (so a seed gives bit-identical results whatever the
number of threads or the chunk size), runs the compiled batch kernel
(:func:`agvsmc.batch.run_kernel`) chunk by chunk (bounded memory, progress callbacks) and
returns a :class:`MonteCarloResult`: one row per vehicle (its parameters and the metrics
of :mod:`agvsmc.metrics`), quantiles, decimated series of a few vehicles.

Memory: about 0.4 kB per vehicle for the results (9 parameters, 3 pose values, 18 metrics,
7 final state values, seed, flag and the draws) plus, per recorded vehicle, 96 bytes per
recorded sample; the command's table and Parquet buffer about double that.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from .batch import (DIST_CONSTANT, DIST_NONE, DIST_RANDOM, DIST_SINE, SERIES, kernel,
                    kernel_inputs)
from .controller import Gains, SMCController, Setpoint
from .errors import ParameterError
from .metrics import METRIC_NAMES
from .reaching import ImprovedLaw
from .validation import check_real
from .vehicle import PHYSICAL, VehicleParams

__all__ = ["Uncertainty", "Disturbance", "Noise", "MonteCarloResult", "run_montecarlo",
           "parse_disturbance", "parse_noise", "MAX_RUNS"]

MAX_RUNS = 1_000_000
_DIST_KINDS = {"none": DIST_NONE, "constant": DIST_CONSTANT, "sine": DIST_SINE,
               "random": DIST_RANDOM}
_NOISE_FIELDS = ("position", "heading", "speed", "acceleration", "yaw_rate",
                 "yaw_acceleration")


@dataclass(frozen=True)
class Uncertainty:
    """Relative errors of the true vehicle parameters against the nominal ones.

    Attributes
    ----------
    rel : float or mapping
        Half-width (uniform) or standard deviation (normal) of the relative error, for
        every physical parameter (``r, l, J, M, m, J_z, k_T, k_R, k_e``) or per name.
    distribution : {"uniform", "normal"}
        Normal draws are truncated to +-3 standard deviations.
    """

    rel: float | Mapping[str, float] = 0.0
    distribution: str = "uniform"

    def __post_init__(self):
        if self.distribution not in ("uniform", "normal"):
            raise ParameterError(f"uncertainty: distribution must be uniform or normal, "
                                 f"got {self.distribution!r}")
        for name, value in self.relative().items():
            if value >= (1.0 if self.distribution == "uniform" else 1.0 / 3.0):
                raise ParameterError(f"uncertainty: {name} error {value:g} would allow a "
                                     f"non-positive parameter")

    def relative(self) -> dict[str, float]:
        """``{parameter: relative error}`` for the nine physical parameters."""
        if isinstance(self.rel, Mapping):
            unknown = set(self.rel) - set(PHYSICAL)
            if unknown:
                raise ParameterError(f"uncertainty: unknown parameter {sorted(unknown)[0]!r}; "
                                     f"choose from {', '.join(PHYSICAL)}")
            return {p: check_real(self.rel.get(p, 0.0), p, owner="uncertainty")
                    for p in PHYSICAL}
        value = check_real(self.rel, "rel", owner="uncertainty")
        if value < 0:
            raise ParameterError(f"uncertainty: rel must be >= 0, got {value:g}")
        return {p: value for p in PHYSICAL}


@dataclass(frozen=True)
class Disturbance:
    """Load torque on each driven wheel (N m), held over each sample.

    ``kind``: ``none``; ``constant`` (``amplitude``); ``sine``
    (``amplitude sin(2 pi frequency t)``, Hz); ``random`` (white, standard deviation
    ``amplitude``, independent per wheel and sample).
    """

    kind: str = "none"
    amplitude: float = 0.0
    frequency: float = 0.0

    def __post_init__(self):
        if self.kind not in _DIST_KINDS:
            raise ParameterError(f"disturbance: kind must be one of {', '.join(_DIST_KINDS)}, "
                                 f"got {self.kind!r}")
        a = check_real(self.amplitude, "amplitude", owner="disturbance")
        if self.kind == "random" and a < 0:
            raise ParameterError(f"disturbance: the random amplitude is a standard deviation "
                                 f"and must be >= 0, got {a:g}")
        f = check_real(self.frequency, "frequency", owner="disturbance")
        if f < 0:
            raise ParameterError(f"disturbance: frequency must be >= 0, got {f:g}")


@dataclass(frozen=True)
class Noise:
    """Standard deviations of additive noise: ``voltage`` (V, each wheel) and the
    measured state fed to the controller (m, rad, m/s, m/s^2, rad/s, rad/s^2; the
    ``position`` value applies to X and Y)."""

    voltage: float = 0.0
    position: float = 0.0
    heading: float = 0.0
    speed: float = 0.0
    acceleration: float = 0.0
    yaw_rate: float = 0.0
    yaw_acceleration: float = 0.0

    def __post_init__(self):
        for name in ("voltage",) + _NOISE_FIELDS:
            value = check_real(getattr(self, name), name, owner="noise")
            if value < 0:
                raise ParameterError(f"noise: {name} must be >= 0, got {value:g}")

    def state_std(self) -> np.ndarray:
        """Per-entry std of the measured state ``(X, Y, theta, v, dv, omega, domega)``."""
        return np.array([self.position, self.position, self.heading, self.speed,
                         self.acceleration, self.yaw_rate, self.yaw_acceleration], dtype=float)


def parse_disturbance(text: str) -> Disturbance:
    """``none``, ``constant:A``, ``sine:A,F`` or ``random:A`` (A in N m, F in Hz)."""
    kind, _, rest = text.strip().partition(":")
    values = [v for v in rest.split(",") if v.strip()] if rest else []
    need = {"none": 0, "constant": 1, "sine": 2, "random": 1}
    if kind not in need or len(values) != need[kind]:
        raise ParameterError(f"disturbance: expected none, constant:A, sine:A,F or random:A, "
                             f"got {text!r}")
    try:
        nums = [float(v) for v in values]
    except ValueError:
        raise ParameterError(f"disturbance: expected numbers in {text!r}") from None
    return Disturbance(kind, *(nums + [0.0, 0.0])[:2])


def parse_noise(text: str) -> Noise:
    """``NAME=STD,...`` with names voltage, position, heading, speed, acceleration,
    yaw_rate, yaw_acceleration."""
    values: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in ("voltage",) + _NOISE_FIELDS:
            raise ParameterError(f"noise: expected NAME=STD with NAME one of voltage, "
                                 f"{', '.join(_NOISE_FIELDS)}; got {part.strip()!r}")
        try:
            values[name] = float(value)
        except ValueError:
            raise ParameterError(f"noise: {name}: expected a number, got {value.strip()!r}") from None
    return Noise(**values)


@dataclass(frozen=True)
class MonteCarloResult:
    """Results of :func:`run_montecarlo`.

    Attributes
    ----------
    params : ndarray, shape (N, 9)
        True physical parameters of each vehicle (:data:`agvsmc.vehicle.PHYSICAL`).
    x0 : ndarray, shape (N, 3)
        Initial poses.
    metrics : ndarray, shape (N, 18)
        :data:`agvsmc.metrics.METRIC_NAMES` per vehicle (NaN where undefined or failed).
    failed : ndarray of bool, shape (N,)
        The run diverged (non-finite state or voltages).
    series : ndarray, shape (n_record, n_samples, 12)
        :data:`agvsmc.batch.SERIES` of the first vehicles, decimated.
    config : dict
    """

    params: np.ndarray
    x0: np.ndarray
    metrics: np.ndarray
    failed: np.ndarray
    final: np.ndarray
    series: np.ndarray
    config: dict = field(default_factory=dict)

    def to_frame(self):
        """One row per vehicle: ``vehicle``, parameters, initial pose, ``failed``, metrics."""
        import pandas as pd

        cols: dict[str, Any] = {"vehicle": np.arange(len(self.failed))}
        for j, name in enumerate(PHYSICAL):
            cols[name] = self.params[:, j]
        for j, name in enumerate(("x0", "y0", "theta0")):
            cols[name] = self.x0[:, j]
        cols["failed"] = self.failed
        for j, name in enumerate(METRIC_NAMES):
            cols[name] = self.metrics[:, j]
        return pd.DataFrame(cols)

    def summary(self) -> dict:
        """Configuration, failure count and quantiles (5, 25, 50, 75, 95 %) of each metric."""
        q = (0.05, 0.25, 0.5, 0.75, 0.95)
        stats = {}
        ok = ~self.failed
        for j, name in enumerate(METRIC_NAMES):
            col = self.metrics[ok, j]
            col = col[np.isfinite(col)]
            stats[name] = ({"count": int(col.size), "mean": float(np.mean(col)),
                            **{f"q{int(100 * p):02d}": float(np.quantile(col, p)) for p in q}}
                           if col.size else {"count": 0})
        return {"config": self.config, "runs": int(len(self.failed)),
                "failures": int(np.count_nonzero(self.failed)), "metrics": stats}

    def plot(self):
        """Distributions of the late error and of the chattering index; a Figure."""
        from .plots import plot_montecarlo

        return plot_montecarlo(self)


def run_montecarlo(reference, *, runs: int, seed: int = 0,
                   uncertainty: Uncertainty | None = None,
                   disturbance: Disturbance | None = None, noise: Noise | None = None,
                   law=None, vehicle: VehicleParams | None = None, gains: Gains | None = None,
                   rate_hz: float = 1000.0, duration: float = 20.0,
                   controller: str = "discrete", feedforward: bool = True,
                   x0=(0.0, 0.0, 0.0), x0_spread=(0.0, 0.0), record: int = 0,
                   decimate: int = 10, chunk: int = 4096,
                   progress: Callable[[int, int], None] | None = None,
                   compiled: bool = True) -> MonteCarloResult:
    """Simulate ``runs`` vehicles whose true parameters differ from the nominal design.

    Parameters
    ----------
    reference : Trajectory
    runs : int
        Number of vehicles, 1 to 1,000,000.
    seed : int
        Seed of every random draw (parameters, poses, disturbances, noise).
    uncertainty, disturbance, noise
        See :class:`Uncertainty`, :class:`Disturbance`, :class:`Noise` (default: none).
    law, vehicle, gains, rate_hz, duration, controller, feedforward
        The nominal design, as for :func:`agvsmc.simulator.simulate`.
    x0 : (X, Y, theta)
        Mean initial pose; ``x0_spread = (position std m, heading std rad)``.
    record, decimate : int
        Keep every ``decimate``-th sample of the series of the first ``record`` vehicles.
    chunk : int
        Vehicles per kernel call (bounds memory; results do not depend on it).
    progress : callable, optional
        Called as ``progress(done, total)`` after each chunk.
    compiled : bool
        Run the numba kernel (default) or the same kernel as Python (slow; for checks).
    """
    if isinstance(reference, Setpoint):
        raise ParameterError("montecarlo: needs a trajectory reference")
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or not 1 <= runs <= MAX_RUNS:
        raise ParameterError(f"runs must be an integer in [1, {MAX_RUNS}], got {runs!r}")
    runs = int(runs)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 63:
        raise ParameterError(f"seed must be an integer in [0, 2**63), got {seed!r}")
    uncertainty = uncertainty or Uncertainty()
    disturbance = disturbance or Disturbance()
    noise = noise or Noise()
    law = ImprovedLaw() if law is None else law
    vehicle = VehicleParams() if vehicle is None else vehicle
    gains = Gains() if gains is None else gains
    ctrl = SMCController(reference, law=law, vehicle=vehicle, gains=gains, rate_hz=rate_hz,
                         feedforward=feedforward, controller=controller)
    duration = check_real(duration, "duration")
    if duration <= 0 or int(round(duration * ctrl.rate_hz)) < 1:
        raise ParameterError(f"duration must cover at least one sample, got {duration:g}")
    x0 = tuple(check_real(v, n) for v, n in zip(x0, ("x0.X", "x0.Y", "x0.theta")))
    spread = tuple(check_real(v, n) for v, n in zip(x0_spread, ("x0_spread.position",
                                                                 "x0_spread.heading")))
    if min(spread) < 0:
        raise ParameterError(f"x0_spread must be >= 0, got {spread}")
    record = max(0, min(int(record), runs))
    decimate = max(1, int(decimate))
    chunk = max(1, int(chunk))
    reference.check_finite(np.arange(int(round(duration * ctrl.rate_hz)) + 1) * ctrl.dt)

    rng = np.random.default_rng(seed)
    rel = uncertainty.relative()
    widths = np.array([rel[p] for p in PHYSICAL])
    if uncertainty.distribution == "uniform":
        factors = 1.0 + widths * rng.uniform(-1.0, 1.0, size=(runs, len(PHYSICAL)))
    else:
        factors = 1.0 + widths * np.clip(rng.standard_normal((runs, len(PHYSICAL))), -3.0, 3.0)
    params = np.asarray(vehicle.physical) * factors
    poses = np.empty((runs, 3))
    poses[:, 0] = x0[0] + spread[0] * rng.standard_normal(runs)
    poses[:, 1] = x0[1] + spread[0] * rng.standard_normal(runs)
    poses[:, 2] = x0[2] + spread[1] * rng.standard_normal(runs)
    seeds = rng.integers(0, 2 ** 31 - 1, size=runs, dtype=np.int64)

    n, ref, design = kernel_inputs(ctrl, reference, duration)
    run = kernel(compiled)
    n_samples = n // decimate + 1
    metrics = np.empty((runs, len(METRIC_NAMES)))
    final = np.empty((runs, 7))
    failed = np.empty(runs, dtype=np.int64)
    series = np.zeros((record, n_samples, len(SERIES)))
    dist = (_DIST_KINDS[disturbance.kind], float(disturbance.amplitude),
            float(disturbance.frequency), float(noise.voltage), noise.state_std())
    for lo in range(0, runs, chunk):
        hi = min(runs, lo + chunk)
        rec = max(0, min(record, hi) - lo)
        part = np.zeros((rec, n_samples, len(SERIES)))
        run(ref, np.ascontiguousarray(poses[lo:hi]), np.ascontiguousarray(params[lo:hi]),
            seeds[lo:hi].copy(), n, ctrl._T, *design, *dist, rec, decimate, part,
            metrics[lo:hi], final[lo:hi], failed[lo:hi])
        if rec:
            series[lo:lo + rec] = part
        if progress is not None:
            progress(hi, runs)
    config = {
        "reference": {"name": reference.name, "x": reference.x, "y": reference.y},
        "law": {"name": law.name, "params": law.as_dict()},
        "vehicle": vehicle.as_dict(), "gains": gains.as_dict(), "controller": ctrl.mode,
        "rate_hz": ctrl.rate_hz, "duration": n * ctrl.dt, "feedforward": ctrl.feedforward,
        "runs": runs, "seed": int(seed),
        "uncertainty": {"distribution": uncertainty.distribution, "rel": rel},
        "disturbance": {"kind": disturbance.kind, "amplitude": disturbance.amplitude,
                        "frequency": disturbance.frequency},
        "noise": {"voltage": noise.voltage, **{f: getattr(noise, f) for f in _NOISE_FIELDS}},
        "x0": list(x0), "x0_spread": list(spread),
    }
    return MonteCarloResult(params=params, x0=poses, metrics=metrics, failed=failed.astype(bool),
                            final=final, series=series, config=config)
