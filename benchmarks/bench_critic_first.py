"""The sweep's shared critic-first phase (tinyoraac/experiments/critic_first.py): CPU seconds with and without it.

    python benchmarks/bench_critic_first.py                                  # 2,000 steps, 1,000 critic-first
    python benchmarks/bench_critic_first.py --steps 12000 --critic-first 6000 --set lr_critic=0.003 --set lam=0.1

Runs ``table.sweep`` of the rows O-RAAC_0.1 and O-D4PG on ``--dataset`` for ``--seeds`` at the recipe given
(evaluations every steps / 20 after the phase, 20 and 100 episodes, as the default sweep), in this process on one
BLAS thread, once with each run's phase its own (``share_critic_first=False``) and once with the phase trained
once per seed and forked; prints the CPU seconds of each (``time.process_time``), their ratio, and whether the
two sweeps wrote the same table. The default recipe is the docs' critic-first recipe at a sixth of its length
(same proportions: half the updates critic-first). Another job on these shared machines slows both: compare the
figures of one run.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from tinyoraac.lib import process

process.start()  # one BLAS thread, glibc keeps freed memory: as the commands do, before NumPy is imported

from tinyoraac import data, oraac  # noqa: E402
from tinyoraac.experiments import offline, table  # noqa: E402
from tinyoraac.lib import cli  # noqa: E402

ROWS = ["O-RAAC_0.1", "O-D4PG"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="hopper-medium")
    ap.add_argument("--seeds", type=int, nargs="+", default=[3])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--critic-first", type=int, default=1000)
    ap.add_argument("--set", action="append", default=["lr_critic=0.003", "lam=0.1"], metavar="KEY=VALUE",
                    help="further agent settings (default: the recipe's lr_critic=0.003 lam=0.1)")
    a = ap.parse_args()
    settings = {"steps": a.steps, "critic_first": a.critic_first, "eval_start": a.critic_first,
                **cli.settings(a.set, oraac.Config)}
    data.load(a.dataset)                          # made (once) before the clock starts
    print(f"table.sweep of {', '.join(ROWS)} on {a.dataset}, seeds {a.seeds}, settings {settings}; BLAS threads: "
          f"{os.environ.get('OPENBLAS_NUM_THREADS')}; load average before: {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} cores")
    cpu = {}
    with tempfile.TemporaryDirectory() as d:
        jobs = {share: table.make_jobs([a.dataset], ROWS, a.seeds, Path(d) / f"share{share}",
                                       template=offline.OfflineConfig(dataset=a.dataset), settings=settings)
                for share in (False, True)}
        for share in (False, True):
            t0, w0 = time.process_time(), time.time()
            table.sweep(jobs[share], workers=1, log=lambda *_: None, population=False, share_critic_first=share)
            cpu[share] = time.process_time() - t0
            print(f"  {'shared phase' if share else 'each its own':<13} {cpu[share]:8.0f} CPU s "
                  f"{time.time() - w0:8.0f} s wall", flush=True)
        same = table.collect(jobs[False]) == table.collect(jobs[True])
    print(f"  ratio {cpu[False] / cpu[True]:.2f} (each its own / shared); the same table both ways: {same}; "
          f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
