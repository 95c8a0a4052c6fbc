"""The verdicts on the claims: one function per experiment, from its metrics to data.

Each experiment stores what its function returns as ``metrics["verdict"]`` (so it is in
``metrics.json`` too); the report's sections (:mod:`agvsmc.report.sections`) only put it
into words. The comparisons, thresholds and targets that decide a verdict are here, and
nowhere else. (The comparison's verdict is :meth:`agvsmc.studies.compare.Comparison.verdict`,
a tuning's :meth:`agvsmc.studies.tune.TuningResult.verdict`.)

Every function takes the experiment's JSON-ready metrics (a plain mapping, so that a rule
can be checked on a hand-made one) and returns JSON-ready data: booleans, outcome words,
the numbers they were decided on and the thresholds used.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from ..laws.double_power import DoublePowerLaw
from ..plant.vehicle import VehicleParams
from ..sensing.sensors import Sensors
from ..sim.results import LOST_TRACKING

__all__ = [
    "SLIGHT",
    "SIGNIFICANT",
    "TRACKED",
    "DIGITAL_TARGETS",
    "PLATEAU",
    "ROBUST_TARGETS",
    "NOMINAL_ACCURACY",
    "CHATTERING_COST",
    "LOST_SHARE",
    "SENSING_TARGETS",
    "ARRIVAL_TARGETS",
    "TIE",
    "SATURATION_TIE",
    "tied",
    "RANKING",
    "rank_controllers",
    "ranked_above",
    "gain",
    "faster",
    "holds_uncertainty",
    "fig4_verdict",
    "fig5_verdict",
    "fig6_verdict",
    "sampling_verdict",
    "robustness_verdict",
    "sensing_verdict",
    "arrival_verdict",
    "MARGIN_TARGETS",
    "margins_verdict",
]

#: Two errors, energies or chattering rates within this fraction of the larger are a tie
#: (a comparison's ranking, :func:`rank_controllers`).
TIE = 0.10
#: Two times at the voltage limit within this many seconds (or :data:`TIE`) are a tie.
SATURATION_TIE = 0.01
#: How a comparison ranks the controllers of one case, in words (the report states it).
RANKING = (
    "ranked by failures, then by the error (the late error, on a route the moving error; "
    "the nominal value, the 95th percentile over the Monte Carlo), two errors within 10 % "
    "of each other a tie; a tie is broken on the electrical energy, then the time at the "
    "voltage limit, then the chattering, each again with 10 % a tie; controllers tied on "
    "every criterion share the rank"
)


def _value(x: float) -> float:
    return x if math.isfinite(x) else math.inf


def _tied(x: float, best: float, absolute: float = 0.0) -> bool:
    """Whether ``x`` (no better than ``best``) is within :data:`TIE` of it."""
    x, best = _value(x), _value(best)
    if x == best:
        return True
    return math.isfinite(x) and x - best <= max(TIE * abs(x), absolute)


#: What the ranking weighs after the failures, in order: (name, value of a row, tie).
_CRITERIA = (
    ("error", lambda r: r.error, 0.0),
    ("energy", lambda r: r.energy, 0.0),
    ("time at the limit", lambda r: r.saturation_time, SATURATION_TIE),
    ("chattering", lambda r: r.chattering, 0.0),
)


def rank_controllers(rows) -> list:
    """The rows of one case (:class:`~agvsmc.studies.compare.ComparisonRow`) best first,
    by :data:`RANKING`: the fewest failures; of those, the ones whose error is within
    :data:`TIE` of the smallest; of those, within :data:`TIE` of the least energy, then of
    the shortest time at the limit (or :data:`SATURATION_TIE`), then of the least
    chattering; the smallest error of what is left is first, and the rest are ranked
    again the same way.

    Parameters
    ----------
    rows : sequence of ComparisonRow
        One case's controllers.

    Returns
    -------
    list of ComparisonRow
    """
    left, out = list(rows), []
    while left:
        fewest = min(r.failures for r in left)
        pool = [r for r in left if r.failures == fewest]
        for _, value, absolute in _CRITERIA:
            best = min(_value(value(r)) for r in pool)
            pool = [r for r in pool if _tied(value(r), best, absolute)]
        first = min(pool, key=lambda r: _value(r.error))
        out.append(first)
        left.remove(first)
    return out


def tied(row, other) -> bool:
    """Whether two controllers of one case tie on every criterion of :data:`RANKING` (the
    same failures, and each of error, energy, time at the limit and chattering within
    :data:`TIE` of the other's): they share their rank (the verdict counts both first
    where one of them is).

    Parameters
    ----------
    row, other : ComparisonRow
        Two controllers of one case.

    Returns
    -------
    bool
    """
    if row.failures != other.failures:
        return False
    for _, value, absolute in _CRITERIA:
        a, b = _value(value(row)), _value(value(other))
        if not (_tied(a, b, absolute) and _tied(b, a, absolute)):
            return False
    return True


def ranked_above(row, other) -> str:
    """Why ``row`` ranks above ``other`` in :func:`rank_controllers`: ``"fewer
    failures"``, ``"lower error"``, ``"less energy"``, ``"less time at the limit"``,
    ``"less chattering"``, ``"lower error within the tie"``, or, where ``row`` is the
    worse of the two on the first criterion they differ on (a tie is decided against the
    best of the case, so a third controller can put ``row`` first), ``"within 10 % of the
    best error, which OTHER is not"``.

    Parameters
    ----------
    row, other : ComparisonRow
        Two controllers of one case, ``row`` ranked above.

    Returns
    -------
    str
    """
    if row.failures != other.failures:
        return "fewer failures"
    for name, value, absolute in _CRITERIA:
        a, b = _value(value(row)), _value(value(other))
        if not (_tied(a, b, absolute) and _tied(b, a, absolute)):
            if a < b:
                return "lower " + name if name == "error" else "less " + name
            return f"within 10 % of the best error, which {other.controller} is not"
    return "lower error within the tie"


#: A relative time difference below SLIGHT is "slight"; one of SIGNIFICANT or more is
#: "significant" (docs/paper-notes.md, F2).
SLIGHT = 0.10
SIGNIFICANT = 0.20
#: Final position error below which a reference counts as "tracked", m.
TRACKED = 2e-2
#: Late error targets of the discrete design on the sine (20 s runs): rate -> m.
DIGITAL_TARGETS = {1000.0: 2e-4, 100.0: 1.5e-3}
#: The discrete late error "no longer falls" from the lowest rate from which every higher
#: rate's is within this fraction of it.
PLATEAU = 0.1
#: Targets of the robust discrete design (1,000 vehicles, +-20 %, 0.1 N m): median and
#: 95th percentile of the late error at 1 kHz, the largest late error, the median at
#: 100 Hz, m.
ROBUST_TARGETS = {"median": 2e-4, "q95": 5e-4, "max": 1e-2, "median_100": 1.5e-3}
#: The robust discrete design brings the uncertain vehicles "back to the nominal accuracy"
#: if their median late error is at most this many times the nominal vehicle's.
NOMINAL_ACCURACY = 2.0
#: ... and costs nothing in chattering on the noise-free nominal vehicle if its chattering
#: index is at most this many times the plain design's.
CHATTERING_COST = 1.5
#: The plain design "loses" the path if more than this share of the vehicles fail.
LOST_SHARE = 0.5
#: Targets of the sensing experiment: the nominal vehicle on encoders alone (late error at
#: 1 kHz and 100 Hz, m), the fixes against encoders alone (ratio), and the realistic case
#: (median late RMS error and median late max error against the fix noise).
SENSING_TARGETS = {
    "encoders_1000": 2e-4,
    "encoders_100": 1.5e-3,
    "fix_ratio": 1.5,
    "rms_fraction": 0.5,
    "max_fraction": 1.0,
}
#: The parking targets (docs/controller.md, "Parking"): final position error (m), heading
#: at the goal (degrees), the parked phase's largest heading error (degrees), speed from
#: 1 s after the stop (m/s), the voltage above the load's holding voltage (V).
ARRIVAL_TARGETS = {
    "final_error": 5e-3,
    "final_heading_deg": 2.0,
    "parked_heading_deg": 10.0,
    "parked_speed": 1e-3,
    "volts_above_holding": 1.0,
}

_Q, _D, _I = "quick-power", "double-power", "improved"


def gain(fast: float, slow: float) -> float:
    """Relative time saved by ``fast`` against ``slow``.

    Parameters
    ----------
    fast, slow : float
        Two times, s.

    Returns
    -------
    float
        ``(slow - fast) / slow``: negative if ``fast`` is slower; 0 if both are 0,
        ``-inf`` if only ``slow`` is.
    """
    if slow == 0.0:
        return 0.0 if fast == 0.0 else -math.inf
    return (slow - fast) / slow


def faster(rel: float) -> str:
    """How much faster a time saving :func:`gain` ``rel`` is.

    Parameters
    ----------
    rel : float

    Returns
    -------
    str
        ``"slightly faster"`` (below :data:`SLIGHT`), ``"faster"``,
        ``"significantly faster"`` (:data:`SIGNIFICANT` or more) or ``"not faster"``
        (no saving).
    """
    if rel > 0:
        return (
            "slightly faster"
            if rel < SLIGHT
            else "significantly faster"
            if rel >= SIGNIFICANT
            else "faster"
        )
    return "not faster"


def _meets(value: float | None, target: float) -> bool:
    return value is not None and value <= target


def _target(value: float | None, target: float) -> dict:
    return {"value": value, "target": target, "meets": _meets(value, target)}


def fig4_verdict(metrics: Mapping[str, Any]) -> dict:
    """The paper's two claims on Fig 4 (Sec IV-A), on both readings of "reaching".

    Claim 1: double power reaches slightly faster than quick power (a saving below
    :data:`SLIGHT`). Claim 2: the improved law reaches significantly faster than the
    better of the two (a saving of :data:`SIGNIFICANT` or more).

    Parameters
    ----------
    metrics : mapping
        The ``fig4`` metrics: ``s0`` and per law ``reaching_time``, ``time_to_level`` and
        ``params``.

    Returns
    -------
    dict
        ``readings``: per time (``reaching_time``, ``time_to_level``) the
        ``comparisons`` (double power against quick power, the improved law against
        double power and against quick power: ``law``, ``against``, ``gain``,
        ``outcome`` of :func:`faster`), ``claim_1`` and ``claim_2`` (``gain`` and
        ``outcome``: ``"holds"``, ``"direction only"`` (faster, but not by the margin
        claimed: more than slight for claim 1, less than significant for claim 2) or
        ``"does not hold"``); ``thresholds``; ``alpha_stage_bound``, the alpha-stage term
        ``1/(k1 (alpha-1))`` of the double-power bound, s, and ``alpha_stage_reached``,
        whether ``s(0) > 1`` (that stage occurs).
    """
    m = metrics["laws"]
    readings = {}
    for key in ("reaching_time", "time_to_level"):
        comparisons = []
        for a, b in ((_D, _Q), (_I, _D), (_I, _Q)):
            rel = gain(m[a][key], m[b][key])
            comparisons.append({"law": a, "against": b, "gain": rel, "outcome": faster(rel)})
        g1 = gain(m[_D][key], m[_Q][key])
        claim_1 = "does not hold" if g1 <= 0 else "holds" if g1 < SLIGHT else "direction only"
        g2 = gain(m[_I][key], min(m[_D][key], m[_Q][key]))
        claim_2 = "does not hold" if g2 <= 0 else "direction only" if g2 < SIGNIFICANT else "holds"
        readings[key] = {
            "comparisons": comparisons,
            "claim_1": {"gain": g1, "outcome": claim_1},
            "claim_2": {"gain": g2, "outcome": claim_2},
        }
    return {
        "readings": readings,
        "thresholds": {"slight": SLIGHT, "significant": SIGNIFICANT},
        "alpha_stage_bound": DoublePowerLaw(**m[_D]["params"]).far_stage_bound,
        "alpha_stage_reached": metrics["s0"] > 1.0,
    }


def fig5_verdict(metrics: Mapping[str, Any]) -> dict:
    """The paper's claim on Fig 5 (Sec IV-B): the improved law gives a much faster
    response (at least :data:`SIGNIFICANT` less settling time than the better of quick and
    double power).

    Parameters
    ----------
    metrics : mapping
        The ``fig5`` metrics: per law the settling times, and the run's and the law's
        times to 1 % of ``|s(0)|`` of ``s3``, ``s4``.

    Returns
    -------
    dict
        ``responses``: per settling time (``settling_time_v``, ``settling_time_theta``)
        ``settles`` (whether every law settles in the run), ``gain`` of the improved law
        against the better of the other two, ``outcome``: ``"much faster"``,
        ``"faster"``, ``"not faster"`` (None if not every law settles);
        ``reaching_gap_max``: the largest relative gap between a run's time to 1 % and the
        law's exact time (None if no run has a reaching phase); ``significant``.
    """
    m = metrics["laws"]
    responses: dict[str, dict[str, Any]] = {}
    for key in ("settling_time_v", "settling_time_theta"):
        vals = {n: m[n][key] for n in (_Q, _D, _I)}
        if any(x is None for x in vals.values()):
            responses[key] = {"settles": False, "gain": None, "outcome": None}
            continue
        rel = gain(vals[_I], min(vals[_Q], vals[_D]))
        responses[key] = {
            "settles": True,
            "gain": rel,
            "outcome": (
                "much faster" if rel >= SIGNIFICANT else "faster" if rel > 0 else "not faster"
            ),
        }
    gaps = [
        abs(v[f"reaching_time_{k}"] - v[f"law_time_{k}"]) / v[f"law_time_{k}"]
        for v in m.values()
        for k in ("s3", "s4")
        if v[f"reaching_time_{k}"] is not None and v[f"law_time_{k}"] > 0
    ]
    return {
        "responses": responses,
        "reaching_gap_max": max(gaps) if gaps else None,
        "significant": SIGNIFICANT,
    }


def fig6_verdict(metrics: Mapping[str, Any]) -> dict:
    """The paper's claim on Fig 6 (Sec IV-C): the loop tracks every reference.

    Parameters
    ----------
    metrics : mapping
        The ``fig6`` metrics: per reference, with and without feedforward, the final and
        the late max position errors.

    Returns
    -------
    dict
        ``tracked``: the references that end within :data:`TRACKED` with feedforward;
        ``all_tracked``; ``feedforward_lowers``: those whose late error feedforward
        lowers; ``tracked_below``: the threshold, m.
    """
    m = metrics["references"]
    tracked = [n for n in m if m[n]["feedforward"]["position_error_final"] < TRACKED]
    better = [
        n
        for n in m
        if m[n]["feedforward"]["position_error_late_max"]
        < m[n]["no_feedforward"]["position_error_late_max"]
    ]
    return {
        "tracked": tracked,
        "all_tracked": len(tracked) == len(m),
        "feedforward_lowers": better,
        "tracked_below": TRACKED,
    }


def sampling_verdict(metrics: Mapping[str, Any]) -> dict:
    """The sampling study's findings: the digital targets, the two designs compared.

    Parameters
    ----------
    metrics : mapping
        The ``sampling`` metrics: ``duration``, ``rates_hz``, ``modes`` (per mode, law
        and rate: late error, peak voltage, time in saturation) and ``designs``.

    Returns
    -------
    dict
        ``targets``: per rate of :data:`DIGITAL_TARGETS` (``"1000"``, ``"100"``) the
        discrete improved design's ``value`` (late error, m), ``target`` and ``meets``
        (None unless the runs are 20 s long, the targets' length); ``peak_voltage`` (V)
        and ``saturation_time`` (s, per mode, summed over the runs);
        ``continuous_over_discrete_10k``: the continuous law's late error over the
        discrete design's at 10 kHz; ``plateau_hz``: the rate from which the discrete
        late error no longer falls (every higher rate's within :data:`PLATEAU`; None if
        only the highest rate); ``designs``: on the curved references, ``curved_cases``
        and ``discrete_better`` (cases the discrete design has the smaller late error),
        and ``line_losses`` (``start``: ``"origin"`` or ``"reference"``, ``rate_hz``:
        where on the line the discrete design's is not the smaller).
    """
    duration = metrics["duration"]
    rates = metrics["rates_hz"]
    table = metrics["modes"]

    def at(mode, law, rate):
        return next(r for r in table[mode][law] if r["rate_hz"] == rate)

    targets = {}
    for rate, target in DIGITAL_TARGETS.items():
        value = at("discrete", "improved", rate)["late_error"]
        targets[f"{rate:g}"] = {
            "value": value,
            "target": target,
            "meets": (value <= target) if duration == 20.0 else None,
        }
    peak = max(r["peak_voltage"] for m in table.values() for rows in m.values() for r in rows)
    ratio_10k = (
        at("continuous", "improved", 10_000.0)["late_error"]
        / at("discrete", "improved", 10_000.0)["late_error"]
    )
    disc = [r["late_error"] for r in table["discrete"]["improved"]]
    plateau = next(
        rate
        for rate, e in zip(rates, disc)
        if all(abs(x - e) <= PLATEAU * e for x in disc[rates.index(rate) :])
    )
    sat = {
        mode: sum(r["saturation_time"] for rows in table[mode].values() for r in rows)
        for mode in table
    }
    designs = metrics["designs"]
    origin = designs["from_origin"]
    d_rates = list(next(iter(origin.values()))["discrete"])
    curved = [(n, r) for n in origin if n != "line" for r in d_rates]
    wins = [(n, r) for n, r in curved if origin[n]["discrete"][r] < origin[n]["continuous"][r]]
    line_losses = [
        {"start": start, "rate_hz": r}
        for start, d in (("origin", origin["line"]), ("reference", designs["line_on_reference"]))
        for r in d_rates
        if d["discrete"][r] >= d["continuous"][r]
    ]
    return {
        "targets": targets,
        "peak_voltage": peak,
        "saturation_time": sat,
        "continuous_over_discrete_10k": ratio_10k,
        "plateau_hz": plateau if plateau < rates[-1] else None,
        "designs": {
            "curved_cases": len(curved),
            "discrete_better": len(wins),
            "line_losses": line_losses,
        },
    }


def holds_uncertainty(stats: Mapping[str, Any]) -> bool:
    """Whether the robust discrete design holds a parameter error: no failure, median late
    error at most ``ROBUST_TARGETS["median"]``, none above ``ROBUST_TARGETS["max"]``.

    Parameters
    ----------
    stats : mapping
        A Monte Carlo's ``failures`` and ``late_error`` (``q50``, ``max``).

    Returns
    -------
    bool
    """
    late = stats["late_error"]
    return (
        stats["failures"] == 0
        and late["q50"] is not None
        and late["q50"] <= ROBUST_TARGETS["median"]
        and late["max"] <= ROBUST_TARGETS["max"]
    )


def robustness_verdict(metrics: Mapping[str, Any]) -> dict:
    """The robustness Monte Carlo's findings.

    Parameters
    ----------
    metrics : mapping
        The ``robustness`` metrics: ``runs``, ``designs``, ``nominal``, ``rate_100``.

    Returns
    -------
    dict
        ``targets``: the robust discrete design's late error against
        :data:`ROBUST_TARGETS` (``median``, ``q95``, ``max`` at 1 kHz, ``median_100`` at
        100 Hz; each ``value``, ``target``, ``meets``); ``keep_every_vehicle``: the
        designs with no failure and a median late error within
        :data:`~agvsmc.sim.results.LOST_TRACKING`; ``back_to_nominal``: whether the
        uncertain vehicles' median late error is within :data:`NOMINAL_ACCURACY` times the
        nominal vehicle's; ``no_chattering_cost``: whether the nominal vehicle's
        chattering is within :data:`CHATTERING_COST` times the plain design's;
        ``plain_lost``: whether more than :data:`LOST_SHARE` of the vehicles fail with the
        plain discrete design.
    """
    t = ROBUST_TARGETS
    designs, nominal = metrics["designs"], metrics["nominal"]
    late = designs["discrete"]["late_error"]
    r100 = metrics["rate_100"]["discrete"]["late_error"]
    keep = [
        k
        for k, d in designs.items()
        if d["late_error"]["q50"] is not None
        and d["late_error"]["q50"] <= LOST_TRACKING
        and d["failures"] == 0
    ]
    back = (
        late["q50"] is not None
        and late["q50"] <= NOMINAL_ACCURACY * nominal["discrete"]["late_error"]
    )
    calm = (
        nominal["discrete"]["chattering"]
        <= CHATTERING_COST * nominal["discrete-nominal"]["chattering"]
    )
    return {
        "targets": {
            "median": _target(late["q50"], t["median"]),
            "q95": _target(late["q95"], t["q95"]),
            "max": _target(late["max"], t["max"]),
            "median_100": _target(r100["q50"], t["median_100"]),
        },
        "keep_every_vehicle": keep,
        "lost_tracking": LOST_TRACKING,
        "back_to_nominal": bool(back),
        "no_chattering_cost": bool(calm),
        "plain_lost": designs["discrete-nominal"]["failures"] > LOST_SHARE * metrics["runs"],
    }


def sensing_verdict(metrics: Mapping[str, Any], *, fix_noise: float | None = None) -> dict:
    """The sensing experiment against :data:`SENSING_TARGETS`.

    Parameters
    ----------
    metrics : mapping
        The ``sensing`` metrics: ``nominal`` (per sensor set and rate) and ``realistic``.
    fix_noise : float, optional
        The pose fixes' position noise the realistic case ran with, m (default: the
        default sensors').

    Returns
    -------
    dict
        ``targets``, each ``value``, ``target``, ``meets``: ``encoders_1000``,
        ``encoders_100`` (the nominal vehicle's late error on encoders alone, m),
        ``fix_ratio`` (with the gyro and the fixes over encoders alone at 1 kHz; inf
        without a finite encoders-only error), ``rms`` and ``max`` (the realistic case's
        median late RMS and late max errors against their fractions of ``fix_noise``);
        ``fix_noise``.
    """
    t = SENSING_TARGETS
    noise = Sensors.default().pose_position_noise if fix_noise is None else fix_noise
    nominal, on = metrics["nominal"], metrics["realistic"]["estimator on"]
    enc1 = nominal["encoders @ 1000 Hz"]["on"]["late_error"]
    enc100 = nominal["encoders @ 100 Hz"]["on"]["late_error"]
    fix1 = nominal["encoders + gyro + fixes @ 1000 Hz"]["on"]["late_error"]
    ratio = fix1 / enc1 if fix1 is not None and enc1 else math.inf
    return {
        "targets": {
            "encoders_1000": _target(enc1, t["encoders_1000"]),
            "encoders_100": _target(enc100, t["encoders_100"]),
            "fix_ratio": {
                "value": ratio,
                "target": t["fix_ratio"],
                "meets": ratio <= t["fix_ratio"],
            },
            "rms": _target(on["late_rms"], t["rms_fraction"] * noise),
            "max": _target(on["late_error"], t["max_fraction"] * noise),
        },
        "fix_noise": noise,
    }


def arrival_verdict(metrics: Mapping[str, Any]) -> dict:
    """Which controllers park within every target of :data:`ARRIVAL_TARGETS`, on the
    nominal vehicle and on every uncertain one.

    Parameters
    ----------
    metrics : mapping
        The ``arrival`` metrics: ``load_torque``, ``uncertainty`` and per controller the
        ``nominal`` and ``uncertain`` maxima (:func:`agvsmc.studies.arrival.arrival_stats`).

    Returns
    -------
    dict
        ``within``, ``outside``: the controllers within all targets and outside at least
        one; ``holding_voltage``: the largest voltage that holds the load on an uncertain
        vehicle (``k_R T`` of the heaviest drawn motor), V, to which the uncertain
        vehicles' parked peak voltage may exceed by ``volts_above_holding`` (the nominal
        vehicle carries no load); ``targets``.
    """
    t = ARRIVAL_TARGETS
    holding = metrics["load_torque"] * VehicleParams().k_R * (1.0 + metrics["uncertainty"])

    def held(d, load):
        return (
            d["final_error"]["max"] is not None
            and d["final_error"]["max"] <= t["final_error"]
            and d["final_heading_deg"]["max"] <= t["final_heading_deg"]
            and d["parked_heading_deg"]["max"] <= t["parked_heading_deg"]
            and d["parked_saturation_time"]["max"] == 0.0
            and d["parked_speed"]["max"] <= t["parked_speed"]
            and d["parked_peak_voltage"]["max"] <= load + t["volts_above_holding"]
        )

    controllers = metrics["controllers"]
    good = [
        n
        for n, d in controllers.items()
        if held(d["nominal"], 0.0) and held(d["uncertain"], holding)
    ]
    return {
        "within": good,
        "outside": [n for n in controllers if n not in good],
        "holding_voltage": holding,
        "targets": dict(t),
    }


#: The issue's targets for the default SMC (``discrete``) in the ``margins`` study: the
#: input delay it holds (samples) at each rate, the Coulomb friction with stiction as a
#: fraction of the stall torque ``u_max / k_R``, and the smallest floor friction
#: coefficient it holds on the route with the default sensors.
MARGIN_TARGETS = {"controller": "discrete", "delay": 1.0, "friction_share": 0.1, "slip": 0.3}


def margin_name(row: Mapping[str, Any]) -> str:
    """A margins row's controller as the table names it: ``NAME``, or ``NAME (tuned)``
    for a row of the tuned controller (``tuning = "tuned"``).

    Parameters
    ----------
    row : mapping
        A ``margins`` row.

    Returns
    -------
    str
    """
    return row["controller"] + (" (tuned)" if row.get("tuning") == "tuned" else "")


def margins_verdict(rows) -> dict:
    """Which controller holds the most of each effect, and whether the default SMC meets
    :data:`MARGIN_TARGETS`.

    Within each group (effect, rate, sensors) the controllers whose margin is within the
    study's tolerance of the largest share the first place (a boundary is known to that
    tolerance; a censored margin, the bound held, ties only with another at the bound).

    Parameters
    ----------
    rows : sequence of mapping
        The ``margins`` rows: ``controller``, ``rate_hz``, ``sensors``, ``axis``,
        ``held`` (None: lost at the case's own value), ``lost`` (None: censored),
        ``bound``; ``tuning = "tuned"`` for a tuned controller's (ranked beside the
        rule-based ones as ``NAME (tuned)``; the targets are the rule-based default
        SMC's).

    Returns
    -------
    dict
        ``groups``: per group label the ``best`` controllers, their ``held`` value and the
        controllers ``not_held`` at the case's value; ``firsts``: per controller the number
        of groups it is first in; ``targets``: per target its value, the measured margin
        and ``met``.
    """
    groups: dict[str, dict] = {}
    for row in rows:
        label = f"{row['axis']} at {row['rate_hz']:g} Hz"
        if row["sensors"] != "exact":
            label += f", {row['sensors']}"
        groups.setdefault(label, {"rows": []})["rows"].append(row)
    firsts: dict[str, int] = {}
    for row in rows:
        firsts.setdefault(margin_name(row), 0)
    out_groups = {}
    for label, g in groups.items():
        held = [r for r in g["rows"] if r["held"] is not None]
        best: list[str] = []
        top = None
        if held:
            down = bool(held[0].get("downward"))  # (a floor: the smallest value held wins)
            sign = -1.0 if down else 1.0
            top = (min if down else max)(r["held"] for r in held)
            tol = 1.0 + max(r.get("tolerance", 0.05) for r in held)
            top_censored = any(x["lost"] is None and x["held"] == top for x in held)
            for r in held:
                at_bound = r["lost"] is None
                near = r["held"] * tol >= top if sign > 0 else r["held"] <= top * tol
                if (at_bound and r["held"] == top) or (not top_censored and near):
                    best.append(margin_name(r))
        for name in best:
            firsts[name] += 1
        out_groups[label] = {
            "best": best,
            "held": top,
            "not_held": [margin_name(r) for r in g["rows"] if r["held"] is None],
        }
    t = MARGIN_TARGETS
    targets = {}
    for row in rows:
        if row["controller"] != t["controller"] or row.get("tuning") == "tuned":
            continue
        exact = row["sensors"] == "exact"
        down = False
        if row["axis"] == "delay" and exact:
            need = t["delay"]
        elif row["axis"] == "friction" and exact:
            need = t["friction_share"] * row["stall_torque"]
        elif row["axis"] == "slip" and not exact:
            need, down = t["slip"], True
        else:
            continue
        got = row["held"]
        label = f"{row['axis']} at {row['rate_hz']:g} Hz" + ("" if exact else f", {row['sensors']}")
        targets[label] = {
            "target": need,
            "held": got,
            "met": got is not None and (got <= need if down else got >= need),
        }
    return {"groups": out_groups, "firsts": firsts, "targets": targets}
