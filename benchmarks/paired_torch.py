"""Paired timing: tinyoraac's ``oraac.update`` against the same O-RAAC update in PyTorch, at the same sizes.

PyTorch stays out of the project's dependencies: run this in a venv of its own (docs/speed.md, "Against PyTorch"):

    python3 -m venv ~/peer-venv && ~/peer-venv/bin/pip install torch==2.13.0 -e .
    ~/peer-venv/bin/python benchmarks/paired_torch.py --sizes paper authors-hopper cpu --rounds 7 --iters 8

One process, one BLAS and one torch thread, blocks of ``--iters`` updates alternating between the variants for
``--rounds`` rounds, so that machine noise hits every variant alike. Two PyTorch variants
(``benchmarks/torch_oraac.py``): the authors' design, whose critic tiles (s, a) to B·N rows before the embedding,
and ``torch-bcast``, the (s, a) embedding once per sample, broadcast over the τ's. Prints the median ms per update
of each and the ratios tinyoraac / authors' design and tinyoraac / bcast. The machines are shared and absolute
times drift: compare ratios of one run. This runs with glibc's default allocator (not the setting the commands
make, docs/speed.md) unless you set ``MALLOC_MMAP_THRESHOLD_`` and ``MALLOC_TRIM_THRESHOLD_`` yourself.
"""
import argparse
import json
import os
import sys
import time

for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[k] = "1"                                   # before NumPy and PyTorch are imported
import numpy as onp

try:
    import torch
except ImportError:
    sys.exit("paired_torch.py needs PyTorch, in a venv of its own: python3 -m venv ~/peer-venv && "
             "~/peer-venv/bin/pip install torch==2.13.0 -e .   (docs/speed.md, \"Against PyTorch\")")

import torch_oraac
from tinyoraac import oraac
from tinyoraac.training import loop

# tinyoraac preset -> the PyTorch model's sizes (emb: the width of the m_sa ⊙ ψ_τ product), and the batch size
SIZES = {
    "paper": (dict(S=11, A=3, hs=256, ha=256, emb=16, n_cos=16, f=[32], actor=[400, 300, 300], vae=[750, 750]), 256),
    "authors-hopper": (dict(S=11, A=3, hs=128, ha=128, emb=16, n_cos=16, f=[32], actor=[400, 300, 300],
                            vae=[750, 750]), 128),
    "cpu": (dict(S=11, A=3, hs=64, ha=64, emb=64, n_cos=16, f=[32], actor=[64, 64], vae=[256, 256]), 256),
}
AUTHORS = "torch-repeat (authors' design)"


def time_size(size: str, rounds: int, iters: int) -> dict:
    """{variant: median ms per update} at one size, on random Hopper-shaped data (S = 11, A = 3)."""
    tcfg, B = SIZES[size]
    S, A, T = 11, 3, 20_000
    rng = onp.random.default_rng(0)
    data = {"observations": rng.normal(size=(T, S)).astype("f4"), "actions": rng.uniform(-1, 1, (T, A)).astype("f4"),
            "rewards": rng.normal(size=T).astype("f4"), "next_observations": rng.normal(size=(T, S)).astype("f4"),
            "terminals": onp.zeros(T, bool)}
    cfg = oraac.Config.preset(size)
    assert cfg.batch_size == B, (cfg.batch_size, B)
    state = oraac.init(cfg, S, A, -1.0, 1.0, rng)
    get = loop.batches_from(data, state)
    ours = [get(rng.integers(0, T, B)) for _ in range(8)]
    params = torch_oraac.init_params(tcfg, seed=0, dtype=onp.float32)
    th = {m: torch_oraac.ORAAC(tcfg, params, torch.float32, m, B=B) for m in ("repeat", "bcast")}
    theirs = [tuple(torch.from_numpy(onp.ascontiguousarray(x)) for x in (
        data["observations"][i], data["actions"][i], data["rewards"][i], data["next_observations"][i],
        data["terminals"][i].astype("f4"))) for i in (rng.integers(0, T, B) for _ in range(8))]
    runs = {"tinyoraac": lambda i: oraac.update(state, ours[i % 8], rng),
            AUTHORS: lambda i: th["repeat"].train_step(theirs[i % 8]),
            "torch-bcast": lambda i: th["bcast"].train_step(theirs[i % 8])}
    for f in runs.values():                               # warm-up
        for i in range(3):
            f(i)
    times = {k: [] for k in runs}
    for _ in range(rounds):
        for k, f in runs.items():
            t0 = time.perf_counter()
            for i in range(iters):
                f(i)
            times[k].append(1000 * (time.perf_counter() - t0) / iters)
    return {k: float(onp.median(v)) for k, v in times.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="*", default=list(SIZES), choices=list(SIZES), help="tinyoraac presets to time")
    ap.add_argument("--rounds", type=int, default=7, help="rounds of alternating blocks (the median is printed)")
    ap.add_argument("--iters", type=int, default=8, help="updates per block")
    ap.add_argument("--json", default="", help="also write {size: {variant: ms}} to this file")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    res = {}
    for size in a.sizes:
        med = res[size] = time_size(size, a.rounds, a.iters)
        print(f"{size:15s} " + "  ".join(f"{k} {v:6.1f} ms" for k, v in med.items())
              + f"  | tinyoraac/authors-design {med['tinyoraac'] / med[AUTHORS]:.2f}"
              + f"  tinyoraac/bcast {med['tinyoraac'] / med['torch-bcast']:.2f}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
