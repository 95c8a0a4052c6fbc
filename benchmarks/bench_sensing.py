"""Benchmarks of the sensors and the state estimator (run by `make bench`; reported,
never asserted).

* `Estimator.update` in pure Python with the default sensors (encoders, gyro, pose fixes
  at 20 Hz with 20 ms latency), median and 99th percentile, inside a real closed loop
  with the SMC (target: median <= 30 us).
* Batch throughput with the default sensors and estimator, N = 10,000, 1 kHz, the
  realistic uncertain vehicles (target >= 4e6 vehicle-steps/s), beside exact sensors,
  interleaved round by round (the machine's drift hits both alike).
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

from agvsmc import make_trajectory
from agvsmc.control import SMCController
from agvsmc.plant import DiscretePlant, State, VehicleParams
from agvsmc.plant.discrete import distance_step, plant_step
from agvsmc.sensing import Estimator, Sensors
from agvsmc.sensing.sensors import SensorSpec, fix_slots, measure
from agvsmc.sim import Disturbance, Uncertainty, run_montecarlo

REF = make_trajectory("sine")
REL = {p: 0.2 for p in ("J", "M", "m", "J_z", "k_T", "k_R", "k_e")} | {"r": 0.02, "l": 0.02}
SPEC = dict(uncertainty=Uncertainty(REL), disturbance=Disturbance("constant", 0.1), seed=1)


def update_times(n: int = 20_000) -> tuple[float, float]:
    """(median, p99) of `Estimator.update`, us, in a closed loop with the SMC."""
    sensors = Sensors.default()
    vehicle = VehicleParams()
    ctrl = SMCController(REF)
    est = Estimator(sensors)
    plant = DiscretePlant.from_params(vehicle, 1e-3)
    spec = SensorSpec.of(sensors, 1e-3)
    pending = np.zeros((fix_slots(spec) + 1, 5))
    x = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    s, u, times = 0.0, (0.0, 0.0), []
    clock = time.perf_counter_ns
    for k in range(n):
        m = measure(
            spec,
            k,
            x,
            0.0,
            s,
            vehicle.r,
            vehicle.l,
            vehicle.S_v,
            vehicle.S_theta,
            0.0,
            0.0,
            pending,
            len(pending) - 1,
            True,
        )
        t0 = clock()
        xhat = est.update(k * 1e-3, m, u)
        times.append(clock() - t0)
        u = ctrl.step(k * 1e-3, xhat)
        s += distance_step(plant, x, *u)
        x = plant_step(plant, x, *u)
    times = sorted(times[2000:])
    return times[len(times) // 2] / 1e3, times[int(0.99 * len(times))] / 1e3


def main() -> None:
    print(
        f"agvsmc sensing benchmarks on {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    med, p99 = update_times()
    print(
        f"  Estimator.update (default sensors) median {med:6.2f} us   p99 {p99:6.2f} us   "
        f"(target: median <= 30 us)"
    )
    cases = {"exact": Sensors(), "default": Sensors.default()}
    for sensors in cases.values():
        run_montecarlo(REF, runs=1, duration=0.1, sensors=sensors, **SPEC)  # load it
    n, duration = 10_000, 1.0
    rates = {name: [] for name in cases}
    for _ in range(3):
        for name, sensors in cases.items():
            t0 = time.perf_counter()
            run_montecarlo(REF, runs=n, duration=duration, sensors=sensors, **SPEC)
            rates[name].append(n * (int(round(duration * 1000)) + 1) / (time.perf_counter() - t0))
    for name, r in rates.items():
        print(
            f"  batch, {name} sensors, N = {n:,}, 1 kHz: median {statistics.median(r):.3g}"
            f" / best {max(r):.3g} vehicle-steps/s"
            + ("   (target >= 4e6)" if name == "default" else "")
        )


if __name__ == "__main__":
    main()
