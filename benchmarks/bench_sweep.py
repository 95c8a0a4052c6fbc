"""Benchmark of sweeps on Dask (run by `make bench`; reported, never asserted).

The same sweep (4 cells of 1,000 vehicles, the sine at 1 kHz for 10 s, +-20 % on every
parameter and a 0.1 N m load: 4e7 vehicle-steps) run

* in one process by the batch engine on both cores (``montecarlo`` per cell, two threads),
* on a LocalCluster of 1 worker process and of 2 worker processes, one compute thread
  each (``agvsmc sweep``'s default), the Parquet files written as in a real sweep.

Each is timed 3 times after a warm-up run (the workers have loaded the compiled engine);
the median and the best are printed, in vehicle-steps per second, with the ratios the
issue asks for (2 workers / 1 worker >= 1.6, 2 workers / one process >= 0.8).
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
    "base": {"reference": {"name": "sine"}, "rate_hz": 1000.0, "duration": 10.0,
             "uncertainty": {"rel": {p: 0.2 for p in ("r", "l", "J", "M", "m", "J_z", "k_T",
                                                      "k_R", "k_e")}},
             "disturbance": {"kind": "constant", "amplitude": 0.1}},
    "sweep": {"runs": 1000, "seed": 1, "chunk": 250,
              "grid": {"gains.kx": [0.5, 1.0, 2.0, 4.0]}},
}
REPEAT = 3


def steps(study) -> int:
    cells = study.cells()
    return sum(c.config.runs * (c.config.samples + 1) for c in cells)


def in_process(study) -> list[float]:
    cells = study.cells()
    montecarlo(replace(cells[0].config, runs=1))  # load the engine
    rates = []
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        for cell in cells:
            montecarlo(cell.config, threads=2)
        rates.append(steps(study) / (time.perf_counter() - t0))
    return rates


def on_cluster(study, workers: int) -> list[float]:
    rates = []
    with Cluster(workers=workers) as cluster:
        for j in range(REPEAT + 1):
            out = tempfile.mkdtemp(prefix="agvsmc-bench-sweep-")
            try:
                t0 = time.perf_counter()
                run_sweep(study, out, cluster=cluster)
                wall = time.perf_counter() - t0
            finally:
                shutil.rmtree(out, ignore_errors=True)
            if j:  # the first run is the warm-up (the workers load the engine)
                rates.append(steps(study) / wall)
    return rates


def main() -> None:
    study = parse_study(STUDY, name="bench")
    print(f"sweep benchmark: {len(study.cells())} cells x {study.sweep.runs} vehicles, "
          f"{steps(study):.3g} vehicle-steps, {os.cpu_count()} cores, "
          f"median and best of {REPEAT}")
    results = {"one process, 2 threads": in_process(study),
               "LocalCluster, 1 worker": on_cluster(study, 1),
               "LocalCluster, 2 workers": on_cluster(study, 2)}
    med = {k: statistics.median(v) for k, v in results.items()}
    for name, rates in results.items():
        print(f"  {name:26s} {med[name]:.3g} / {max(rates):.3g} vehicle-steps/s")
    two, one = med["LocalCluster, 2 workers"], med["LocalCluster, 1 worker"]
    print(f"  2 workers / 1 worker:      {two / one:.2f} (target >= 1.6)")
    print(f"  2 workers / one process:   {two / med['one process, 2 threads']:.2f} "
          f"(target >= 0.8)")


if __name__ == "__main__":
    main()
