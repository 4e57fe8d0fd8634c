"""Milliseconds per O-RAAC training iteration (Algorithm 1, all three networks), against the FLOP limit.

    python benchmarks/bench_oraac.py            # all sizes, 1 and 2 BLAS threads
    python benchmarks/bench_oraac.py --sizes cpu cpu-b64 cpu-half cpu-half-b64 --threads 1   # the size study
    python benchmarks/bench_oraac.py --quick    # fewer iterations
    python benchmarks/bench_oraac.py --sizes cpu --threads 1 --layers fused plain   # the fused layer's gain

Each (size, threads) pair runs in a fresh subprocess, because BLAS reads its thread count at import. For
each it prints the median time of one update over repeated blocks, the matmul FLOPs of one update (counted
by instrumenting every dense layer: forward 2·m·k·n, backward twice that for layers inside a gradient), the
machine's measured float32 matmul throughput, and the ratio of the time to that physical limit. ``--layers``
times the dense layer as ``lib/fused.py``'s primitive (``fused``, the default, ``nn.FUSED``) and as the plain
``x @ W + b`` of ``nn.linear`` (``plain``, ``TINYORAAC_FUSED=0``).
Hopper-sized problem: S = 11, A = 3. The machine's load average is printed: another job on these shared
2-core machines slows every figure, so compare ratios from one run.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from tinyoraac.lib.process import BLAS_THREAD_VARS, keep_freed_memory  # NumPy-free

SIZES = {"paper": "paper (critic 256, actor 400-300-300, VAE 750-750, B=256)",
         "authors-hopper": "authors' hopper (critic 128, B=128)",
         "cpu": "CPU default (critic 64, actor 64-64, VAE 256-256, B=256)",
         "cpu-n16-b128": "CPU default, n=16 merge, B=128",
         "cpu-b64": "CPU default, B=64",
         "cpu-half": "half nets (critic 32, actor 32-32, VAE 128-128, B=256)",
         "cpu-half-b64": "half nets, B=64"}
# the size study's settings (docs/results.md, "The CPU budget"): oraac.Config overrides of the "cpu" preset
HALF = dict(critic_width=32, actor_hidden=(32, 32), vae_hidden=(128, 128))
VARIANTS = {"cpu-n16-b128": dict(critic_merge=16, batch_size=128),   # the recipe that halves the sweep (docs/speed.md)
            "cpu-b64": dict(batch_size=64), "cpu-half": HALF, "cpu-half-b64": dict(HALF, batch_size=64)}


def worker(size: str, iters: int) -> dict:
    """Runs inside the subprocess: time ``iters`` updates, count FLOPs, measure matmul throughput."""
    keep_freed_memory()  # as the commands do (lib/process.py): unless TINYORAAC_MALLOC=default
    import numpy as np
    from autograd.tracer import isbox

    from tinyoraac import nn, oraac
    from tinyoraac.training import loop

    S, A, T = 11, 3, 20_000
    rng = np.random.default_rng(0)
    data = {"observations": rng.normal(size=(T, S)).astype("f4"), "actions": rng.uniform(-1, 1, (T, A)).astype("f4"),
            "rewards": rng.normal(size=T).astype("f4"), "next_observations": rng.normal(size=(T, S)).astype("f4"),
            "terminals": np.zeros(T, bool)}
    cfg = oraac.Config.preset("cpu", "oraac", **VARIANTS[size]) if size in VARIANTS else oraac.Config.preset(size)
    if subprocess.os.environ.get("BENCH_CHECK"):  # a tiny run, to check the script works (tests)
        cfg = oraac.Config.preset("cpu", "oraac", batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,))
    state = oraac.init(cfg, S, A, -1.0, 1.0, rng)
    get = loop.batches_from(data, state)
    batches = [get(rng.integers(0, T, cfg.batch_size)) for _ in range(8)]

    flops = [0.0]
    plain_linear = nn.linear

    def counting_linear(layer, x, activate=False):  # forward 2mkn; a traced layer pays ~2x more backward
        m = int(np.prod(x.shape[:-1]))
        k, n = layer["W"].shape
        flops[0] += 2.0 * m * k * n * (3.0 if (isbox(layer["W"]) or isbox(x)) else 1.0)
        return plain_linear(layer, x, activate)

    for _ in range(3):  # warm-up
        oraac.update(state, batches[0], rng)
    from tinyoraac import critic  # every dense layer goes through nn.linear (via nn.mlp) or critic.linear
    nn.linear = critic.linear = counting_linear
    oraac.update(state, batches[0], rng)
    nn.linear = critic.linear = plain_linear

    times = []
    for block in range(5):
        t0 = time.perf_counter()
        for i in range(iters):
            oraac.update(state, batches[i % len(batches)], rng)
        times.append((time.perf_counter() - t0) / iters)

    a = rng.normal(size=(2048, 1024)).astype("f4")
    b = rng.normal(size=(1024, 1024)).astype("f4")
    a @ b
    t0 = time.perf_counter()
    for _ in range(10):
        a @ b
    peak = 10 * 2.0 * 2048 * 1024 * 1024 / (time.perf_counter() - t0)
    return {"ms": 1000 * float(np.median(times)), "ms_min": 1000 * float(np.min(times)), "gflop": flops[0] / 1e9,
            "peak_gflops": peak / 1e9}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer iterations per block")
    ap.add_argument("--sizes", nargs="*", default=list(SIZES), choices=list(SIZES))
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2], help="BLAS thread counts to time")
    ap.add_argument("--layers", nargs="*", default=["fused"], choices=["fused", "plain"],
                    help="the dense layer: the fused primitive (nn.FUSED, default) or plain x @ W + b")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker[0], int(args.worker[1]))))
        return
    iters = 4 if args.quick else 12
    print(f"O-RAAC update, Hopper dims (S=11, A=3); median of 5 blocks of {iters} updates; "
          f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; glibc keeps freed memory: "
          f"{os.environ.get('TINYORAAC_MALLOC') != 'default'} (TINYORAAC_MALLOC=default to compare)")
    print(f"{'size':<62} {'threads':>7} {'ms/iter':>8} {'GFLOP':>6} {'GFLOP/s peak':>12} {'limit ms':>8} {'x limit':>7}")
    for size in args.sizes:
        for layer in args.layers:
            for threads in args.threads:
                env = {**os.environ, **{k: str(threads) for k in BLAS_THREAD_VARS},
                       "TINYORAAC_FUSED": "1" if layer == "fused" else "0"}
                out = subprocess.run([sys.executable, __file__, "--worker", size, str(iters)], env=env,
                                     capture_output=True, text=True, check=True).stdout
                r = json.loads(out.strip().splitlines()[-1])
                limit = 1000 * r["gflop"] / r["peak_gflops"]
                name = SIZES[size] + ("" if layer == "fused" else " [plain x @ W + b]")
                print(f"{name:<62} {threads:>7} {r['ms']:>8.1f} {r['gflop']:>6.2f} {r['peak_gflops']:>12.0f} "
                      f"{limit:>8.1f} {r['ms'] / limit:>7.1f}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
