"""Where an O-RAAC update's time goes: CPU milliseconds per network step, Adam inside them, and the rest.

    python benchmarks/profile_oraac.py                         # the paired benchmark's three sizes
    python benchmarks/profile_oraac.py --sizes cpu --updates 80

For each size (the presets ``paper``, ``authors-hopper``, ``cpu`` of ``oraac.Config``, on a Hopper-shaped
problem, S = 11, A = 3) it prints the CPU time of one update split into the VAE step (its loss, gradient and Adam
step), the critic step, the actor step, Adam's share of those three, and the rest (the Bellman target: the
target actor on the VAE's b at s', the target critic; the actor's b at s; Polyak averaging). Each size runs
twice, in fresh subprocesses: with glibc's default allocator settings and with those the commands set
(``lib/process.py``: freed memory kept, no page faults on large temporaries). It also times one Adam step on a
VAE-sized network (1.2M weights) as the agents' ``ChunkedAdam`` does it (``lib/chunked_adam.py``: leaf by leaf, in
chunks), as the plain ``nn.Adam`` does it (leaf by leaf, whole leaves) and as one pass over the
whole concatenated gradient (the way it was done before: three network-sized temporaries per step).
CPU time (``time.process_time``) is less sensitive than wall time to another job on a shared machine;
compare figures from one run.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from tinyoraac.lib.process import BLAS_THREAD_VARS, keep_freed_memory  # NumPy-free


def worker(size: str, updates: int, malloc: bool) -> dict:
    if malloc:
        keep_freed_memory()
    import numpy as np
    from tinyoraac import oraac
    from tinyoraac.lib.chunked_adam import ChunkedAdam
    from tinyoraac.training import loop
    cfg = oraac.Config.preset(size)
    S, A, T = 11, 3, 20_000
    rng = np.random.default_rng(0)
    data = {"observations": rng.normal(size=(T, S)).astype("f4"), "actions": rng.uniform(-1, 1, (T, A)).astype("f4"),
            "rewards": rng.normal(size=T).astype("f4"), "next_observations": rng.normal(size=(T, S)).astype("f4"),
            "terminals": np.zeros(T, bool)}
    state = oraac.init(cfg, S, A, -1.0, 1.0, rng)
    get = loop.batches_from(data, state)
    batches = [get(rng.integers(0, T, cfg.batch_size)) for _ in range(8)]
    acc: dict = {}
    real_step, real_adam = oraac.step, ChunkedAdam.step

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t = time.process_time()
            out = fn(*args, **kwargs)
            k = key(args)
            acc[k] = acc.get(k, 0.0) + time.process_time() - t
            return out
        return wrapper
    oraac.step = timed(real_step, lambda args: args[1])            # step(state, name, ...): per network
    ChunkedAdam.step = timed(real_adam, lambda args: "adam")
    try:
        for i in range(5):
            oraac.update(state, batches[i % 8], rng)
        acc.clear()
        t = time.process_time()
        for i in range(updates):
            oraac.update(state, batches[i % 8], rng)
        total = time.process_time() - t
    finally:
        oraac.step, ChunkedAdam.step = real_step, real_adam
    out = {k: 1000 * v / updates for k, v in acc.items()}
    out["total"] = 1000 * total / updates
    out["rest"] = out["total"] - sum(out.get(k, 0.0) for k in ("vae", "critic", "actor"))
    return out


def adam_worker(malloc: bool) -> dict:
    """One Adam step on a VAE-sized network: ChunkedAdam and nn.Adam against the whole-vector step (same numbers)."""
    if malloc:
        keep_freed_memory()
    import numpy as np
    from tinyoraac import nn
    from tinyoraac.lib.chunked_adam import ChunkedAdam
    rng = np.random.default_rng(0)
    shapes = [(14, 750), (750,), (750, 750), (750,), (750, 6), (6,), (14, 750), (750,), (750, 750), (750,),
              (750, 3), (3,)]
    params = {f"l{i}": rng.normal(size=s).astype(np.float32) for i, s in enumerate(shapes)}
    grads = {k: rng.normal(size=v.shape).astype(np.float32) for k, v in params.items()}
    opt, plain, old = ChunkedAdam(params, 1e-3), nn.Adam(params, 1e-3), ChunkedAdam(params, 1e-3)

    def whole_vector(opt=old):    # the step before: one concatenated gradient, network-sized temporaries
        g = np.concatenate([np.ravel(x) for _, x in nn.tree_leaves(grads)])
        assert np.isfinite(g).all()
        opt.t += 1
        lr_t = np.float32(opt.lr * np.sqrt(1.0 - opt.b2 ** opt.t) / (1.0 - opt.b1 ** opt.t))
        eps_t = np.float32(opt.eps * np.sqrt(1.0 - opt.b2 ** opt.t))
        opt._m *= opt.b1
        opt._m += (1.0 - opt.b1) * g
        opt._v *= opt.b2
        opt._v += (1.0 - opt.b2) * (g * g)
        delta = lr_t * opt._m / (np.sqrt(opt._v) + eps_t)
        i = 0
        for _, p in nn.tree_leaves(params):
            p -= delta[i:i + p.size].reshape(p.shape)
            i += p.size
    runs = {"ChunkedAdam": lambda: opt.step(params, grads), "nn.Adam": lambda: plain.step(params, grads),
            "whole vector": whole_vector}
    times: dict = {k: [] for k in runs}
    for _ in range(7):
        for k, f in runs.items():
            t = time.process_time()
            for _ in range(10):
                f()
            times[k].append(100 * (time.process_time() - t))
    return {k: sorted(v)[len(v) // 2] for k, v in times.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", nargs="*", default=["paper", "authors-hopper", "cpu"])
    p.add_argument("--updates", type=int, default=40)
    p.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker:
        size, updates, malloc = a.worker
        res = adam_worker(malloc == "1") if size == "adam" else worker(size, int(updates), malloc == "1")
        print(json.dumps(res))
        return
    env = {**os.environ, **{v: os.environ.get(v, "1") for v in BLAS_THREAD_VARS}}
    print(f"BLAS threads: {env['OPENBLAS_NUM_THREADS']}, load average {os.getloadavg()[0]:.1f}; CPU ms per update")
    print(f"{'size':15s} {'malloc':8s} " + " ".join(f"{c:>6s}" for c in ("total", "VAE", "critic", "actor", "(Adam)",
                                                                         "rest")))
    for size in a.sizes + ["adam"]:
        for malloc in ("0", "1"):
            out = subprocess.run([sys.executable, __file__, "--worker", size, str(a.updates), malloc],
                                 capture_output=True, text=True, env=env, check=True)
            r = json.loads(out.stdout.strip().splitlines()[-1])
            label = "default" if malloc == "0" else "kept"
            if size == "adam":
                print(f"one Adam step, 1.2M weights, {label} malloc: "
                      + ", ".join(f"{k} {v:.2f} ms" for k, v in r.items()))
            else:
                cols = ("total", "vae", "critic", "actor", "adam", "rest")
                print(f"{size:15s} {label:8s} " + " ".join(f"{r.get(k, 0.0):6.1f}" for k in cols))


if __name__ == "__main__":
    main()
