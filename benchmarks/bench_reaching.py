"""Benchmarks of the reaching-law toolkit (run by `make bench`; never asserted in tests).

Prints the median wall time of each operation over repeated runs, with the
machine it ran on.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

from agvsmc.studies import run_experiment
from agvsmc.laws import DoublePowerLaw, ImprovedLaw, QuickPowerLaw, improved_rate


def median_time(fn, *, repeat: int, number: int) -> float:
    """Median over ``repeat`` runs of the mean time of ``number`` calls, in seconds."""
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number)
    return statistics.median(runs)


def main() -> None:
    law = ImprovedLaw()
    args = law.kernel_args
    s = np.linspace(-1e3, 1e3, 100_000)
    grid = np.linspace(0.0, 7.0, 1501)
    rows = [
        (
            "improved_rate kernel, one float",
            median_time(lambda: improved_rate(0.7, *args), repeat=7, number=100_000),
            1e6,
            "us",
        ),
        (
            "ImprovedLaw.rate, one float",
            median_time(lambda: law.rate(0.7), repeat=7, number=20_000),
            1e6,
            "us",
        ),
        (
            "ImprovedLaw.rate, 1e5 array",
            median_time(lambda: law.rate(s), repeat=5, number=1),
            1e3,
            "ms",
        ),
        (
            "QuickPowerLaw.reaching_time (closed form)",
            median_time(lambda: QuickPowerLaw().reaching_time(10.0), repeat=7, number=2000),
            1e6,
            "us",
        ),
        (
            "DoublePowerLaw.reaching_time (quadrature)",
            median_time(lambda: DoublePowerLaw().reaching_time(10.0), repeat=7, number=50),
            1e3,
            "ms",
        ),
        (
            "ImprovedLaw.reaching_time (quadrature)",
            median_time(lambda: law.reaching_time(10.0), repeat=7, number=50),
            1e3,
            "ms",
        ),
        (
            "ImprovedLaw.solve, 1501-point grid (ODE)",
            median_time(lambda: law.solve(10.0, grid), repeat=5, number=3),
            1e3,
            "ms",
        ),
        (
            "experiment fig4 (no file output)",
            median_time(lambda: run_experiment("fig4"), repeat=3, number=1),
            1e3,
            "ms",
        ),
    ]
    print(
        f"agvsmc reaching-law benchmarks on {platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, numpy {np.__version__}"
    )
    for label, seconds, scale, unit in rows:
        print(f"  {label:<45s} {seconds * scale:10.2f} {unit}")


if __name__ == "__main__":
    main()
