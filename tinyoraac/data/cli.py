"""``python -m tinyoraac.data {list, make NAME|all|paper, info NAME, table [NAME], calibrate [NAME]}``.

    list       the registry (envs.mujoco.DATASETS) and which files exist
    make       make (or re-use) the files; --force remakes them
    info       a file's metadata
    table      the docs/datasets.md tables: datasets, the per-step trade-off and the reference check (tradeoff.py)
    calibrate  the threshold rule of the -paper variants (stats.calibrate_threshold)
"""
from __future__ import annotations

import argparse
import json

from ..envs.mujoco import DATASETS, MAIN_DATASETS, PAPER_DATASETS, dataset_spec
from .generate import DEFAULT_SIZE, dataset_path, load
from .stats import calibrate_threshold, markdown_table


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.data", description="Offline datasets for Section 5.2 (tinyoraac.data)")
    p.add_argument("command", choices=["list", "make", "info", "table", "calibrate"],
                   help="table: the docs/datasets.md tables; calibrate: the threshold rule (stats.py)")
    p.add_argument("name", nargs="?", help="dataset name, 'all' (Table 1's six) or 'paper' (the -paper variants)")
    p.add_argument("--size", type=int, default=DEFAULT_SIZE, help="transitions (D4RL size: 1000000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the rollouts and of the reward realization")
    p.add_argument("--cache", default=None, help="folder for the files (default: $TINYORAAC_CACHE/datasets)")
    p.add_argument("--workers", type=int, default=2, help="rollout processes")
    p.add_argument("--force", action="store_true", help="regenerate even if a valid file exists")
    p.add_argument("--episodes", type=int, default=500, help="table: episodes per reference policy (at least 200 "
                   "for the docs: fewer leave the CVaR_0.1 errors too wide to separate the behaviours)")
    a = p.parse_args(argv)
    if a.command == "list":
        for n, s in DATASETS.items():
            f = dataset_path(n, a.size, a.seed, a.cache)
            print(f"{n:20s} {s.env_id:15s} horizon {s.horizon}  {s.risk.name} > {s.risk.threshold:g} "
                  f"penalty {s.risk.penalty:g}  {'[made] ' + str(f) if f.exists() else '[not made]'}")
        return
    if a.name is None and a.command not in ("table", "calibrate"):
        p.error(f"{a.command} needs a dataset name or 'all': {sorted(DATASETS)}")
    groups = {"all": list(MAIN_DATASETS), None: list(MAIN_DATASETS), "paper": list(PAPER_DATASETS)}
    names = groups[a.name] if a.name in groups else [dataset_spec(a.name).name]
    if a.command == "table":
        print(markdown_table({n: load(n, a.size, a.seed, a.cache, a.workers) for n in names}, seed=a.seed,
                             episodes=a.episodes))
        return
    for n in names:
        if a.force:
            dataset_path(n, a.size, a.seed, a.cache).unlink(missing_ok=True)
        ds = load(n, a.size, a.seed, a.cache, a.workers)
        st = ds["metadata"]["stats"]
        if a.command == "info":
            print(json.dumps(ds["metadata"], indent=2))
        elif a.command == "calibrate":
            thr, rule = calibrate_threshold(ds)
            print(f"{n}: threshold {thr:g} ({rule}); registry has {ds['metadata']['risk']['threshold']:g}")
        else:
            print(f"{n}: {st['transitions']} transitions, {st['episodes']} episodes, risky "
                  f"{st['risky_fraction']:.2f}, return {st['return_mean']:.1f} (CVaR_0.1 "
                  f"{st['return_cvar_0.1']:.1f}) -> {dataset_path(n, a.size, a.seed, a.cache)}")


