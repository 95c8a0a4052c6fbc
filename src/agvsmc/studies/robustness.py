"""Robustness: a Monte Carlo over uncertain vehicles with a load, for the plain and the
robust SMC designs (docs/robust.md)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..laws.improved import ImprovedLaw
from ..paths.trajectories import make_trajectory
from ..plant.vehicle import VehicleParams, model_coefficients
from ..control.robust import RobustTuning
from ..sim.config import Disturbance, Noise, Uncertainty
from ..sim.results import LOST_TRACKING
from ..sim.simulate import run_montecarlo
from ..validation import Interval
from .base import Option, StudyResult, register_experiment
from .verdicts import ROBUST_TARGETS, holds_uncertainty, robustness_verdict

__all__ = [
    "robustness",
    "DESIGNS",
    "STUDY_NOISE",
    "STUDY_LOADS",
    "UNCERTAINTY_SWEEP",
    "FILTER_SWEEPS",
]

#: The designs compared, by registered controller name.
DESIGNS = (
    "discrete-nominal",
    "discrete",
    "continuous",
    "continuous-switching",
    "continuous-boundary",
    "continuous-eso",
)
#: Noise of the noise study: 0.05 V on each voltage and, on the measured state, 1 mm,
#: 1 mrad, 1 mm/s, 0.01 m/s^2, 1 mrad/s, 0.01 rad/s^2 (a good encoder-based estimate).
STUDY_NOISE = Noise(
    voltage=0.05,
    position=1e-3,
    heading=1e-3,
    speed=1e-3,
    acceleration=1e-2,
    yaw_rate=1e-3,
    yaw_acceleration=1e-2,
)
#: Time-varying loads of the robust discrete design's study, N m per wheel: a 0.1 N m sine
#: at 0.5 Hz and white noise of 0.1 N m standard deviation per sample.
STUDY_LOADS = {"sine": ("sine", 0.1, 0.5), "random": ("random", 0.1, 0.0)}
#: Parameter errors (uniform half-width) tried on the robust discrete design.
UNCERTAINTY_SWEEP = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
#: Filter settings of the noise study: the robust discrete design's estimate low-pass and
#: the observer's bandwidth, rad/s (0: the default, none / half the Nyquist frequency).
FILTER_SWEEPS = {
    "discrete": ("estimate_bandwidth", (0.0, 2000.0, 1000.0, 500.0, 200.0)),
    "continuous-eso": ("observer_bandwidth", (0.0, 1000.0, 500.0, 200.0)),
}


def _stats(res) -> dict:
    """Failures and quantiles of one Monte Carlo."""
    m = res.metrics
    ok = ~res.diverged

    def q(values, *quantiles):
        v = np.asarray(values)[ok]
        v = v[np.isfinite(v)]
        return {
            f"q{int(100 * p):02d}": (float(np.quantile(v, p)) if v.size else None)
            for p in quantiles
        } | {"max": float(np.max(v)) if v.size else None}

    chat = 0.5 * (m["chattering_left"] + m["chattering_right"])
    return {
        "failures": int(np.count_nonzero(res.failed)),
        "diverged": int(np.count_nonzero(res.diverged)),
        "late_error": q(m["position_error_late_max"], 0.5, 0.95),
        "chattering": q(chat, 0.5, 0.95),
        "peak_voltage": q(m["peak_voltage"], 0.5, 0.95),
        "saturation_after_1s": q(m["saturation_time_after_1s"], 0.5, 0.95),
        "reaching_time_s3": q(m["reaching_time_s3"], 0.5),
    }


@register_experiment(
    "robustness",
    "Robustness: uncertain vehicles with a load, plain and robust designs",
    runs=Option(
        1000,
        Interval(10, 1e6, low_open=False, high_open=False),
        "vehicles per configuration (the sweeps use a fifth, the noise study a tenth)",
        integer=True,
    ),
    uncertainty=Option(
        0.2,
        Interval(0.0, 0.9, low_open=False, high_open=False),
        "relative parameter error (uniform half-width)",
    ),
    load=Option(
        0.1,
        Interval(0.0, 10.0, low_open=False, high_open=False),
        "constant load torque per wheel, N m",
    ),
    seed=Option(0, Interval(0, 2**31, low_open=False), "random seed", integer=True),
)
def robustness(
    *, runs: int = 1000, uncertainty: float = 0.2, load: float = 0.1, seed: int = 0
) -> StudyResult:
    """The sine (Eq 54), 20 s, improved law, from rest at the origin, on vehicles with
    uniform parameter errors and a constant load torque, for every design.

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
        ``designs``: per design at 1 kHz the failures (lost the path or diverged),
        divergences and the median, 95th percentile and maximum of the late error,
        chattering index, peak voltage, time at the voltage limit after the first second;
        ``nominal``: the nominal vehicle's late error and chattering per design;
        ``rate_100``: the discrete designs at 100 Hz; ``loads``: the robust discrete
        design under time-varying loads; ``uncertainty_sweep``: under larger parameter
        errors, and the largest it holds; ``noise``: late error and chattering against the
        filter settings with voltage and measurement noise; ``causes_apart``: the plain
        design's loss of the path, load and parameter errors apart; ``verdict``:
        :func:`~.verdicts.robustness_verdict`. Data: the late errors
        of every design for the figure.
    """
    ref = make_trajectory("sine")
    base: dict[str, Any] = dict(seed=seed, law=ImprovedLaw(), duration=20.0)
    unc = Uncertainty(uncertainty)
    const = Disturbance("constant", load)
    sweep_runs, noise_runs = max(10, runs // 5), max(10, runs // 10)
    metrics: dict[str, Any] = {
        "reference": "sine",
        "rate_hz": 1000.0,
        "duration": 20.0,
        "runs": int(runs),
        "uncertainty": uncertainty,
        "load_torque": load,
        "seed": int(seed),
        "lost_tracking": LOST_TRACKING,
        "designs": {},
        "nominal": {},
    }
    late_by: dict[str, Any] = {}
    for name in DESIGNS:
        res = run_montecarlo(
            ref, runs=runs, uncertainty=unc, disturbance=const, controller=name, **base
        )
        metrics["designs"][name] = _stats(res)
        late_by[name] = res.metrics["position_error_late_max"][~res.diverged]
        nom = run_montecarlo(ref, runs=1, controller=name, **base).metrics
        metrics["nominal"][name] = {
            "late_error": float(nom["position_error_late_max"][0]),
            "chattering": float(0.5 * (nom["chattering_left"][0] + nom["chattering_right"][0])),
            "peak_voltage": float(nom["peak_voltage"][0]),
        }
    metrics["rate_100"] = {}
    for name in ("discrete-nominal", "discrete"):
        res = run_montecarlo(
            ref,
            runs=runs,
            uncertainty=unc,
            disturbance=const,
            controller=name,
            rate_hz=100.0,
            **base,
        )
        nom = run_montecarlo(ref, runs=1, controller=name, rate_hz=100.0, **base).metrics
        metrics["rate_100"][name] = _stats(res) | {
            "nominal_late_error": float(nom["position_error_late_max"][0])
        }
    metrics["loads"] = {}
    for label, (kind, amp, freq) in STUDY_LOADS.items():
        res = run_montecarlo(
            ref,
            runs=runs,
            uncertainty=unc,
            disturbance=Disturbance(kind, amp, freq),
            controller="discrete",
            **base,
        )
        metrics["loads"][label] = _stats(res) | {"kind": kind, "amplitude": amp, "frequency": freq}
    sweep: dict[str, Any] = {}
    held = None
    for rel in UNCERTAINTY_SWEEP:
        stats = _stats(
            run_montecarlo(
                ref,
                runs=sweep_runs,
                uncertainty=Uncertainty(rel),
                disturbance=const,
                controller="discrete",
                **base,
            )
        )
        sweep[f"{rel:g}"] = stats
        if holds_uncertainty(stats) and (held is None or rel > held):
            held = rel
    metrics["uncertainty_sweep"] = {
        "runs": sweep_runs,
        "results": sweep,
        "largest_held": held,
        "criterion": {"median": ROBUST_TARGETS["median"], "max": ROBUST_TARGETS["max"]},
    }
    noise: dict[str, Any] = {"runs": noise_runs, "levels": STUDY_NOISE.as_dict(), "settings": {}}
    for name, (key, values) in FILTER_SWEEPS.items():
        rows = []
        for value in values:
            tune = RobustTuning(**{key: value})
            row: dict[str, Any] = {key: value}
            for case, (u, d) in (
                ("nominal", (Uncertainty(), Disturbance())),
                ("uncertain", (unc, const)),
            ):
                res = run_montecarlo(
                    ref,
                    runs=noise_runs,
                    uncertainty=u,
                    disturbance=d,
                    noise=STUDY_NOISE,
                    controller=name,
                    robust=tune,
                    **base,
                )
                st = _stats(res)
                row[case] = {
                    "late_error": st["late_error"]["q50"],
                    "chattering": st["chattering"]["q50"],
                    "failures": st["failures"],
                }
            rows.append(row)
        noise["settings"][name] = {"parameter": key, "rows": rows}
    noisy_plain = _stats(
        run_montecarlo(
            ref, runs=noise_runs, noise=STUDY_NOISE, controller="discrete-nominal", **base
        )
    )
    noise["discrete-nominal"] = {
        "late_error": noisy_plain["late_error"]["q50"],
        "chattering": noisy_plain["chattering"]["q50"],
    }
    metrics["noise"] = noise
    # why the plain design loses the path: the two causes apart, and the load's size
    apart = {}
    for label, u, d in (
        ("load only", Uncertainty(0.0), const),
        ("uncertainty only", unc, Disturbance()),
    ):
        st = _stats(
            run_montecarlo(
                ref,
                runs=sweep_runs,
                uncertainty=u,
                disturbance=d,
                controller="discrete-nominal",
                **base,
            )
        )
        apart[label] = st["late_error"]["q50"]
    metrics["causes_apart_late_error_median"] = apart
    # a constant load T on both wheels adds 2 k_R T / (k_T S_v) to d2v/dt2 (Eq 31): on the
    # surface the plain design's reaching law must supply it, which it does only at |s3|
    from scipy.optimize import brentq

    p = VehicleParams()
    g_v = model_coefficients(*p.physical)[2]  # Eq 31's gain of u'_1, 1/(k_T S_v)
    push = 2.0 * p.k_R * load * g_v
    s_eq = brentq(lambda x: abs(ImprovedLaw().rate(x)) - push, 0.0, 1e6) if push > 0 else 0.0
    metrics["load_equivalent_jerk"] = push
    metrics["s3_to_balance_load"] = s_eq
    metrics["verdict"] = robustness_verdict(metrics)
    return StudyResult("robustness", metrics, {"late_by": late_by})
