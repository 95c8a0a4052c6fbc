"""Robustness: a Monte Carlo over uncertain vehicles with a load, for each law and design."""

from __future__ import annotations

from typing import Any

from ..laws.improved import ImprovedLaw
from ..paths.trajectories import make_trajectory
from ..plant.vehicle import VehicleParams
from ..sim.config import Disturbance, Uncertainty
from ..sim.metrics import METRIC_NAMES
from ..sim.simulate import run_montecarlo
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .paper import paper_laws

__all__ = ["robustness", "ROBUSTNESS_METRICS"]

#: The metrics the robustness table reports (median and 95th percentile).
ROBUSTNESS_METRICS = ("position_error_late_max", "reaching_time_s3", "reaching_time_s4",
                      "chattering_left", "peak_voltage")


@register_experiment(
    "robustness", "Robustness: 1,000 uncertain vehicles under each law and design",
    runs=Option(1000, Interval(10, 1e6, low_open=False, high_open=False),
                "vehicles per configuration", integer=True),
    uncertainty=Option(0.2, Interval(0.0, 0.9, low_open=False, high_open=False),
                       "relative parameter error (uniform half-width)"),
    load=Option(0.1, Interval(0.0, 10.0, low_open=False, high_open=False),
                "constant load torque per wheel, N m"),
    seed=Option(0, Interval(0, 2 ** 31, low_open=False), "random seed", integer=True))
def robustness(*, runs: int = 1000, uncertainty: float = 0.2, load: float = 0.1,
               seed: int = 0) -> StudyResult:
    """The sine (Eq 54) at 1 kHz, 20 s, for the three laws and both designs, on vehicles
    with uniform parameter errors and a constant load torque.

    Parameters
    ----------
    runs : int
        Vehicles per configuration.
    uncertainty : float
        Half-width of the uniform relative error of every physical parameter.
    load : float
        Constant load torque on each wheel, N m.
    seed : int
        Seed of the draws.

    Returns
    -------
    StudyResult
        Per design and law: failures and the median and 95th percentile of late error,
        reaching times of s3 and s4, chattering, peak voltage; the nominal reference
        point; the two causes apart; the jerk the load adds and the ``|s3|`` that balances
        it. Data: the late errors of every configuration.
    """
    ref = make_trajectory("sine")
    metrics: dict[str, Any] = {"reference": "sine", "rate_hz": 1000.0, "duration": 20.0,
                               "runs": int(runs), "uncertainty": uncertainty,
                               "load_torque": load, "seed": int(seed), "results": {}}
    late_by: dict[str, Any] = {}
    late = METRIC_NAMES.index("position_error_late_max")
    for mode in ("discrete", "continuous"):
        metrics["results"][mode] = {}
        for law in paper_laws():
            res = run_montecarlo(ref, runs=runs, seed=seed, law=law,
                                 uncertainty=Uncertainty(uncertainty),
                                 disturbance=Disturbance("constant", load),
                                 controller=mode, duration=20.0)
            summ = res.summary()
            metrics["results"][mode][law.name] = {
                "failures": summ["failures"],
                **{k: {q: summ["metrics"][k].get(q) for q in ("q50", "q95", "count")}
                   for k in ROBUSTNESS_METRICS}}
            late_by[f"{mode}, {law.name}"] = res.metric_table[~res.diverged, late]
    # the nominal vehicle without uncertainty or load: the reference point
    nominal, nominal_reach = {}, {}
    for mode in ("discrete", "continuous"):
        m = run_montecarlo(ref, runs=1, controller=mode, duration=20.0).summary()
        nominal[mode] = m["metrics"]["position_error_late_max"]["q50"]
        nominal_reach[mode] = m["metrics"]["reaching_time_s3"].get("q50")
    metrics["nominal_late_error"] = nominal
    metrics["nominal_reaching_time_s3"] = nominal_reach
    # the two causes apart (improved law, discrete design)
    apart = {}
    for label, unc, dist in (("load only", Uncertainty(0.0), Disturbance("constant", load)),
                             ("uncertainty only", Uncertainty(uncertainty), Disturbance())):
        summ = run_montecarlo(ref, runs=runs, seed=seed, law=ImprovedLaw(), uncertainty=unc,
                              disturbance=dist, duration=20.0).summary()
        apart[label] = summ["metrics"]["position_error_late_max"].get("q50")
    metrics["causes_apart_late_error_median"] = apart
    # a constant load T on both wheels adds 2 k_R T / (k_T S_v) to d2v/dt2 (Eq 31): on the
    # surface the reaching law must supply it, which it does only at a large |s3|
    from scipy.optimize import brentq

    p = VehicleParams()
    push = 2.0 * p.k_R * load / (p.k_T * p.S_v)
    s_eq = (brentq(lambda x: abs(ImprovedLaw().rate(x)) - push, 0.0, 1e6) if push > 0 else 0.0)
    metrics["load_equivalent_jerk"] = push
    metrics["s3_to_balance_load"] = s_eq
    return StudyResult("robustness", metrics, {"late_by": late_by})
