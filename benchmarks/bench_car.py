"""Milliseconds per update of the car's three agents (RAAC, D4PG, WCPG as ``car.run`` trains them), and a run's cost.

    python benchmarks/bench_car.py            # 5 blocks of 400 updates per agent
    python benchmarks/bench_car.py --quick    # 5 blocks of 40
    python benchmarks/bench_car.py --population 5   # the population column for 5 seeds (default 3)

``python -m tinyoraac.car`` spends almost all of its time in ``agent.update`` (two per environment step, 30,000
per run) and the n-step ``ReplayBuffer.sample`` before each. This prints the median time of each over repeated
blocks on one BLAS thread, the projected seconds of one run's updates, and the machine's load average (another
job on these shared 2-core machines slows every figure: compare figures from one run, and runs of this script
on two versions of the code back to back). The last two columns are for a ``population`` of P seeds trained as
one (``car.CarConfig.population``): milliseconds per update *per agent*, and the speed-up over P separate
updates measured in the same run.
"""
from __future__ import annotations

import argparse
import os
import time

from tinyoraac.lib import process

process.start()  # one BLAS thread, glibc keeps freed memory: as the command does, before NumPy is imported

import numpy as np  # noqa: E402

from tinyoraac.envs import car as car_env  # noqa: E402
from tinyoraac.experiments import car  # noqa: E402
from tinyoraac.training import online, population  # noqa: E402
from tinyoraac.training.replay import ReplayBuffer  # noqa: E402


def filled_buffer(rc: online.OnlineConfig, steps: int, rng) -> ReplayBuffer:
    """A replay buffer as the recipe fills it: prefix episodes of the car with random throttles."""
    env, buf = car_env.make(), ReplayBuffer(2, 1, rc.buffer_size, rc.n_step, rc.agent.gamma)
    obs, _ = env.reset(seed=0)
    plen, n = car.drive_to_random_speed(rng)[1], 0
    for _ in range(steps):
        a = np.clip(rng.normal(0.5, 0.5, 1), -1, 1).astype(np.float32)
        obs2, r, term, trunc, _ = env.step(a)
        n += 1
        end = term or trunc or n >= plen + rc.explore_len
        buf.add(obs, a, r, obs2, float(term), n > plen, end)
        obs = obs2
        if end:
            (obs, _), plen, n = env.reset(), car.drive_to_random_speed(rng)[1], 0
    return buf


def median_ms(fn, iters: int, blocks: int = 5) -> float:
    fn()
    times = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(iters):
            fn()
        times.append((time.perf_counter() - t0) / iters)
    return 1000 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer updates per block")
    ap.add_argument("--population", type=int, default=3, metavar="P", help="seeds of the population columns")
    args = ap.parse_args()
    P = args.population
    iters = 40 if args.quick else 400
    cfg = car.CarConfig()
    print(f"car agents at car.RECIPE (B={car.batch_size()}, n-step {car.RECIPE['n_step']}); median of 5 blocks "
          f"of {iters}; BLAS threads: {os.environ.get('OPENBLAS_NUM_THREADS')}; load average before: "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"{'agent':<6} {'update ms':>9} {'sample ms':>9} {'run s':>7} {f'pop{P} ms/agent':>15} {'speed-up':>8}   "
          f"(run: {cfg.env_steps - cfg.warmup} steps × {car.RECIPE['updates_per_step']} × (update + sample))")
    for algo in cfg.algos:
        rc = cfg.run_config(algo, 0)
        rng = np.random.default_rng(0)
        agent, B = car.agent_of(rc), rc.agent.batch_size
        state = agent.init(rc.agent, 2, 1, np.float32(-1), np.float32(1), rng, car.S_MEAN, car.S_STD)
        buf = filled_buffer(rc, 5000, rng)
        batches = [buf.sample(rng, B, state.s_mean, state.s_std) for _ in range(16)]
        i = iter(range(10 ** 9))
        up = median_ms(lambda: agent.update(state, batches[next(i) % 16], rng), iters)
        sa = median_ms(lambda: buf.sample(rng, B, state.s_mean, state.s_std), iters)
        states = [agent.init(rc.agent, 2, 1, np.float32(-1), np.float32(1), np.random.default_rng(s),
                              car.S_MEAN, car.S_STD) for s in range(P)]
        pop, rngs = population.stack(states), [np.random.default_rng(s) for s in range(P)]
        j = iter(range(10 ** 9))
        up_pop = median_ms(lambda: population.update(agent, pop, states, [batches[(next(j) + s) % 16]
                                                                           for s in range(P)], rngs), iters) / P
        n = (cfg.env_steps - cfg.warmup) * rc.updates_per_step
        print(f"{algo:<6} {up:>9.2f} {sa:>9.3f} {n * (up + sa) / 1000:>7.0f} {up_pop:>15.2f} {up / up_pop:>8.2f}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
