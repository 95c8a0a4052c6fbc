"""Benchmark of sweeps on Dask (run by `make bench`; reported, never asserted).

The same sweep (4 cells of 1,000 vehicles, the sine at 1 kHz for 10 s, +-20 % on every
parameter and a 0.1 N m load: 4e7 vehicle-steps) run

* in one process by the batch engine on both cores (``montecarlo`` per cell, two threads),
* on a LocalCluster of 1 worker process and of 2 worker processes, one compute thread
  each (``agvsmc sweep``'s default), the Parquet files written as in a real sweep.

After a warm-up run (the workers load the compiled engine), five rounds each run the three
in turn, so that the machine's drift hits them alike. Printed: the median and best
vehicle-steps per second, and the medians of the rounds' ratios the issue asks for
(2 workers / 1 worker >= 1.6, 2 workers / one process >= 0.8).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
import statistics
import tempfile
import time

from agvsmc.sim import montecarlo
from agvsmc.studies.cluster import Cluster
from agvsmc.studies.studyfile import parse_study
from agvsmc.studies.sweep import run_sweep

STUDY = {
    "base": {
        "reference": {"name": "sine"},
        "rate_hz": 1000.0,
        "duration": 10.0,
        "uncertainty": {
            "rel": {p: 0.2 for p in ("r", "l", "J", "M", "m", "J_z", "k_T", "k_R", "k_e")}
        },
        "disturbance": {"kind": "constant", "amplitude": 0.1},
    },
    "sweep": {"runs": 1000, "seed": 1, "chunk": 250, "grid": {"gains.kx": [0.5, 1.0, 2.0, 4.0]}},
}
ROUNDS = 5


def steps(study) -> int:
    return sum(c.config.runs * (c.config.samples + 1) for c in study.cells())


def in_process(study) -> float:
    """One run of every cell by the batch engine in this process on two threads, s."""
    t0 = time.perf_counter()
    for cell in study.cells():
        montecarlo(cell.config, threads=2)
    return time.perf_counter() - t0


def on_cluster(study, cluster) -> float:
    """One sweep on ``cluster``, its files written to a temporary directory, s."""
    out = tempfile.mkdtemp(prefix="agvsmc-bench-sweep-")
    try:
        t0 = time.perf_counter()
        run_sweep(study, out, cluster=cluster)
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    study = parse_study(STUDY, name="bench")
    total = steps(study)
    print(
        f"sweep benchmark: {len(study.cells())} cells x {study.sweep.runs} vehicles, "
        f"{total:.3g} vehicle-steps, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.2f} at the start; {ROUNDS} rounds, each running the three "
        f"in turn (the machine's drift hits them alike)"
    )
    montecarlo(replace(study.cells()[0].config, runs=1))  # load the engine here
    rates = {
        "one process, 2 threads": [],
        "LocalCluster, 1 worker": [],
        "LocalCluster, 2 workers": [],
    }
    with Cluster(workers=1) as one, Cluster(workers=2) as two:
        on_cluster(study, one), on_cluster(study, two)  # warm-up: the workers load it
        for _ in range(ROUNDS):
            rates["one process, 2 threads"].append(total / in_process(study))
            rates["LocalCluster, 1 worker"].append(total / on_cluster(study, one))
            rates["LocalCluster, 2 workers"].append(total / on_cluster(study, two))
    for name, r in rates.items():
        print(
            f"  {name:26s} {statistics.median(r):.3g} / {max(r):.3g} vehicle-steps/s "
            f"(median / best)"
        )
    two_r, one_r, here = (
        rates[k]
        for k in ("LocalCluster, 2 workers", "LocalCluster, 1 worker", "one process, 2 threads")
    )
    scale = statistics.median(a / b for a, b in zip(two_r, one_r))
    cost = statistics.median(a / b for a, b in zip(two_r, here))
    print(f"  2 workers / 1 worker, median of the rounds' ratios:      {scale:.2f} (target >= 1.6)")
    print(f"  2 workers / one process, median of the rounds' ratios:   {cost:.2f} (target >= 0.8)")


if __name__ == "__main__":
    main()
