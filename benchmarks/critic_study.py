"""The critic study of docs/critic.md: does the selected critic know the tail, recipe by recipe?

    python benchmarks/critic_study.py --out /tmp/study --list                 # the runs, as commands
    python benchmarks/critic_study.py --out /tmp/study --run --workers 2      # make them (skips finished ones)
    python benchmarks/critic_study.py --out /tmp/study --report               # the tables of docs/critic.md
    python benchmarks/critic_study.py --out /tmp/study --report --json docs/critic_study.json \
        --figure docs/figures/critic_tail.png --recipes table1 cf6k-lam0.1    # the two recipes' seed-0 critics

Each run is ``python -m tinyoraac.offline`` with a recipe's flags, then ``python -m tinyoraac.fidelity`` on its
selected and its final checkpoint (24 risky and 24 safe dataset states, 100 rollouts each). A run folder is
``OUT/<recipe>/<dataset>/<algo>-s<seed>``. ``--recipes``, ``--datasets``, ``--algos`` and ``--seeds`` choose a part
of the grid (the default is the part docs/critic.md reports).
"""
from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

CRITIC_FIRST = ["--set", "critic_first=3000", "--set", "eval_start=3000", "--set", "lr_critic=0.003"]
CRITIC_FIRST_6K = ["--set", "critic_first=6000", "--set", "eval_start=6000", "--set", "lr_critic=0.003"]
CRITIC_FIRST_9K = ["--set", "critic_first=9000", "--set", "eval_start=9000", "--set", "lr_critic=0.003"]
RECIPES = {   # name: the flags of python -m tinyoraac.offline (Table 1's recipe is the default, no flag)
    "table1": [],
    "lr3e-3-20k": ["--steps", "20000", "--set", "lr_critic=0.003"],
    "cf3k": ["--steps", "9000", *CRITIC_FIRST],
    "cf3k-lam0.1": ["--steps", "9000", *CRITIC_FIRST, "--lam", "0.1"],
    "cf3k-lam0.05": ["--steps", "9000", *CRITIC_FIRST, "--lam", "0.05"],
    "cf6k-lam0.1": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.1"],
    "cf6k-lam0.05": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.05"],
    "cf9k-lam0.1": ["--steps", "15000", *CRITIC_FIRST_9K, "--lam", "0.1"],
}
DATASETS = ["halfcheetah-expert", "halfcheetah-medium", "hopper-medium"]


def folder(out: Path, recipe: str, dataset: str, algo: str, seed: int) -> Path:
    return out / recipe / dataset / f"{algo}-s{seed}"


def commands(run: Path, recipe: str, dataset: str, algo: str, seed: int) -> list[list[str]]:
    """The three commands of one run: train and evaluate, then the check of both checkpoints."""
    py = [sys.executable, "-m"]
    return [py + ["tinyoraac.offline", "--dataset", dataset, "--algo", algo, "--seed", str(seed), "--out", str(run),
                  *RECIPES[recipe]],
            py + ["tinyoraac.fidelity", str(run)], py + ["tinyoraac.fidelity", str(run), "--which", "final"]]


def make(job) -> str:
    run, cmds = job
    if (run / "fidelity_final.json").is_file():
        return f"{run}: done before"
    run.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "TINYORAAC_QUIET": "1"}
    with open(run.parent / f"{run.name}.log", "w") as log:
        for cmd in cmds:
            if subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env).returncode:
                return f"{run}: FAILED ({' '.join(cmd[2:4])}), see {run.parent / (run.name + '.log')}"
    return f"{run}: made"


def row(run: Path) -> dict | None:
    """One run's numbers: the protocol's selected and final checkpoints and their critics at the risky states."""
    if not (run / "fidelity_final.json").is_file():
        return None
    res = json.loads((run / "results.json").read_text())
    out = {}
    for which in ("selected", "final"):
        fid = json.loads((run / f"fidelity_{which}.json").read_text())["risky"]
        m = res[which]
        out[which] = {"cvar_0.1": m["cvar_0.1"], "mean": m["mean"], "risky_fraction": m["risky_fraction"],
                      "captured": fid["captured"], "cvar_error_share": fid["cvar_error_share"],
                      "learned_cvar": fid["learned_cvar"], "true_cvar": fid["true_cvar"], "true_gap": fid["true_gap"]}
    out["selected"]["step"] = res["selected"]["step"]
    out["runtime_s"] = res["runtime_s"]
    return out


def report(out: Path, grid: list, path=None) -> None:
    rows = {}
    for recipe, dataset, algo, seed in grid:
        r = row(folder(out, recipe, dataset, algo, seed))
        if r is not None:
            rows.setdefault(dataset, {}).setdefault(f"{recipe} {algo}", {})[seed] = r
    for dataset, by in rows.items():
        print(f"\n**{dataset}** (per seed: selected step, selected CVaR_0.1 / mean, risky-step share; the selected "
              f"critic's share of the true gap and its CVaR_0.1 error / gap at 24 risky states; the final checkpoint's "
              f"CVaR_0.1 / mean and its critic's share)\n")
        print("| recipe | seed | step | CVaR_0.1 / mean | risky | critic: captured, error | final CVaR_0.1 / mean | "
              "final critic |\n|---|---|---|---|---|---|---|---|")
        for name, seeds in by.items():
            for seed, r in sorted(seeds.items()):
                s, f = r["selected"], r["final"]
                print(f"| {name} | {seed} | {s['step']} | {s['cvar_0.1']:.0f} / {s['mean']:.0f} | "
                      f"{100 * s['risky_fraction']:.0f} % | {_pct(s['captured'])}, {_pct(s['cvar_error_share'])} | "
                      f"{f['cvar_0.1']:.0f} / {f['mean']:.0f} | {_pct(f['captured'])} |")
            if len(seeds) > 1:
                c = np.array([r["selected"]["cvar_0.1"] for r in seeds.values()])
                m = np.array([r["selected"]["mean"] for r in seeds.values()])
                cap = np.array([r["selected"]["captured"] for r in seeds.values()])
                print(f"| {name} | mean of {len(seeds)} | | {c.mean():.0f} ({c.std():.0f}) / {m.mean():.0f} ({m.std():.0f})"
                      f" | | {_pct(float(cap.mean()))} | | |")
    if path:
        Path(path).write_text(json.dumps(rows, indent=1, default=float) + "\n")
        print(f"\nwrote {path}")


def figure(out: Path, grid: list, path) -> None:
    """The selected critics of the first seed, recipe by recipe (rows) and dataset by dataset (columns), at the
    risky states: the learned quantile function beside the rollouts' (plots.fidelity.compare)."""
    from tinyoraac.plots import fidelity as plot
    seed, algo = grid[0][3], grid[0][2]
    outs = {}
    for recipe in dict.fromkeys(g[0] for g in grid):
        for dataset in dict.fromkeys(g[1] for g in grid):
            f = folder(out, recipe, dataset, algo, seed) / "fidelity_selected.json"
            if f.is_file():
                d = json.loads(f.read_text())
                outs[f"{dataset}, recipe {recipe} (step {d.get('step')})"] = d
    ncol = len(dict.fromkeys(g[1] for g in grid))
    plot.compare(outs, "risky", path, ncol=ncol)
    print(f"wrote {path}")


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, type=Path, help="folder of the study's runs")
    p.add_argument("--recipes", nargs="+", default=list(RECIPES), choices=list(RECIPES))
    p.add_argument("--datasets", nargs="+", default=DATASETS)
    p.add_argument("--algos", nargs="+", default=["oraac"], choices=["oraac", "o-d4pg"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--workers", type=int, default=2, help="runs at once, one BLAS thread each (default: 2)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--list", action="store_true", help="print the commands")
    mode.add_argument("--run", action="store_true", help="make the runs not made yet")
    mode.add_argument("--report", action="store_true", help="print the tables (and --json: write them)")
    p.add_argument("--json", default=None, help="with --report: also write the numbers to this file")
    p.add_argument("--figure", default=None, help="with --report: also draw the first seed's selected critics")
    a = p.parse_args(argv)
    grid = [(r, d, al, s) for r in a.recipes for d in a.datasets for al in a.algos for s in a.seeds]
    jobs = [(folder(a.out, *g), commands(folder(a.out, *g), *g)) for g in grid]
    if a.list:
        for _, cmds in jobs:
            print(" && ".join(" ".join(["python", *c[1:]]) for c in cmds))
    elif a.run:
        print(f"{len(jobs)} runs, {a.workers} at a time, one BLAS thread each", flush=True)
        with concurrent.futures.ThreadPoolExecutor(a.workers) as pool:
            for line in pool.map(make, jobs):
                print(line, flush=True)
    else:
        report(a.out, grid, a.json)
        if a.figure:
            figure(a.out, grid, a.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
