"""The verdict rules (agvsmc.studies.verdicts, Comparison.verdict, TuningResult.verdict),
each on hand-made metrics whose verdict is known: a case on each side of every threshold
(at it, where the rule includes it), without running an experiment."""

from __future__ import annotations

import math

import pytest

from agvsmc.studies import verdicts as V
from agvsmc.studies.compare import Comparison, ComparisonRow
from agvsmc.studies.tune import Evaluation, TuningResult

up, down = (lambda x: math.nextafter(x, math.inf)), (lambda x: math.nextafter(x, -math.inf))
EPS = 1e-9
#: The thresholds as documented (written out, so that a wrong constant fails here).
SLIGHT, SIGNIFICANT, TRACKED, PLATEAU = 0.10, 0.20, 2e-2, 0.1


def test_gain_and_faster():
    assert V.gain(1.0, 2.0) == 0.5 and V.gain(3.0, 2.0) == -0.5
    assert V.gain(0.0, 0.0) == 0.0 and V.gain(1.0, 0.0) == -math.inf
    assert V.faster(down(SLIGHT)) == "slightly faster"
    assert V.faster(SLIGHT) == V.faster(down(SIGNIFICANT)) == "faster"
    assert V.faster(SIGNIFICANT) == "significantly faster"
    assert V.faster(0.0) == V.faster(-0.1) == V.faster(math.nan) == "not faster"
    assert V.faster(1e-12) == "slightly faster"


# --- Fig 4 ---------------------------------------------------------------------------


def _fig4(q, d, i, s0=10.0):
    """Fig 4 metrics whose two readings both have these times (quick power, double power,
    improved)."""
    params = {"k1": 1.5, "k2": 1.2, "alpha": 1.02, "beta": 0.9}
    return {
        "s0": s0,
        "laws": {
            name: {
                "reaching_time": t,
                "time_to_level": t,
                "params": params if name == "double-power" else {},
            }
            for name, t in (("quick-power", q), ("double-power", d), ("improved", i))
        },
    }


@pytest.mark.parametrize(
    "d, claim_1",
    [
        (1.0, "does not hold"),  # not faster
        (1.0 + EPS, "does not hold"),  # slower
        (1.0 - SLIGHT + EPS, "holds"),  # slightly: a saving just below 10 %
        (1.0 - SLIGHT - EPS, "direction only"),  # just above: more than slight
    ],
)
def test_fig4_claim_1_double_power_slightly_faster(d, claim_1):
    v = V.fig4_verdict(_fig4(1.0, d, 0.5 * d))
    for reading in v["readings"].values():
        assert reading["claim_1"]["outcome"] == claim_1
        assert reading["claim_1"]["gain"] == pytest.approx(1.0 - d, abs=1e-15)
        assert reading["comparisons"][0]["law"] == "double-power"
        assert reading["comparisons"][0]["outcome"] == V.faster(reading["claim_1"]["gain"])


@pytest.mark.parametrize(
    "i, claim_2",
    [
        (0.9, "does not hold"),  # as fast as the better one
        (0.9 * (1.0 - SIGNIFICANT) + EPS, "direction only"),  # a saving just below 20 %
        (0.9 * (1.0 - SIGNIFICANT) - EPS, "holds"),  # just above
    ],
)
def test_fig4_claim_2_improved_significantly_faster_than_the_better(i, claim_2):
    v = V.fig4_verdict(_fig4(1.0, 0.9, i))  # double power is the better of the two
    claim = v["readings"]["reaching_time"]["claim_2"]
    assert claim["outcome"] == claim_2
    assert claim["gain"] == pytest.approx((0.9 - i) / 0.9, abs=1e-15)
    assert [(c["law"], c["against"]) for c in v["readings"]["time_to_level"]["comparisons"]] == [
        ("double-power", "quick-power"),
        ("improved", "double-power"),
        ("improved", "quick-power"),
    ]
    assert v["thresholds"] == {"slight": 0.1, "significant": 0.2}


def test_fig4_alpha_stage():
    assert V.fig4_verdict(_fig4(1.0, 0.9, 0.5, s0=up(1.0)))["alpha_stage_reached"] is True
    v = V.fig4_verdict(_fig4(1.0, 0.9, 0.5, s0=1.0))
    assert v["alpha_stage_reached"] is False
    assert v["alpha_stage_bound"] == pytest.approx(1.0 / (1.5 * 0.02), rel=1e-12)


# --- Fig 5 ---------------------------------------------------------------------------


def _fig5(q, d, i, reach=(1.0, 1.0)):
    law = {
        "reaching_time_s3": reach[0],
        "law_time_s3": reach[1],
        "reaching_time_s4": None,
        "law_time_s4": 1.0,
    }
    return {
        "laws": {
            name: {"settling_time_v": t, "settling_time_theta": t, **law}
            for name, t in (("quick-power", q), ("double-power", d), ("improved", i))
        }
    }


@pytest.mark.parametrize(
    "i, outcome",
    [
        (0.8 * (1.0 - SIGNIFICANT) - EPS, "much faster"),
        (0.8 * (1.0 - SIGNIFICANT) + EPS, "faster"),
        (0.8, "not faster"),
        (0.9, "not faster"),
    ],
)
def test_fig5_much_faster(i, outcome):
    r = V.fig5_verdict(_fig5(1.0, 0.8, i))["responses"]["settling_time_v"]
    assert (r["settles"], r["outcome"]) == (True, outcome)
    assert r["gain"] == pytest.approx((0.8 - i) / 0.8, abs=1e-15)


def test_fig5_unsettled_and_the_reaching_gap():
    v = V.fig5_verdict(_fig5(1.0, None, 0.5, reach=(1.1, 1.0)))
    assert v["responses"]["settling_time_theta"] == {
        "settles": False,
        "gain": None,
        "outcome": None,
    }
    assert v["reaching_gap_max"] == pytest.approx(0.1)  # the s4 of None is left out
    assert V.fig5_verdict(_fig5(1.0, 1.0, 0.5, reach=(None, 1.0)))["reaching_gap_max"] is None
    assert V.fig5_verdict(_fig5(1.0, 1.0, 0.5, reach=(1.0, 0.0)))["reaching_gap_max"] is None


# --- Fig 6 ---------------------------------------------------------------------------


def test_fig6_tracked_below_the_threshold_and_feedforward_lowers():
    def ref(final, late_ff, late_none):
        return {
            "feedforward": {"position_error_final": final, "position_error_late_max": late_ff},
            "no_feedforward": {"position_error_late_max": late_none},
        }

    m = {
        "references": {
            "line": ref(down(TRACKED), 0.1, up(0.1)),
            "sine": ref(TRACKED, 0.1, 0.1),
            "function": ref(up(TRACKED), up(0.1), 0.1),
        }
    }
    v = V.fig6_verdict(m)
    assert v["tracked"] == ["line"] and v["all_tracked"] is False
    assert v["feedforward_lowers"] == ["line"]
    assert v["tracked_below"] == 0.02
    m["references"] = {"line": m["references"]["line"]}
    assert V.fig6_verdict(m)["all_tracked"] is True


# --- sampling ------------------------------------------------------------------------

RATES = [100.0, 1000.0, 10000.0]


def _sampling(discrete, continuous=(1.0, 1.0, 1.0), duration=20.0):
    def rows(errors):
        return [
            {"rate_hz": r, "late_error": e, "peak_voltage": 10.0 + e, "saturation_time": 0.5}
            for r, e in zip(RATES, errors)
        ]

    origin = {
        "line": {"discrete": {"100": 1.0, "1000": 2.0}, "continuous": {"100": 1.0, "1000": 3.0}},
        "sine": {
            "discrete": {"100": 1.0, "1000": down(1.0)},
            "continuous": {"100": 1.0, "1000": 1.0},
        },
    }
    return {
        "duration": duration,
        "rates_hz": RATES,
        "modes": {
            "discrete": {"improved": rows(discrete)},
            "continuous": {"improved": rows(continuous)},
        },
        "designs": {
            "from_origin": origin,
            "line_on_reference": {
                "discrete": {"100": up(1.0), "1000": 0.0},
                "continuous": {"100": 1.0, "1000": 1.0},
            },
        },
    }


def test_sampling_digital_targets():
    t100, t1k = 1.5e-3, 2e-4
    v = V.sampling_verdict(_sampling([t100, up(t1k), 1e-4]))
    assert v["targets"] == {
        "1000": {"value": up(t1k), "target": 2e-4, "meets": False},
        "100": {"value": t100, "target": 1.5e-3, "meets": True},
    }
    v = V.sampling_verdict(_sampling([up(t100), t1k, 1e-4]))
    assert (v["targets"]["100"]["meets"], v["targets"]["1000"]["meets"]) == (False, True)
    # the targets are those of 20 s runs
    v = V.sampling_verdict(_sampling([t100, t1k, 1e-4], duration=30.0))
    assert v["targets"]["100"]["meets"] is v["targets"]["1000"]["meets"] is None


def test_sampling_plateau_and_the_summaries():
    # from 1 kHz up within 10 % (just): the plateau starts there
    v = V.sampling_verdict(_sampling([1e-3, 1e-4, 1e-4 * (1.0 + PLATEAU * (1 - 1e-6))]))
    assert v["plateau_hz"] == 1000.0
    # just beyond 10 %: only the highest rate, no plateau
    v = V.sampling_verdict(_sampling([1e-3, 1e-4, 1e-4 * (1.0 + PLATEAU * (1 + 1e-6))]))
    assert v["plateau_hz"] is None
    v = V.sampling_verdict(_sampling([1e-3, 1e-3, 1e-3], continuous=[1.0, 1.0, 0.5]))
    assert v["plateau_hz"] == 100.0
    assert v["continuous_over_discrete_10k"] == pytest.approx(500.0)
    assert v["peak_voltage"] == 11.0
    assert v["saturation_time"] == {"discrete": 1.5, "continuous": 1.5}


def test_sampling_designs_compared():
    d = V.sampling_verdict(_sampling([1e-3, 1e-4, 1e-4]))["designs"]
    # curved (sine): smaller at 1 kHz (just), equal at 100 Hz (not smaller)
    assert (d["discrete_better"], d["curved_cases"]) == (1, 2)
    # the line: not smaller from the origin at 100 Hz (equal) and from the reference at
    # 100 Hz (just larger)
    assert d["line_losses"] == [
        {"start": "origin", "rate_hz": "100"},
        {"start": "reference", "rate_hz": "100"},
    ]


# --- robustness ----------------------------------------------------------------------


def _design(q50, q95=1e-4, worst=1e-3, failures=0):
    return {"failures": failures, "late_error": {"q50": q50, "q95": q95, "max": worst}}


def _robustness(**over):
    designs = {
        "discrete-nominal": _design(0.5, failures=6),
        "discrete": _design(1e-4),
        "continuous": _design(None),
    }
    m = {
        "runs": 10,
        "designs": designs,
        "nominal": {
            "discrete": {"late_error": 1e-4, "chattering": 1.5},
            "discrete-nominal": {"late_error": 1e-4, "chattering": 1.0},
        },
        "rate_100": {"discrete": _design(1e-3)},
    }
    for key, value in over.items():
        section, name, *field = key.split("__")
        target = m[section][name] if name else m[section]
        if field:
            target["late_error"][field[0]] = value
        else:
            m[section][name] = value
    return m


@pytest.mark.parametrize(
    "key, field, target",
    [
        ("designs__discrete__q50", "median", 2e-4),
        ("designs__discrete__q95", "q95", 5e-4),
        ("designs__discrete__max", "max", 1e-2),
        ("rate_100__discrete__q50", "median_100", 1.5e-3),
    ],
)
def test_robustness_targets(key, field, target):
    at = V.robustness_verdict(_robustness(**{key: target}))["targets"][field]
    assert at == {"value": target, "target": target, "meets": True}
    above = V.robustness_verdict(_robustness(**{key: up(target)}))["targets"][field]
    assert above["meets"] is False
    assert V.robustness_verdict(_robustness(**{key: None}))["targets"][field]["meets"] is False


def test_robustness_designs_that_keep_every_vehicle():
    from agvsmc.sim.results import LOST_TRACKING

    m = _robustness()
    m["designs"]["continuous"] = _design(LOST_TRACKING)
    m["designs"]["continuous-eso"] = _design(up(LOST_TRACKING))
    m["designs"]["continuous-boundary"] = _design(1e-4, failures=1)
    assert V.robustness_verdict(m)["keep_every_vehicle"] == ["discrete", "continuous"]


def test_robustness_back_to_nominal_chattering_and_the_plain_design_lost():
    m = _robustness()
    v = V.robustness_verdict(m)
    assert (v["back_to_nominal"], v["no_chattering_cost"], v["plain_lost"]) == (True, True, True)
    m["designs"]["discrete"]["late_error"]["q50"] = 2.0 * 1e-4
    assert V.robustness_verdict(m)["back_to_nominal"] is True
    m["designs"]["discrete"]["late_error"]["q50"] = up(2.0 * 1e-4)
    assert V.robustness_verdict(m)["back_to_nominal"] is False
    m["designs"]["discrete"]["late_error"]["q50"] = None
    assert V.robustness_verdict(m)["back_to_nominal"] is False
    m["nominal"]["discrete"]["chattering"] = up(1.5)
    assert V.robustness_verdict(m)["no_chattering_cost"] is False
    m["designs"]["discrete-nominal"]["failures"] = 5  # half of 10: not more than half
    assert V.robustness_verdict(m)["plain_lost"] is False


@pytest.mark.parametrize(
    "stats, held",
    [
        (_design(2e-4, worst=1e-2), True),
        (_design(up(2e-4), worst=1e-2), False),
        (_design(2e-4, worst=up(1e-2)), False),
        (_design(1e-4, failures=1), False),
        (_design(None, worst=None), False),
    ],
)
def test_the_largest_uncertainty_held(stats, held):
    assert V.holds_uncertainty(stats) is held


# --- sensing -------------------------------------------------------------------------


def _sensing(enc1=1e-4, enc100=1e-3, fix1=1.2e-4, rms=4e-3, late=8e-3):
    return {
        "nominal": {
            "encoders @ 1000 Hz": {"on": {"late_error": enc1}},
            "encoders @ 100 Hz": {"on": {"late_error": enc100}},
            "encoders + gyro + fixes @ 1000 Hz": {"on": {"late_error": fix1}},
        },
        "realistic": {"estimator on": {"late_rms": rms, "late_error": late}},
    }


@pytest.mark.parametrize(
    "target, arg, value",
    [
        ("encoders_1000", "enc1", 2e-4),
        ("encoders_100", "enc100", 1.5e-3),
        ("rms", "rms", 0.5 * 0.01),
        ("max", "late", 0.01),
    ],
)
def test_sensing_targets(target, arg, value):
    t = V.sensing_verdict(_sensing(**{arg: value}), fix_noise=0.01)["targets"][target]
    assert t == {"value": value, "target": value, "meets": True}
    t = V.sensing_verdict(_sensing(**{arg: up(value)}), fix_noise=0.01)["targets"][target]
    assert t["meets"] is False
    t = V.sensing_verdict(_sensing(**{arg: None}), fix_noise=0.01)["targets"][target]
    assert t["meets"] is False


def test_sensing_fix_ratio_and_the_default_noise():
    t = V.sensing_verdict(_sensing(enc1=1e-4, fix1=1.5e-4))["targets"]["fix_ratio"]
    assert t["meets"] is (t["value"] <= 1.5) and t["value"] == pytest.approx(1.5)
    assert (
        V.sensing_verdict(_sensing(enc1=1e-4, fix1=1.5e-4 * (1 + EPS)))["targets"]["fix_ratio"][
            "meets"
        ]
        is False
    )
    assert (
        V.sensing_verdict(_sensing(enc1=1e-4, fix1=1.5e-4 * (1 - EPS)))["targets"]["fix_ratio"][
            "meets"
        ]
        is True
    )
    for enc1 in (None, 0.0):
        t = V.sensing_verdict(_sensing(enc1=enc1))["targets"]["fix_ratio"]
        assert (t["value"], t["meets"]) == (math.inf, False)
    v = V.sensing_verdict(_sensing())
    assert v["fix_noise"] == 0.01  # the default sensors'
    assert v["targets"]["rms"]["target"] == 0.005
    assert V.sensing_verdict(_sensing(), fix_noise=0.02)["targets"]["max"]["target"] == 0.02


# --- arrival -------------------------------------------------------------------------


def _parked(**over):
    d = {
        "final_error": 1e-3,
        "final_heading_deg": 1.0,
        "parked_heading_deg": 5.0,
        "parked_saturation_time": 0.0,
        "parked_speed": 1e-4,
        "parked_peak_voltage": 0.5,
    }
    d.update(over)
    return {k: {"max": v} for k, v in d.items()}


def _arrival(nominal=None, uncertain=None):
    good = {"nominal": _parked(), "uncertain": _parked()}
    return {
        "load_torque": 0.1,
        "uncertainty": 0.2,
        "controllers": {
            "discrete": good,
            "lqr": {"nominal": nominal or _parked(), "uncertain": uncertain or _parked()},
        },
    }


@pytest.mark.parametrize(
    "field, target",
    [
        ("final_error", 5e-3),
        ("final_heading_deg", 2.0),
        ("parked_heading_deg", 10.0),
        ("parked_speed", 1e-3),
    ],
)
def test_arrival_targets(field, target):
    for case in ("nominal", "uncertain"):
        v = V.arrival_verdict(_arrival(**{case: _parked(**{field: target})}))
        assert v["within"] == ["discrete", "lqr"] and v["outside"] == []
        v = V.arrival_verdict(_arrival(**{case: _parked(**{field: up(target)})}))
        assert v["within"] == ["discrete"] and v["outside"] == ["lqr"]


def test_arrival_voltage_saturation_and_divergence():
    # the holding voltage of the heaviest drawn motor: k_R T (1 + 20 %)
    v = V.arrival_verdict(_arrival())
    assert v["holding_voltage"] == pytest.approx(0.1 * 2.0 * 1.2, rel=1e-15)
    assert v["targets"] == {
        "final_error": 5e-3,
        "final_heading_deg": 2.0,
        "parked_heading_deg": 10.0,
        "parked_speed": 1e-3,
        "volts_above_holding": 1.0,
    }
    limit = 0.1 * 2.0 * 1.2 + 1.0  # uncertain vehicles: holding + 1 V
    assert (
        V.arrival_verdict(_arrival(uncertain=_parked(parked_peak_voltage=limit)))["outside"] == []
    )
    assert V.arrival_verdict(_arrival(uncertain=_parked(parked_peak_voltage=up(limit))))[
        "outside"
    ] == ["lqr"]
    # the nominal vehicle has no load: 1 V
    assert V.arrival_verdict(_arrival(nominal=_parked(parked_peak_voltage=1.0)))["outside"] == []
    assert V.arrival_verdict(_arrival(nominal=_parked(parked_peak_voltage=up(1.0))))["outside"] == [
        "lqr"
    ]
    assert V.arrival_verdict(_arrival(nominal=_parked(parked_saturation_time=1e-3)))["outside"] == [
        "lqr"
    ]
    assert V.arrival_verdict(_arrival(uncertain=_parked(final_error=None)))["outside"] == [
        "lqr"
    ]  # every vehicle diverged


# --- the comparison and a tuning -----------------------------------------------------


def _row(
    controller,
    failures,
    error,
    path="sine",
    case="monte carlo",
    chattering=1.0,
    energy=1.0,
    peak=10.0,
    saturation=0.0,
):
    nan = math.nan
    return ComparisonRow(
        path,
        controller,
        1000.0,
        case,
        10,
        failures,
        error,
        error,
        0.0,
        chattering,
        energy,
        peak,
        saturation,
        1.0,
        nan,
        nan,
        nan,
        nan,
    )


def test_comparison_ranks_by_failures_then_error():
    rows = (
        # case 1: the SMC first (a tie counts as first)
        _row("discrete", 0, 1e-3, path="a"),
        _row("lqr", 0, 1e-3, path="a"),
        # case 2: fewer failures beat a smaller error
        _row("discrete", 1, 1e-4, path="b"),
        _row("lqr", 0, up(1e-3), path="b", chattering=2.0, energy=0.5, peak=20.0),
        # case 3: a smaller error, but within 10 %: a tie, broken on the chattering
        _row("discrete", 0, 1e-3, path="c", chattering=3.0),
        _row("lqr", 0, down(1e-3), path="c"),
    )
    v = Comparison(rows).verdict()
    assert (v["reference"], v["cases"], v["wins"]) == ("discrete", 3, 1)
    assert v["best"] == {
        "a @ 1000 Hz, monte carlo": "discrete",
        "b @ 1000 Hz, monte carlo": "lqr",
        "c @ 1000 Hz, monte carlo": "lqr",
    }
    assert v["firsts"] == {"discrete": 1, "lqr": 3}  # case a: a tie, first for both
    assert [b["case"] for b in v["beaten"]] == [
        "b @ 1000 Hz, monte carlo",
        "c @ 1000 Hz, monte carlo",
    ]
    assert v["beaten"][0]["ours"] == [1, 1e-4]
    assert v["beaten"][0]["by"] == [
        {
            "controller": "lqr",
            "failures": 0,
            "error": up(1e-3),
            "energy": 0.5,
            "saturation": 0.0,
            "chattering": 2.0,
            "reason": "fewer failures",
        }
    ]
    assert v["beaten"][1]["by"][0]["reason"] == "less chattering"
    assert "two errors within 10 % of each other a tie" in v["ranking"]
    assert (
        v["calmer_where_beaten"],
        v["less_energy_where_beaten"],
        v["lower_peak_where_beaten"],
    ) == (1, 0, 1)


def test_a_smaller_error_by_less_than_ten_percent_does_not_outweigh_energy_or_saturation():
    from agvsmc.studies.verdicts import rank_controllers

    def first(*rows):
        return rank_controllers(rows)[0].controller

    # 5 % less error at three times the energy: a tie on the error, won on the energy
    assert first(_row("discrete", 0, 1e-3), _row("lqr", 0, 0.95e-3, energy=3.0)) == "discrete"
    # 20 % less error wins, whatever it costs
    assert first(_row("discrete", 0, 1e-3), _row("lqr", 0, 0.8e-3, energy=3.0)) == "lqr"
    # energies within 10 %: the time at the limit decides (0.005 s against 0: a tie)
    sat = _row("discrete", 0, 1e-3, saturation=0.5)
    assert first(sat, _row("lqr", 0, 1.05e-3, energy=1.05)) == "lqr"
    assert first(_row("discrete", 0, 1e-3, saturation=0.005), _row("lqr", 0, 0.99e-3)) == "lqr"
    # fewer failures beat any error; the order of the rest is ranked the same way
    ranked = rank_controllers(
        [
            _row("a", 1, 1e-6),
            _row("b", 0, 2e-3),
            _row("c", 0, 1e-3, energy=5.0),
            _row("d", 0, 1.05e-3),
        ]
    )
    assert [r.controller for r in ranked] == ["d", "c", "b", "a"]


def test_a_tie_on_every_criterion_is_a_shared_first():
    """Errors 3.46e-13 and 3.45e-13 m (both the rounding floor), energies 282 and 286 J:
    within 10 % on every criterion, so neither beats the other; a third controller 10.5 %
    less energy than the reference but tied otherwise beats both."""
    from agvsmc.studies.verdicts import tied

    ours = _row("discrete", 0, 3.46e-13, energy=282.0, chattering=2.0)
    eso = _row("continuous-eso", 0, 3.45e-13, energy=286.0, chattering=2.1)
    assert tied(ours, eso) and tied(eso, ours)
    v = Comparison((ours, eso)).verdict()
    assert (v["wins"], v["beaten"]) == (1, [])
    assert v["firsts"] == {"discrete": 1, "continuous-eso": 1}
    assert "share the rank" in v["ranking"]
    frugal = _row("lqr", 0, 3.46e-13, energy=0.895 * 282.0, chattering=2.0)
    assert not tied(frugal, ours) and not tied(ours, _row("a", 1, 3.46e-13, energy=282.0))
    v = Comparison((ours, eso, frugal)).verdict()
    assert v["wins"] == 0 and v["firsts"] == {"discrete": 0, "continuous-eso": 0, "lqr": 1}
    assert [o["reason"] for o in v["beaten"][0]["by"]] == ["less energy"]


def test_a_reason_is_never_the_opposite_of_the_numbers():
    from agvsmc.studies.verdicts import rank_controllers, ranked_above

    # B is within 10 % of A's error (a tie, won on energy); C is 15 % above A: out of the
    # tie, although against B alone its error would tie and its energy win
    a = _row("a", 0, 1.0, energy=200.0)
    b = _row("b", 0, 1.09, energy=100.0)
    c = _row("c", 0, 1.15, energy=50.0)
    for rows in ([a, b, c], [c, b, a], [b, c, a]):
        assert [r.controller for r in rank_controllers(rows)] == ["b", "a", "c"]
    assert ranked_above(b, a) == "less energy"
    assert ranked_above(b, c) == "within 10 % of the best error, which c is not"
    assert ranked_above(a, c) == "lower error"


def _tuning(tuned, defaults, feasible=True):
    def ev(value, ok=True):
        return Evaluation(value, value, (), ok, 0, 10)

    return TuningResult(
        trials=None,
        best_params={},
        best_config=None,
        default_config=None,
        default_value=0.0,
        holdout={"tuned": ev(tuned, feasible), "defaults": ev(defaults)},
        objective=None,
        constraints=(),
        space=(),
        runs=10,
        holdout_runs=10,
        seed=0,
        holdout_seed=1,
    )


def test_tuning_beats_the_defaults_only_lower_and_feasible():
    assert _tuning(down(1.0), 1.0).verdict() == {
        "beats": True,
        "ratio": 1.0 / down(1.0),
        "feasible": True,
    }
    assert _tuning(1.0, 1.0).verdict()["beats"] is False
    assert _tuning(0.5, 1.0, feasible=False).verdict() == {
        "beats": False,
        "ratio": 2.0,
        "feasible": False,
    }
    assert _tuning(0.0, 1.0).verdict()["ratio"] == math.inf


def test_every_experiment_stores_its_verdict():
    """Each experiment of reproduce puts what its rule returns in metrics["verdict"] (the
    cheap ones run here; the others by the sections' tests and reproduce)."""
    from agvsmc.studies import run_experiment

    res = run_experiment("fig4")
    assert res.metrics["verdict"] == V.fig4_verdict(res.metrics)
    res = run_experiment("fig5", duration=1.0, rate=1000.0)
    assert res.metrics["verdict"] == V.fig5_verdict(res.metrics)
