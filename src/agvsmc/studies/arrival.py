"""Arrival: start, arrive, park and hold on a route, by controller (docs/controller.md,
"Parking"; docs/paths.md)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..paths.waypoints import make_route
from ..plant.effects import Friction, PlantEffects
from ..sim.config import Disturbance, Uncertainty
from ..sim.simulate import run_montecarlo
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .verdicts import arrival_verdict

__all__ = ["arrival", "ARRIVAL_CONTROLLERS", "ARRIVAL_ROUTE", "arrival_stats"]

#: The controllers compared at the goal: the default SMC and the baselines.
ARRIVAL_CONTROLLERS = ("discrete", "kanayama", "pure-pursuit", "lqr")
#: The route: a corner, a 5 s stop with a turn on the spot, and 3 m backwards into a dock.
ARRIVAL_ROUTE = "dock"
#: The series of the nominal vehicle are kept every this many samples (the figure).
_DECIMATE = 10

_DEG = 180.0 / math.pi


def arrival_stats(res) -> dict:
    """The route metrics of a run or a Monte Carlo: for each, the median, 95th percentile
    and maximum over the vehicles that did not diverge (headings in degrees).

    Parameters
    ----------
    res : SimulationResult

    Returns
    -------
    dict
    """
    m = res.metrics
    ok = ~res.diverged

    def q(name, scale=1.0):
        v = np.asarray(m[name], dtype=float)[ok] * scale
        v = v[np.isfinite(v)]
        if not v.size:
            return {"q50": None, "q95": None, "max": None}
        return {
            "q50": float(np.quantile(v, 0.5)),
            "q95": float(np.quantile(v, 0.95)),
            "max": float(np.max(v)),
        }

    return {
        "runs": res.runs,
        "failures": int(np.count_nonzero(res.failed)),
        "diverged": int(np.count_nonzero(res.diverged)),
        "moving_error": q("moving_error_max"),
        "final_error": q("position_error_final"),
        "final_heading_deg": q("final_heading_error", _DEG),
        "settling_time": q("arrival_settling_time"),
        "parked_position": q("parked_position_max"),
        "parked_heading_deg": q("parked_heading_max", _DEG),
        "parked_peak_voltage": q("parked_peak_voltage"),
        "parked_saturation_time": q("parked_saturation_time"),
        "parked_speed": q("parked_speed_max"),
        "unsettled": int(
            np.count_nonzero(ok & ~np.isfinite(np.asarray(m["arrival_settling_time"], dtype=float)))
        ),
    }


@register_experiment(
    "arrival",
    "Arrival: start, stop, turn on the spot, reverse into a dock and hold, by controller",
    runs=Option(
        200,
        Interval(10, 1e6, low_open=False, high_open=False),
        "uncertain vehicles per controller",
        integer=True,
    ),
    hold=Option(
        60.0,
        Interval(1.0, 1e5, low_open=False, high_open=False),
        "time held at the goal after the route ends, s",
    ),
    rate=Option(
        1000.0, Interval(10.0, 1e5, low_open=False, high_open=False), "controller rate, Hz"
    ),
    seed=Option(0, Interval(0, 2**31, low_open=False), "random seed", integer=True),
    friction=Option(
        0.0,
        Interval(0.0, 10.0, low_open=False, high_open=False),
        "Coulomb friction per wheel, N m, with stiction (breakaway 1.25 times it; 0: none)",
    ),
)
def arrival(
    *,
    runs: int = 200,
    hold: float = 60.0,
    rate: float = 1000.0,
    seed: int = 0,
    friction: float = 0.0,
) -> StudyResult:
    """The ``dock`` route (a corner, a 5 s stop with a turn on the spot, 3 m backwards into a
    dock), held ``hold`` s at the goal: the nominal vehicle, and ``runs`` vehicles with
    +-20 % on every parameter and a 0.1 N m load, for each controller.

    Parameters
    ----------
    runs : int
        Uncertain vehicles per controller.
    hold : float
        Time at the goal after the route ends, s.
    rate : float
        Controller rate, Hz.
    seed : int
        Seed of the draws.
    friction : float
        Coulomb friction per wheel with stiction (breakaway 1.25 times it), N m: where a
        parked vehicle sits (docs/plant.md).

    Returns
    -------
    StudyResult
        ``controllers``: per controller ``nominal`` and ``uncertain``
        (:func:`arrival_stats`); ``verdict``: :func:`~.verdicts.arrival_verdict`. Data: the nominal vehicle's series per controller.
    """
    ref = make_route(ARRIVAL_ROUTE)
    duration = ref.end_time + hold
    ((arrive, depart, *_),) = ref.stops
    metrics: dict[str, Any] = {
        "route": ARRIVAL_ROUTE,
        "end_time": ref.end_time,
        "stop": [arrive, depart],
        "end_pose": list(ref.end_pose),
        "hold": hold,
        "rate_hz": rate,
        "runs": int(runs),
        "uncertainty": 0.2,
        "load_torque": 0.1,
        "seed": int(seed),
        "friction": float(friction),
        "controllers": {},
    }
    effects = PlantEffects(friction=Friction(coulomb=friction, static=1.25 * friction))
    series = {}
    for name in ARRIVAL_CONTROLLERS:
        nominal = run_montecarlo(
            ref,
            runs=1,
            controller=name,
            rate_hz=rate,
            duration=duration,
            record=1,
            decimate=_DECIMATE,
            effects=effects,
        )
        uncertain = run_montecarlo(
            ref,
            runs=runs,
            controller=name,
            rate_hz=rate,
            duration=duration,
            seed=seed,
            uncertainty=Uncertainty(0.2),
            disturbance=Disturbance("constant", 0.1),
            effects=effects,
        )
        metrics["controllers"][name] = {
            "nominal": arrival_stats(nominal),
            "uncertain": arrival_stats(uncertain),
        }
        series[name] = nominal
    metrics["verdict"] = arrival_verdict(metrics)
    return StudyResult("arrival", metrics, {"series": series, "route": ref})
