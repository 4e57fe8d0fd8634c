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

Four probes of docs/critic.md's "Walker2d's missing tail and Hopper's falls" (each prints one line per item):

    python benchmarks/critic_study.py --out STUDY --data --datasets walker2d-medium hopper-medium   # the penalties
    python benchmarks/critic_study.py --out STUDY --one-step --datasets walker2d-medium            # γ = 0 fit
    python benchmarks/critic_study.py --out STUDY --curve --datasets walker2d-medium --agent kappa=10
    python benchmarks/critic_study.py --out STUDY --falls --recipes cf6k-lam0.05 --datasets hopper-expert

``--one-step`` and ``--curve`` train the critic alone (every update a critic-first one, lr_critic 3e-3, λ 0.1,
``--agent`` overrides, ``--steps``); ``--falls`` reruns the selected (``--which``) policies' 100 fresh episodes.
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
# The study's recipes are flags on Table 1's previous recipe (--preset cpu-6k, given to every run), where it was made;
# cf6k-lam0.1, with cf6k-lam0.05-la3e-5's λ and actor rate on Hopper, became the default (--preset cpu)
RECIPES = {   # name: the flags of python -m tinyoraac.offline on top of --preset cpu-6k ("table1": none)
    "table1": [],
    "lr3e-3-20k": ["--steps", "20000", "--set", "lr_critic=0.003"],
    "cf3k": ["--steps", "9000", *CRITIC_FIRST],
    "cf3k-lam0.1": ["--steps", "9000", *CRITIC_FIRST, "--lam", "0.1"],
    "cf3k-lam0.05": ["--steps", "9000", *CRITIC_FIRST, "--lam", "0.05"],
    "cf6k-lam0.1": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.1"],
    "cf6k-lam0.05": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.05"],
    "cf9k-lam0.1": ["--steps", "15000", *CRITIC_FIRST_9K, "--lam", "0.1"],
    # the Walker2d and Hopper study (docs/critic.md, "Walker2d's missing tail and Hopper's falls")
    "cf6k-lam0.1-k10": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.1", "--set", "kappa=10"],
    "cf6k-lam0.1-la3e-5": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.1", "--set", "lr_actor=3e-05"],
    "cf6k-lam0.05-la3e-5": ["--steps", "12000", *CRITIC_FIRST_6K, "--lam", "0.05", "--set", "lr_actor=3e-05"],
}
DATASETS = ["halfcheetah-expert", "halfcheetah-medium", "hopper-medium"]


def folder(out: Path, recipe: str, dataset: str, algo: str, seed: int) -> Path:
    return out / recipe / dataset / f"{algo}-s{seed}"


def commands(run: Path, recipe: str, dataset: str, algo: str, seed: int) -> list[list[str]]:
    """The three commands of one run: train and evaluate, then the check of both checkpoints."""
    py = [sys.executable, "-m"]
    return [py + ["tinyoraac.offline", "--dataset", dataset, "--algo", algo, "--seed", str(seed), "--out", str(run),
                  "--preset", "cpu-6k", *RECIPES[recipe]],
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


def data_table(datasets: list, gamma: float = 0.9) -> None:
    """Per dataset: the penalty against the reward scale, penalised transitions per batch of 256, and how long the
    risk lasts along the data's trajectories (P(risky' | risky), Σ_k γ^k 1{risky_{t+k}} from risky states)."""
    from tinyoraac import data
    print("| dataset | r̄ per step | c, p | c / r̄ | risky | penalised per batch of 256 | P(risky' \\| risky) | "
          "Σ_k 0.9^k risky_{t+k} from a risky step | terminal transitions |\n|---|---|---|---|---|---|---|---|---|")
    for name in datasets:
        ds = data.load(name)
        risk, rb, risky = ds["metadata"]["risk"], ds["rewards_bar"], ds["risky"].astype(float)
        pen = int(np.sum(ds["rewards_bar"] - ds["rewards"] > 0))
        T = len(risky)
        cont = ~(ds["terminals"] | ds["timeouts"])[:-1] & np.all(ds["next_observations"][:-1] == ds["observations"][1:], 1)
        mass, alive = risky.copy(), np.ones(T, bool)
        for k in range(1, 30):                          # γ^30 < 0.05: the rest is negligible
            alive[:T - k] &= cont[k - 1:]
            alive[T - k:] = False
            mass[alive] += gamma ** k * risky[k:][alive[:T - k]]
        p11 = float(np.sum(risky[:-1] * risky[1:] * cont) / np.sum(risky[:-1] * cont))
        print(f"| {name} | {rb.mean():.2f} | {risk['penalty']:g}, {risk['prob']:g} | {risk['penalty'] / rb.mean():.0f} | "
              f"{risky.mean():.0%} | {256 * pen / T:.1f} | {p11:.2f} | {mass[risky > 0].mean():.1f} | "
              f"{int(np.sum(ds['terminals']))} |")


def _critic_only(dataset: str, steps: int, overrides: dict, gamma=None):
    """A run of critic-only updates (``critic_first`` = steps) on ``dataset``: (the loop's Run, the dataset)."""
    from tinyoraac import data, oraac
    from tinyoraac.experiments.offline import OfflineConfig
    from tinyoraac.training import loop
    fields = oraac.Config()
    agent = {"critic_first": steps, "lr_critic": 0.003, **({} if gamma is None else {"gamma": gamma})}
    for item in overrides:
        key, value = item.split("=", 1)
        agent[key] = type(getattr(fields, key))(float(value) if isinstance(getattr(fields, key), (int, float)) else value)
    cfg = OfflineConfig(dataset=dataset, algo="oraac", settings={"steps": steps, "lam": 0.1, **agent})
    ds = data.load(dataset)
    return loop.Run(oraac.AGENT, cfg.agent, ds), ds


def one_step(datasets: list, steps: int, overrides: list) -> None:
    """γ = 0: the critic fits r alone. At 2,000 risky and 2,000 safe data transitions (s, a), its learned mean and
    CVaR_0.1 against the exact one-step law r̄ − c·B_p (risky) or r̄ (safe)."""
    from tinyoraac import oraac
    tau = ((np.arange(200) + 0.5) / 200).astype(np.float32)
    for name in datasets:
        run, ds = _critic_only(name, steps, overrides, gamma=0.0)
        run.train(progress=False)
        c, p = ds["metadata"]["risk"]["penalty"], ds["metadata"]["risk"]["prob"]
        idx = np.random.default_rng(1).choice(np.flatnonzero(ds["risky"]), 2000, replace=False)
        z = oraac.quantiles(run.state, ds["observations"][idx], ds["actions"][idx], np.tile(tau, (len(idx), 1)))
        gap = float((z.mean(1) - z[:, tau < 0.1].mean(1)).mean())
        true_gap = c * min(p, 0.1) / 0.1 - c * p                       # mean − CVaR_0.1 of r̄ − c·B_p
        print(f"{name} ({' '.join(overrides) or 'defaults'}, {steps} updates): risky transitions: learned gap {gap:.2f}, "
              f"true {true_gap:.2f}, captured {gap / true_gap:.0%}; learned Z at τ = 0.0025 {z[:, 0].mean():.2f}, "
              f"at τ = 0.5 {z[:, 100].mean():.2f}, r̄ {ds['rewards_bar'][idx].mean():.2f}, r̄ − c {ds['rewards_bar'][idx].mean() - c:.2f}",
              flush=True)


def curve(datasets: list, steps: int, overrides: list, every: int = 1000) -> None:
    """The critic alone at the run's γ: every ``every`` updates, the learned gap mean − CVaR_0.1 of Z(s, π(s)) at the
    fidelity check's 24 risky and 24 safe states (the same states, ``fidelity.pick_states`` with seed 0)."""
    from tinyoraac import oraac
    from tinyoraac.experiments.fidelity import learned, pick_states
    for name in datasets:
        run, ds = _critic_only(name, steps, overrides)
        picks = pick_states(ds, 24, 0)
        line = []
        while not run.done:
            oraac.update(run.state, run.sample(), run.rng)
            if run.state.step % every == 0:
                z = {g: learned(oraac.AGENT, run.state, ds["observations"][i]) for g, i in picks.items()}
                gap = {g: float((v.mean(1) - v[:, :20].mean(1)).mean()) for g, v in z.items()}   # TAU < 0.1: 20 levels
                line.append(f"{run.state.step}: {gap['risky']:.1f} / {gap['safe']:.1f} (mean {z['risky'].mean():.1f})")
        print(f"{name} ({' '.join(overrides) or 'defaults'}): learned gap at risky / safe states " + ", ".join(line),
              flush=True)


def falls(out: Path, grid: list, which: str = "selected") -> None:
    """Why a policy loses return: its 100 fresh episodes (the run's own final seeds) split by whether they end by
    falling (with the body's height and pitch at the end: Hopper falls below 0.7 or past 0.2), with its speed against
    the data's and its distance from the VAE's action at 4,000 dataset states."""
    from tinyoraac import data
    from tinyoraac.agent import observe
    from tinyoraac.envs.mujoco import make_env
    from tinyoraac.experiments.fidelity import load_agent
    from tinyoraac.metrics import cvar
    from tinyoraac.training import evaluate
    from tinyoraac.vae import behaviour
    print("| run | CVaR_0.1 / mean | episodes that fall | their length, return; height and abs(pitch) at the fall | "
          "the others' CVaR_0.1 / mean | "
          "speed (data) | risky | mean abs(π − b) |\n|---|---|---|---|---|---|---|---|")
    for recipe, dataset, algo, seed in grid:
        run = folder(out, recipe, dataset, algo, seed)
        if not (run / f"{which}.npz").is_file():
            continue
        cfg, agent, st = load_agent(run, which)
        ds = data.load(cfg.dataset, size=cfg.data_size, seed=cfg.data_seed)
        res = evaluate.evaluate(lambda: make_env(cfg.dataset), lambda s: agent.act(st, s), episodes=100,
                                seed=evaluate.FINAL_SEED + 1000 * cfg.seed, record=True)
        R, L, fell = res["returns"], res["lengths"], res["terminated"]
        vi = ds["metadata"]["risk"]["index"]
        s = ds["observations"][np.random.default_rng(0).choice(len(ds["observations"]), 4000, replace=False)]
        b = behaviour(st.params["vae"], observe(st, s)[0], st.low, st.high, None)
        kept = f"{cvar(R[~fell], 0.1):.0f} / {R[~fell].mean():.0f}" if (~fell).sum() >= 10 else "–"
        end = np.stack([res["obs"][i, L[i]] for i in np.flatnonzero(fell)]) if fell.any() else None  # terminal states
        fall = (f"{L[fell].mean():.0f} steps, {R[fell].mean():.0f}; height {end[:, 0].mean():.2f}, "
                f"pitch {np.abs(end[:, 1]).mean():.2f}") if fell.any() else "–"
        step = json.loads((run / "results.json").read_text())["selected"]["step"] if which == "selected" else "final"
        print(f"| {dataset}, {recipe} {algo} s{seed} ({step}) | {cvar(R, 0.1):.0f} / {R.mean():.0f} | {fell.mean():.0%} | {fall} | "
              f"{kept} | {np.nanmean(res['obs'][:, 1:, vi]):.2f} ({ds['next_observations'][:, vi].mean():.2f}) | "
              f"{res['risky'].sum() / L.sum():.0%} | {np.abs(agent.act(st, s) - b).mean():.3f} |", flush=True)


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
    mode.add_argument("--data", action="store_true", help="the datasets' penalties, per batch and along trajectories")
    mode.add_argument("--one-step", action="store_true", help="fit the critic alone at γ = 0 on each dataset")
    mode.add_argument("--curve", action="store_true", help="the critic alone: its learned gap every 1,000 updates")
    mode.add_argument("--falls", action="store_true", help="the runs' selected (--which) policies: falls, speed")
    p.add_argument("--agent", nargs="+", default=[], metavar="KEY=VALUE",
                   help="with --one-step / --curve: a field of O-RAAC's Config, e.g. kappa=10")
    p.add_argument("--steps", type=int, default=None, help="with --one-step / --curve: updates (3,000 / 6,000)")
    p.add_argument("--which", default="selected", choices=["selected", "final"], help="with --falls")
    p.add_argument("--json", default=None, help="with --report: also write the numbers to this file")
    p.add_argument("--figure", default=None, help="with --report: also draw the first seed's selected critics")
    a = p.parse_args(argv)
    grid = [(r, d, al, s) for r in a.recipes for d in a.datasets for al in a.algos for s in a.seeds]
    jobs = [(folder(a.out, *g), commands(folder(a.out, *g), *g)) for g in grid]
    if a.list:
        for _, cmds in jobs:
            print(" && ".join(" ".join(["python", *c[1:]]) for c in cmds))
    elif a.data:
        data_table(a.datasets)
    elif a.one_step:
        one_step(a.datasets, a.steps or 3000, a.agent)
    elif a.curve:
        curve(a.datasets, a.steps or 6000, a.agent)
    elif a.falls:
        falls(a.out, grid, a.which)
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
