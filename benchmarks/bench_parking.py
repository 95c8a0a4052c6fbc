"""The park-and-hold targets at scale (run by `make bench` at a reduced size; reported,
never asserted; docs/paths.md has the full run's table).

Routes `l-turn`, `lane-change`, `warehouse-loop`, `dock` and a user CSV (tests/data/dock.csv),
at 100 Hz and 1 kHz; the nominal vehicle (no load, and with the 0.1 N m load), and
vehicles with +-20 % on all nine parameters and a 0.1 N m constant load; exact state, and
the default sensors with the estimator. Each run holds `--hold` s after the route ends
(600 s in the full run; the nominal vehicle at 100 Hz also `--long` s, 3,600 in the full
run). Per case the worst vehicle's route metrics against the targets:

* final position error <= 5 mm; heading at the goal within 2 degrees of the final
  segment's and never more than 10 degrees off while parked;
* no time at the voltage limit after arrival; peak voltage after arrival <= the load's
  holding voltage (k_R T) + 1 V;
* speed <= 1 mm/s from 1 s after the stop;
* with the default sensors, the true pose within 10 mm and 2 degrees while parked.

Then the dwell: `l-turn` with a 5 s dwell at a collinear waypoint half-way along its first
straight, against the same route without it (the moving error after departure).

    python benchmarks/bench_parking.py                  # 100 vehicles, 60 s hold
    python benchmarks/bench_parking.py --full           # 1,000 vehicles, 600 s, 3,600 s
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from agvsmc import run_montecarlo
from agvsmc.paths import from_waypoints, make_route, route_from_csv
from agvsmc.sensing import Sensors
from agvsmc.sim import Disturbance, Uncertainty

DATA = Path(__file__).resolve().parent.parent / "tests" / "data"
DEG = 180.0 / math.pi
LOAD = 0.1
TARGETS = {
    "final": 5e-3,
    "heading": 2.0,
    "parked_heading": 10.0,
    "speed": 1e-3,
    "volts": 1.0,
    "sensed_position": 10e-3,
    "sensed_heading": 2.0,
}


def routes():
    return {
        "l-turn": make_route("l-turn"),
        "lane-change": make_route("lane-change"),
        "warehouse-loop": make_route("warehouse-loop"),
        "dock": make_route("dock"),
        "user csv": route_from_csv(DATA / "dock.csv"),
    }


def worst(res) -> dict:
    m = res.metrics
    ok = ~res.diverged

    def mx(name, scale=1.0):
        v = np.asarray(m[name], dtype=float)[ok] * scale
        return float(np.nanmax(v)) if np.any(np.isfinite(v)) else math.nan

    over = np.asarray(m["parked_peak_voltage"], dtype=float)[ok] - (
        res.params[ok, 7] * LOAD if res.config["disturbance"]["kind"] == "constant" else 0.0
    )
    return {
        "runs": res.runs,
        "failed": int(np.count_nonzero(res.failed)),
        "final": mx("position_error_final"),
        "heading": mx("final_heading_error", DEG),
        "parked_heading": mx("parked_heading_max", DEG),
        "parked_position": mx("parked_position_max"),
        "saturated": mx("parked_saturation_time"),
        "volts_over": float(np.nanmax(over)),
        "speed": mx("parked_speed_max"),
        "moving": mx("moving_error_max"),
    }


def verdict(w: dict, sensed: bool) -> list[str]:
    t = TARGETS
    misses = []
    if w["failed"]:
        misses.append(f"{w['failed']} failed")
    for key, name in (
        ("final", "final error"),
        ("heading", "heading at the goal"),
        ("parked_heading", "heading parked"),
        ("speed", "speed"),
    ):
        if not w[key] <= t[key]:
            misses.append(name)
    if not w["saturated"] == 0.0:
        misses.append("at the limit")
    if not w["volts_over"] <= t["volts"]:
        misses.append("voltage")
    if sensed and not (
        w["parked_position"] <= t["sensed_position"] and w["parked_heading"] <= t["sensed_heading"]
    ):
        misses.append("pose within 10 mm, 2 deg")
    return misses


def row(route, rate, vehicles, sensed, w, seconds) -> str:
    miss = verdict(w, sensed)
    return (
        f"| {route} | {rate:g} | {vehicles} | {'default' if sensed else 'exact'} | "
        f"{w['final']:.2g} | {w['heading']:.2g} | {w['parked_heading']:.2g} | "
        f"{w['parked_position']:.2g} | {w['volts_over']:.2g} | {w['saturated']:.2g} | "
        f"{w['speed']:.2g} | {w['moving']:.2g} | {'; '.join(miss) or 'all met'} | "
        f"{seconds:.0f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--full", action="store_true", help="the issue's sizes: 1,000 vehicles, 600 s, 3,600 s"
    )
    parser.add_argument("--runs", type=int, default=None)
    parser.add_argument("--hold", type=float, default=None)
    parser.add_argument("--long", type=float, default=None)
    parser.add_argument("--only", default=None, help="routes, comma-separated")
    args = parser.parse_args()
    runs = args.runs or (1000 if args.full else 100)
    hold = args.hold or (600.0 if args.full else 60.0)
    long = args.long or (3600.0 if args.full else 600.0)
    print(
        f"agvsmc park-and-hold at scale on {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {sys.version.split()[0]}: {runs} vehicles, {hold:g} s held "
        f"(nominal at 100 Hz: {long:g} s)"
    )
    print()
    print(
        "| route | rate [Hz] | vehicles | sensors | final error [m] | heading goal [deg] | "
        "heading parked max [deg] | position parked max [m] | volts over holding [V] | "
        "at the limit parked [s] | speed parked [m/s] | moving error [m] | targets | "
        "time [s] |"
    )
    print("|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    chosen = routes()
    if args.only:
        chosen = {k: v for k, v in chosen.items() if k in args.only.split(",")}
    for name, ref in chosen.items():
        for rate in (100.0, 1000.0):
            for sensed in (False, True):
                sensors = Sensors.default() if sensed else None
                cases = [
                    ("nominal", dict(runs=1), hold),
                    (
                        "nominal + load",
                        dict(runs=1, disturbance=Disturbance("constant", LOAD)),
                        hold,
                    ),
                    (
                        f"{runs} +-20 % + load",
                        dict(
                            runs=runs,
                            seed=1,
                            uncertainty=Uncertainty(0.2),
                            disturbance=Disturbance("constant", LOAD),
                        ),
                        hold,
                    ),
                ]
                if rate == 100.0 and not sensed:
                    cases.insert(1, (f"nominal, {long:g} s", dict(runs=1), long))
                for label, kw, held in cases:
                    start = time.perf_counter()
                    res = run_montecarlo(
                        ref, rate_hz=rate, duration=ref.end_time + held, sensors=sensors, **kw
                    )
                    print(
                        row(name, rate, label, sensed, worst(res), time.perf_counter() - start),
                        flush=True,
                    )
    print()
    print(
        "Dwell: l-turn with a 5 s dwell at (5, 0), against the route without it "
        "(moving error, the parked metrics of the dwell and the goal):"
    )
    plain = from_waypoints([(0, 0), (5, 0), (10, 0), (10, 8)])
    dwell = from_waypoints([(0, 0), (5, 0), (10, 0), (10, 8)], dwell=[0, 5, 0, 0])
    for rate in (100.0, 1000.0):
        for label, kw in (
            ("nominal", dict(runs=1)),
            (
                f"{runs} +-20 % + load",
                dict(
                    runs=runs,
                    seed=1,
                    uncertainty=Uncertainty(0.2),
                    disturbance=Disturbance("constant", LOAD),
                ),
            ),
        ):
            a = worst(run_montecarlo(plain, rate_hz=rate, **kw))
            b = worst(run_montecarlo(dwell, rate_hz=rate, **kw))
            print(
                f"  {rate:6g} Hz {label:18s} moving error without {a['moving']:.3g} m, "
                f"with the dwell {b['moving']:.3g} m; dwell and goal: heading "
                f"{b['parked_heading']:.2g} deg, volts over holding {b['volts_over']:.2g}, "
                f"at the limit {b['saturated']:.2g} s, speed {b['speed']:.2g} m/s; targets: "
                f"{'; '.join(verdict(b, False)) or 'all met'}",
                flush=True,
            )


if __name__ == "__main__":
    main()
