"""Peak memory of `agvsmc simulate` against the length of the run (reported, never
asserted): the figure behind the comment of `agvsmc.sim.config.MAX_SAMPLES`.

Each size runs the command in a child process at 100 kHz (the sine, the default design),
writing its three files (the CSV in chunks) to a temporary directory; the child's peak
resident set comes from `os.wait4`. The cost per sample is the slope between the smallest
and the largest run.

    python benchmarks/bench_memory.py            # 1e5 and 1e6 samples (about 1 min)
    python benchmarks/bench_memory.py --full     # and MAX_SAMPLES (5e6: about 4 min)
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

from agvsmc.sim.config import MAX_SAMPLES

RATE = 100_000
RUN = "import sys; from agvsmc.cli import main; sys.exit(main(sys.argv[1:]))"


def measure(samples: int) -> tuple[float, float, int]:
    """``(seconds, peak MB, CSV bytes)`` of one ``simulate`` of ``samples`` samples."""
    out = tempfile.mkdtemp(prefix="agvsmc-bench-memory-")
    try:
        start = time.perf_counter()
        child = subprocess.Popen(
            [
                sys.executable,
                "-c",
                RUN,
                "simulate",
                "--trajectory",
                "sine",
                "--rate",
                str(RATE),
                "--duration",
                repr(samples / RATE),
                "--out",
                out,
                "--quiet",
            ]
        )
        _, status, usage = os.wait4(child.pid, 0)
        child.returncode = os.waitstatus_to_exitcode(status)
        seconds = time.perf_counter() - start
        if child.returncode != 0:
            raise SystemExit(f"simulate of {samples} samples exited {child.returncode}")
        return seconds, usage.ru_maxrss / 1024, os.path.getsize(os.path.join(out, "timeseries.csv"))
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="also MAX_SAMPLES samples")
    args = parser.parse_args()
    sizes = [100_000, 1_000_000] + ([MAX_SAMPLES] if args.full else [])
    measure(1000)  # the kernels compiled and cached before anything is timed
    rows = [(n, *measure(n)) for n in sizes]
    print(f"simulate at {RATE} Hz, {os.cpu_count()} cores")
    print(f"{'samples':>10} {'seconds':>8} {'peak MB':>8} {'CSV MB':>8}")
    for n, seconds, peak, csv in rows:
        print(f"{n:>10} {seconds:>8.1f} {peak:>8.0f} {csv / 1e6:>8.0f}")
    (n0, _, p0, _), (n1, _, p1, _) = rows[0], rows[-1]
    slope = (p1 - p0) * 1024 * 1024 / (n1 - n0)
    print(
        f"{slope:.0f} bytes per sample; at MAX_SAMPLES = {MAX_SAMPLES:g}: "
        f"{(p0 + slope * (MAX_SAMPLES - n0) / 1024 / 1024) / 1024:.2f} GB"
    )


if __name__ == "__main__":
    main()
