"""Benchmarks of the Gymnasium environments (run by `make bench`; reported, never asserted).

* throughput of :class:`agvsmc.envs.AGVTrackingVectorEnv` in env-steps per second
  (sub-environments x steps / wall time of ``step`` calls, Python overhead included) at
  1,000 and 10,000 sub-environments, sine path at 100 Hz, 2,000 (at 10,000: 400) steps per
  run (at 1,000 one whole episode and the autoreset), median and best of 5 runs: with ``residual=False`` and random
  voltages (uniform in [-24, 24] V: the vehicles wander off and terminate, so autoresets are
  included) and with ``residual=True`` (the SMC plus a random correction of +-2.4 V, 10 % of u_max);
  target >= 1e6 env-steps/s at 1,000;
* the single environment (:class:`agvsmc.envs.AGVTrackingEnv`, Python) for comparison;
* the first-ever compile of the vector kernel (fresh cache, separate process).

The actions are drawn before the timing (a bank of 64 arrays, used in turn), so that the
numbers are the environment's cost, not the random generator's.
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

try:
    from agvsmc.envs import AGVTrackingEnv, AGVTrackingVectorEnv
except ImportError as exc:  # the optional extra is not installed
    print(f"agvsmc gym benchmarks skipped: {exc}")
    sys.exit(0)

STEPS = 2000
RUNS = 5


def vector_throughput(
    n_envs: int, residual: bool, scale: float, steps: int = STEPS
) -> tuple[float, float]:
    """(median, best) env-steps/s over :data:`RUNS` runs of ``steps`` steps."""
    env = AGVTrackingVectorEnv(n_envs, "sine", residual=residual)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    bank = [rng.uniform(-scale, scale, (n_envs, 2)) for _ in range(64)]
    env.step(bank[0])  # (loaded or compiled before the timing)
    rates = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        for k in range(steps):
            env.step(bank[k % 64])
        rates.append(n_envs * steps / (time.perf_counter() - t0))
    return statistics.median(rates), max(rates)


def single_throughput(residual: bool, steps: int = 2000) -> float:
    env = AGVTrackingEnv("sine", residual=residual)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-2.4, 2.4, (steps, 2))
    t0 = time.perf_counter()
    done = 0
    for k in range(steps):
        *_, terminated, truncated, _ = env.step(actions[k])
        done += 1
        if terminated or truncated:
            env.reset()
    return done / (time.perf_counter() - t0)


def first_compile() -> float:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, AGVSMC_CACHE_DIR=cache)
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-c",
                "import numpy as np\n"
                "from agvsmc.envs import AGVTrackingVectorEnv\n"
                "e = AGVTrackingVectorEnv(2, residual=True)\n"
                "e.reset(seed=0); e.step(np.zeros((2, 2)))\n",
            ],
            check=True,
            env=env,
        )
        return time.perf_counter() - t0


def main() -> None:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"agvsmc gym benchmarks on {platform.machine()}, {os.cpu_count()} cores (the "
        f"kernel runs on one), Python {platform.python_version()}, numba "
        f"{numba.__version__}; load average {load:.2f} at the start"
    )
    print(
        f"  first-ever compile of the vector kernel (fresh cache, whole process): "
        f"{first_compile():.1f} s"
    )
    print(
        f"  vector env, sine at 100 Hz, env-steps/s (median / best of {RUNS}; target >= 1e6 "
        f"at 1,000 envs):"
    )
    for n_envs, steps in ((1000, STEPS), (10_000, 400)):
        for residual, scale, what in (
            (False, 24.0, "voltages, random actions   "),
            (True, 2.4, "residual SMC, +-2.4 V random"),
        ):
            med, best = vector_throughput(n_envs, residual, scale, steps)
            print(f"    N = {n_envs:>6d}, {steps} steps, {what}: {med:.3g} / {best:.3g}")
    for residual in (False, True):
        print(
            f"  single env (Python), residual={residual}: {single_throughput(residual):.3g} steps/s"
        )


if __name__ == "__main__":
    main()
