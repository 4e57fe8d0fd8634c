"""Transitions per second when making a dataset (tinyoraac.data.make), with 1 and 2 rollout processes.

    python benchmarks/bench_data.py                  # hopper-medium and halfcheetah-medium, 40k transitions
    python benchmarks/bench_data.py --size 100000 --names walker2d-expert

The data is the same whatever the process count (2 shards, one seed each), so this times only the speed-up.
Rollouts are single-threaded MuJoCo + a (3..6 × 17) NumPy matmul per step: BLAS threads do not matter, but
the count is printed (OPENBLAS_NUM_THREADS etc.), and so is the load average: other jobs on a shared 2-core
machine slow the wall-clock figure; "per CPU-second" (transitions / CPU time of the workers) is not affected.
"""
from __future__ import annotations

import argparse
import os
import resource
import time


def blas_threads() -> str:
    keys = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    return ", ".join(f"{k}={os.environ.get(k, 'unset')}" for k in keys)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=40_000, help="transitions per dataset")
    p.add_argument("--names", nargs="+", default=["hopper-medium", "halfcheetah-medium"])
    p.add_argument("--quick", action="store_true", help="4,000 transitions per dataset (as make bench ARGS=--quick)")
    a = p.parse_args(argv)
    if a.quick:
        a.size = min(a.size, 4_000)
    from tinyoraac import data
    print(f"BLAS threads: {blas_threads()}; cores: {os.cpu_count()}; load average: {os.getloadavg()[0]:.2f}")
    print(f"{'dataset':20s} {'processes':>9s} {'seconds':>8s} {'transitions/s':>14s} {'per CPU-second':>15s}")
    for name in a.names:
        for workers in (1, 2):
            cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            ds = data.make(name, size=a.size, seed=0, workers=workers, verbose=False)
            dt = time.perf_counter() - t0
            cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the pool's workers, reaped when it closed
            cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
            n = len(ds["rewards"])
            print(f"{name:20s} {workers:9d} {dt:8.2f} {n / dt:14.0f} {n / max(cpu, 1e-9):15.0f}")


if __name__ == "__main__":
    main()
