"""Benchmarks of the controller object and the digital-implementation targets.

Run by `make bench`; the numbers are reported, never asserted in tests.

* `SMCController.step` cost in pure Python, median and 99th percentile, measured inside
  a real closed loop (the plant stepped between calls, untimed); the same for the
  baseline controllers.
* The digital targets (2e-4 m at 1 kHz, 1.5e-3 m at 100 Hz) on the sine (Eq 54), 20 s,
  improved law, 24 V limit, from rest at the origin: late error (max position error over
  [10, 20] s) of both controller designs at 1 kHz and 100 Hz.
* Wall time of one 20 s single run at 1 kHz.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

from agvsmc import VehicleParams, make_trajectory, simulate
from agvsmc.plant import DiscretePlant

TARGETS = {
    ("discrete", 1000.0): 2e-4,
    ("discrete", 100.0): 1.5e-3,
    ("discrete-nominal", 1000.0): 2e-4,
    ("discrete-nominal", 100.0): 1.5e-3,
}


def step_times(name: str, n: int = 50_000) -> tuple[float, float]:
    from agvsmc import make_controller

    ref = make_trajectory("sine")
    ctrl = make_controller(name, ref, rate_hz=1000.0)
    plant = DiscretePlant.from_params(VehicleParams(), ctrl.dt)
    state = (0.0,) * 7
    for k in range(2000):  # warm-up (caches, allocator), not timed
        state = plant.step(state, *ctrl.step(k * 1e-3, state))
    ctrl.reset()
    state = (0.0,) * 7
    times = []
    clock = time.perf_counter_ns
    for k in range(n):
        t0 = clock()
        u = ctrl.step(k * 1e-3, state)
        times.append(clock() - t0)
        state = plant.step(state, *u)
    times.sort()
    return times[len(times) // 2] / 1e3, times[int(0.99 * len(times))] / 1e3


def main() -> None:
    print(
        f"agvsmc controller benchmarks on {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    for name in ("discrete", "discrete-nominal", "continuous", "continuous-eso"):
        med, p99 = step_times(name)
        print(
            f"  step() {name:<16s} median {med:6.2f} us   p99 {p99:6.2f} us   "
            f"(target: median <= 20 us)"
        )
    for name in ("kanayama", "pure-pursuit", "lqr"):  # the baselines (docs/baselines.md)
        med, p99 = step_times(name)
        print(f"  step() {name:<16s} median {med:6.2f} us   p99 {p99:6.2f} us   (baseline)")
    ref = make_trajectory("sine")
    print("  sine, 20 s, improved law: late error = max position error over [10, 20] s")
    for mode in ("discrete", "discrete-nominal", "continuous"):
        for rate in (1000.0, 100.0):
            m = simulate(ref, rate_hz=rate, controller=mode).metrics
            target = TARGETS.get((mode, rate))
            verdict = (
                ""
                if target is None
                else (
                    f"  target <= {target:g}: {'met' if m['position_error_late_max'] <= target else 'MISSED'}"
                )
            )
            print(
                f"    {mode:<16s} {rate:6.0f} Hz  late error {m['position_error_late_max']:.3e} m"
                f"  peak {m['peak_voltage']:5.2f} V  saturated "
                f"{m['saturation_time_left'] + m['saturation_time_right']:.3g} s{verdict}"
            )
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(ref, rate_hz=1000.0)
        runs.append(time.perf_counter() - t0)
    print(
        f"  one 20 s run at 1 kHz (20,001 samples): {statistics.median(runs):.3f} s "
        f"({20_001 / statistics.median(runs):.3g} vehicle-steps/s)"
    )


if __name__ == "__main__":
    main()
