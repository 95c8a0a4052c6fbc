"""Benchmarks of the batch engine (run by `make bench`; reported, never asserted).

* throughput in vehicle-steps per second (vehicles x controller samples / wall time) of
  the compiled kernel for N = 1, 1,000, 10,000, 100,000 (plain discrete design, 1 kHz,
  sine, 20 % parameter uncertainty, constant load; these vehicles lose the path, see the
  robustness report, which does not change the cost of a step), against the project's
  single-run pure-Python path, once with noise (random draws cost), and every design
  in turn (plain and robust, interleaved round by round: the machine's drift hits all alike);
* first-ever compile time (fresh cache, separate process) and the warm cold start of
  `agvsmc simulate` (one 20 s run at 1 kHz, whole process, median of 3);
* the plant effects on (a delay inside the hold, overruns, friction with stiction), and
  every plant effect (slip, the battery, PWM and the drivers' limits besides);
* a waypoint route (warehouse-loop) in the batch engine, and the time to build a
  1,000-waypoint route;
* peak memory (max RSS) of a process running N = 100,000 vehicles.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from agvsmc import make_trajectory, simulate
from agvsmc.paths import from_waypoints
from agvsmc.plant import PlantEffects, VehicleParams
from agvsmc.plant.effects import Battery, Friction
from agvsmc.plant.slip import Slip
from agvsmc.sim import Disturbance, Noise, Uncertainty, run_montecarlo

REF = make_trajectory("sine")
SPEC = dict(uncertainty=Uncertainty(0.2), disturbance=Disturbance("constant", 0.1), seed=1)
NOISY = dict(SPEC, noise=Noise(voltage=0.05), disturbance=Disturbance("random", 0.1))


def throughput(
    n_vehicles: int,
    duration: float,
    spec: dict = SPEC,
    repeat: int = 3,
    controller: str = "discrete-nominal",
) -> tuple[float, float]:
    """(median, best) over ``repeat`` runs, vehicle-steps per second."""
    run_montecarlo(REF, runs=1, duration=0.01, controller=controller, **spec)  # load it
    rates = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run_montecarlo(REF, runs=n_vehicles, duration=duration, controller=controller, **spec)
        wall = time.perf_counter() - t0
        rates.append(n_vehicles * (int(round(duration * 1000)) + 1) / wall)
    return statistics.median(rates), max(rates)


DESIGNS = (
    "discrete-nominal",
    "discrete",
    "continuous-switching",
    "continuous-boundary",
    "continuous-eso",
)


def compare_designs(names, n_vehicles: int, duration: float, rounds: int = 5) -> dict:
    """Per design ``(median, best, median ratio to names[0])`` of the throughput, the designs
    run in turn within each round so that the machine's drift hits them alike."""
    for name in names:
        run_montecarlo(REF, runs=1, duration=0.01, controller=name, **SPEC)  # load it
    rates = {name: [] for name in names}
    for _ in range(rounds):
        for name in names:
            t0 = time.perf_counter()
            run_montecarlo(REF, runs=n_vehicles, duration=duration, controller=name, **SPEC)
            rates[name].append(
                n_vehicles * (int(round(duration * 1000)) + 1) / (time.perf_counter() - t0)
            )
    base = rates[names[0]]
    return {
        name: (statistics.median(r), max(r), statistics.median(a / b for a, b in zip(r, base)))
        for name, r in rates.items()
    }


def subprocess_seconds(code: str, env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    return time.perf_counter() - t0


def main() -> None:
    print(
        f"agvsmc batch benchmarks on {platform.machine()}, {os.cpu_count()} cores "
        f"({os.cpu_count()} worker threads), Python {platform.python_version()}, "
        f"numba {numba.__version__}"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, AGVSMC_CACHE_DIR=cache)
        first = subprocess_seconds(
            "from agvsmc.sim import run_montecarlo; from agvsmc import make_trajectory;"
            "run_montecarlo(make_trajectory('sine'), runs=1, duration=0.01)",
            env,
        )
    print(f"  first-ever compile (fresh cache, whole process): {first:.1f} s")
    t0 = time.perf_counter()
    simulate(REF, duration=20.0)
    single = 20_001 / (time.perf_counter() - t0)
    print(f"  single-run pure-Python path: {single:.3g} vehicle-steps/s")
    print("  throughput, vehicle-steps/s (median / best of 3), plain discrete design:")
    for n_vehicles, duration in ((1, 20.0), (1000, 20.0), (10_000, 5.0), (100_000, 0.5)):
        med, best = throughput(n_vehicles, duration)
        print(
            f"    N = {n_vehicles:>7d}, {duration:4.1f} s at 1 kHz: {med:.3g} / {best:.3g} "
            f"({med / single:.0f}x the single-run path)"
        )
    med, best = throughput(10_000, 5.0, NOISY)
    print(
        f"    N =   10000,  5.0 s at 1 kHz, voltage noise and a random load: {med:.3g} / {best:.3g}"
    )
    print(
        "  each design, N = 10000, 5.0 s at 1 kHz, interleaved (one run of each per round, "
        "5 rounds;\n  target >= 1e7 plain, >= 8e6 robust): median / best, and the median "
        "per-round ratio to the plain design"
    )
    for name, (med, best, ratio) in compare_designs(DESIGNS, 10_000, 5.0).items():
        print(f"    {name:<22s} {med:.3g} / {best:.3g}   x{ratio:.2f}")
    effects = PlantEffects(
        delay=1.5, overrun=0.01, friction=Friction(coulomb=1.2, viscous=0.05, static=1.5)
    )
    for name in ("discrete-nominal", "discrete"):
        med, best = throughput(10_000, 5.0, dict(SPEC, effects=effects), controller=name)
        print(
            f"  plant effects on (delay 1.5 samples, 1 % overruns, friction with stiction), "
            f"{name}, N = 10000, 5.0 s at 1 kHz (target >= 5e6): {med:.3g} / {best:.3g}"
        )
    every = PlantEffects(
        delay=1.5,
        overrun=0.01,
        friction=Friction(coulomb=1.2, viscous=0.05, static=1.5),
        slip=Slip(mu=0.6),
        battery=Battery(resistance=0.1),
        pwm_bits=10,
    )
    limited = VehicleParams(current_max=8.0, speed_max=30.0)
    for name in ("discrete-nominal", "discrete"):
        med, best = throughput(
            10_000, 5.0, dict(SPEC, effects=every, vehicle=limited), controller=name
        )
        print(
            f"  every plant effect (those three, wheel slip mu 0.6 in 0.1 ms sub-steps, a "
            f"0.1 ohm battery, 10-bit PWM, 8 A and 30 rad/s drivers), {name}, N = 10000, "
            f"5.0 s at 1 kHz (target >= 5e6): {med:.3g} / {best:.3g}"
        )
    route = make_trajectory("warehouse-loop")
    rates = []
    for _ in range(3):
        t0 = time.perf_counter()
        run_montecarlo(route, runs=10_000, duration=5.0, **SPEC)
        rates.append(10_000 * 5001 / (time.perf_counter() - t0))
    print(
        f"  waypoint route (warehouse-loop), N = 10000, 5.0 s at 1 kHz, robust discrete "
        f"(target >= 7e6): {statistics.median(rates):.3g} / {max(rates):.3g}"
    )
    rng = np.random.default_rng(0)
    heading = np.cumsum(rng.uniform(-1.5, 1.5, 999))
    steps = rng.uniform(1.0, 5.0, 999)[:, None] * np.c_[np.cos(heading), np.sin(heading)]
    points = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    builds = []
    for _ in range(3):
        t0 = time.perf_counter()
        from_waypoints(points)
        builds.append(time.perf_counter() - t0)
    print(f"  building a 1,000-waypoint route (target <= 1 s): {statistics.median(builds):.3f} s")
    with tempfile.TemporaryDirectory() as out:
        starts = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(
                [
                    os.path.join(os.path.dirname(sys.executable), "agvsmc"),
                    "simulate",
                    "--trajectory",
                    "sine",
                    "--out",
                    out,
                ],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            starts.append(time.perf_counter() - t0)
    print(
        f"  cold start of `agvsmc simulate` (20 s at 1 kHz, whole process, median of 3): "
        f"{statistics.median(starts):.2f} s"
    )
    # a process of its own that only loads the kernel first: a compile would count otherwise
    subprocess_seconds(
        "from agvsmc.sim import run_montecarlo; from agvsmc import "
        "make_trajectory; run_montecarlo(make_trajectory('sine'), runs=1, "
        "duration=0.01)"
    )
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import resource\n"
            "from agvsmc.sim import run_montecarlo\n"
            "from agvsmc import make_trajectory\n"
            "run_montecarlo(make_trajectory('sine'), runs=100_000, duration=0.2)\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    print(
        f"  peak memory, N = 100,000 vehicles: {int(out.stdout.split()[-1]) / 1024:.0f} MB "
        "(max RSS of the whole process)"
    )


if __name__ == "__main__":
    main()
