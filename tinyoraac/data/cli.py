"""``python -m tinyoraac.data {list, make NAME|all|paper, info NAME, table [NAME], calibrate [NAME], export NAME}``.

    list       the registry (envs.mujoco.DATASETS) and which files exist
    make       make (or re-use) the files; --force remakes them
    info       a file's metadata
    table      the docs/datasets.md tables: datasets, the per-step trade-off and the reference check (tradeoff.py)
    calibrate  the threshold rule of the -paper variants (stats.calibrate_threshold)
    export     write a dataset for other tools: --format d4rl (one HDF5 file) or minari (export.py)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..envs.mujoco import DATASETS, MAIN_DATASETS, PAPER_DATASETS, dataset_spec
from ..utils import TinyOraacError
from . import export
from .generate import DEFAULT_SIZE, dataset_path, load
from .stats import calibrate_threshold, markdown_table


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.data", description="Offline datasets for Section 5.2 (tinyoraac.data)")
    p.add_argument("command", choices=["list", "make", "info", "table", "calibrate", "export"],
                   help="table: the docs/datasets.md tables; calibrate: the threshold rule (stats.py)")
    p.add_argument("name", nargs="?", help="dataset name, 'all' (Table 1's six) or 'paper' (the -paper variants)")
    p.add_argument("--size", type=int, default=DEFAULT_SIZE, help="transitions (D4RL size: 1000000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the rollouts and of the reward realization")
    p.add_argument("--cache", default=None, help="folder for the files (default: $TINYORAAC_CACHE/datasets)")
    p.add_argument("--workers", type=int, default=2, help="rollout processes")
    p.add_argument("--force", action="store_true", help="regenerate even if a valid file exists")
    p.add_argument("--episodes", type=int, default=500, help="table: episodes per reference policy (at least 200 "
                   "for the docs: fewer leave the CVaR_0.1 errors too wide to separate the behaviours)")
    p.add_argument("--format", choices=["d4rl", "minari"], default="d4rl", help="export: D4RL-layout HDF5 or Minari")
    p.add_argument("--out", default=None, help="export: the file (d4rl; default ./NAME.hdf5) or the Minari datasets "
                   "folder (minari; default $MINARI_DATASETS_PATH or ~/.minari/datasets)")
    a = p.parse_args(argv)
    try:
        _run(p, a)
    except TinyOraacError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(1)


def _run(p: argparse.ArgumentParser, a: argparse.Namespace) -> None:
    if a.command == "list":
        for n, s in DATASETS.items():
            f = dataset_path(n, a.size, a.seed, a.cache)
            print(f"{n:20s} {s.env_id:15s} horizon {s.horizon}  {s.risk.name} > {s.risk.threshold:g} "
                  f"penalty {s.risk.penalty:g}  {'[made] ' + str(f) if f.exists() else '[not made]'}")
        return
    if a.name is None and a.command not in ("table", "calibrate"):
        p.error(f"{a.command} needs a dataset name or 'all': {sorted(DATASETS)}")
    if a.command == "export":
        ds = load(dataset_spec(a.name).name, a.size, a.seed, a.cache, a.workers)
        if a.format == "d4rl":
            out = export.to_d4rl(ds, a.out or Path(dataset_path(a.name, a.size, a.seed).stem + ".hdf5"))
        else:
            out = export.to_minari(ds, a.out)
        print(f"{a.name}: {a.format} -> {out}" + (f" (Minari id {export.minari_id(ds)})" if a.format == "minari" else ""))
        return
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
