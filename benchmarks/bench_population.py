"""Table 1's seeds as populations: milliseconds per update, alone against in a population, and the sweep's CPU time.

    python benchmarks/bench_population.py                  # O-RAAC_0.1 and O-D4PG, 5 seeds, B = 256 and 128
    python benchmarks/bench_population.py --seeds 3 --batch 256
    python benchmarks/bench_population.py --sweep 600      # also a sweep of the two rows at 600 steps, both ways
    python benchmarks/bench_population.py --batch 256 128 --merge 0 16   # what the paper's critic merge would buy

Per update: P agents of a row (the CPU preset at HalfCheetah's dimensions, S = 17, A = 6, on random data), updated
one after the other (``alone``) and as one population (``population.update``), in turns, median CPU time of blocks
on one BLAS thread;
``--merge`` sets the critic's merge width n (0: d wide, the CPU preset with which Table 1 was made; 16: the
paper's), to measure what a cheaper critic would buy; the last columns are the population's cost of copying its arrays before each update (what lets a diverged seed be
undone, ``population.Lockstep``) and whether every seed ended bit for bit as alone. ``--sweep STEPS``
runs ``table.sweep`` of the two rows on ``--dataset`` with ``--seeds`` seeds at STEPS steps (evaluations every
STEPS/20, 20 and 100 episodes, as the default sweep), once with every seed alone and once with populations, in
this process, and prints the CPU seconds of each (``time.process_time``). Another job on these shared 2-core
machines slows every figure: compare figures of one run.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from tinyoraac.lib import process

process.start()  # one BLAS thread, glibc keeps freed memory: as the commands do, before NumPy is imported

import numpy as np  # noqa: E402

from tinyoraac import data, nn  # noqa: E402
from tinyoraac.experiments import offline, table  # noqa: E402
from tinyoraac.training import checkpoint, population  # noqa: E402

ROWS = ("O-RAAC_0.1", "O-D4PG")
S, A, N = 17, 6, 20_000          # HalfCheetah's state and action dimensions; transitions of the random data


def agents(row: str, seeds: int, batch: int, merge: int = 0):
    """(agent, [config per seed]) of a Table 1 row at the CPU preset, batch size ``batch`` and critic merge width
    ``merge`` (0: d wide)."""
    settings = {"batch_size": batch, "critic_merge": merge or None}
    row_settings = table.ROWS[row].get("settings", {})
    cfgs = [offline.OfflineConfig(dataset="halfcheetah-medium", seed=s, algo=table.ROWS[row]["algo"],
                                  settings={**row_settings, **settings}) for s in range(seeds)]
    return offline.ALGORITHMS[cfgs[0].algo].agent, [c.agent for c in cfgs]


def timed(fns, iters: int, blocks: int) -> list:
    """Median CPU milliseconds (``time.process_time``, which another job on the core disturbs less than the clock)
    of one call of each of ``fns``, over ``blocks`` rounds of ``iters`` calls each, the functions taking turns."""
    times = [[] for _ in fns]
    for fn in fns:
        fn()
    for _ in range(blocks):
        for fn, ts in zip(fns, times):
            t0 = time.process_time()
            for _ in range(iters):
                fn()
            ts.append((time.process_time() - t0) / iters)
    return [1000 * float(np.median(ts)) for ts in times]


def per_update(row: str, seeds: int, batch: int, iters: int, blocks: int, merge: int = 0) -> str:
    agent, cfgs = agents(row, seeds, batch, merge)
    rng, f32 = np.random.default_rng(0), np.float32
    ds = {"s": rng.standard_normal((N, S)).astype(f32), "a": np.tanh(rng.standard_normal((N, A))).astype(f32),
          "r": rng.standard_normal(N).astype(f32), "s2": rng.standard_normal((N, S)).astype(f32),
          "d": (rng.random(N) < 0.01).astype(f32)}

    def fresh():     # each seed's agent and generator, as a run alone starts
        return [(agent.init(c, S, A, -1.0, 1.0, g), g) for c, g in ((c, np.random.default_rng(c.seed)) for c in cfgs)]

    def batch_of(g):
        idx = g.integers(0, N, batch)
        return {k: v[idx] for k, v in ds.items()}

    solo = fresh()
    states, rngs = (list(x) for x in zip(*fresh()))
    pop = population.stack(states)
    snapshot = population.Snapshot(pop)
    alone, together, copy = (t / seeds for t in timed(
        [lambda: [agent.update(st, batch_of(g), g) for st, g in solo],
         lambda: population.update(agent, pop, states, [batch_of(g) for g in rngs], rngs),
         lambda: snapshot.take(pop, rngs)], iters, blocks))
    same = all(np.array_equal(x, y) for (a, _), b in zip(solo, states) for (_, x), (_, y) in
               zip(nn.tree_leaves(checkpoint.agent_tree(a)), nn.tree_leaves(checkpoint.agent_tree(b))))
    return (f"{row:<11} {merge or 'd':>5} {batch:>5} {seeds:>6} {alone:>10.2f} {together:>12.2f} {alone / together:>8.2f} "
            f"{copy:>12.3f} {str(same):>12}")


def sweep_cpu(dataset: str, seeds: int, steps: int, folder: Path) -> str:
    """CPU seconds of ``table.sweep`` of ROWS on ``dataset`` at ``steps`` steps: every seed alone, then populations."""
    data.load(dataset)   # made (once) before the clock starts
    out = []
    for name, together in (("alone", False), ("populations", True)):
        jobs = table.make_jobs([dataset], list(ROWS), seeds, folder / name, settings={"steps": steps})
        t0, w0 = time.process_time(), time.time()
        table.sweep(jobs, workers=1, log=lambda *_: None, population=together)
        out.append((name, time.process_time() - t0, time.time() - w0))
    (_, a, _), (_, b, _) = out
    lines = [f"  {name:<12} {cpu:8.0f} CPU s {wall:8.0f} s wall" for name, cpu, wall in out]
    same = table.collect(table.make_jobs([dataset], list(ROWS), seeds, folder / "alone", settings={"steps": steps})) == \
        table.collect(table.make_jobs([dataset], list(ROWS), seeds, folder / "populations",
                                     settings={"steps": steps}))
    return "\n".join(lines + [f"  ratio {a / b:.2f}; the same table both ways: {same}"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds of a row, the population's size")
    ap.add_argument("--batch", type=int, nargs="*", default=[256, 128], help="batch sizes (the sweep's: 256)")
    ap.add_argument("--iters", type=int, default=6, help="updates per block")
    ap.add_argument("--blocks", type=int, default=5, help="blocks (the median is printed)")
    ap.add_argument("--sweep", type=int, default=0, metavar="STEPS", help="also time the sweep at STEPS steps")
    ap.add_argument("--merge", type=int, nargs="*", default=[0],
                    help="critic merge widths (0: d wide, the sweep's; 16: the paper's)")
    ap.add_argument("--dataset", default="halfcheetah-medium", help="dataset of --sweep")
    ap.add_argument("--quick", action="store_true", help="2 updates per block, 3 blocks")
    a = ap.parse_args()
    if a.quick:
        a.iters, a.blocks = 2, 3
    print(f"Table 1's rows as populations, CPU preset, S={S} A={A}; CPU ms, median of {a.blocks} blocks of "
          f"{a.iters} updates; BLAS threads: {os.environ.get('OPENBLAS_NUM_THREADS')}; load average before: {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} cores")
    print(f"{'row':<11} {'merge':>5} {'B':>5} {'agents':>6} {'alone ms':>10} {'pop ms/agent':>12} {'speed-up':>8} "
          f"{'copy ms/agent':>12} {'bit for bit':>12}")
    for merge in a.merge:
        for batch in a.batch:
            for row in ROWS:
                print(per_update(row, a.seeds, batch, a.iters, a.blocks, merge), flush=True)
    if a.sweep:
        print(f"table.sweep of {', '.join(ROWS)} on {a.dataset}, {a.seeds} seeds, {a.sweep} steps, one process:")
        with tempfile.TemporaryDirectory() as d:
            print(sweep_cpu(a.dataset, a.seeds, a.sweep, Path(d)))
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
