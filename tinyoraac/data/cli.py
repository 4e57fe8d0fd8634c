"""``python -m tinyoraac.data {list, make NAME|all|paper, info NAME, table [NAME], calibrate [NAME], export NAME}``.

    list       the registry (envs.mujoco.DATASETS) and which files exist
    make       make (or re-use) the files; --force remakes them; --quick: 20,000 transitions (a file of its own)
    info       a file's metadata
    table      the docs/datasets.md tables: datasets, the per-step trade-off and the reference check (tradeoff.py)
    calibrate  the threshold rule of the -paper variants (stats.calibrate_threshold)
    export     write a dataset for other tools: --format d4rl (one HDF5 file) or minari (export.py; it says how to
               load what it wrote, and --force replaces a Minari dataset of the same id)

The options speak the language of every command (``lib/cli.py``): ``--data-size`` and ``--data-seed`` as in
``offline`` and ``table``, ``--cache DIR`` as ``TINYORAAC_CACHE=DIR`` (the files in ``DIR/datasets``), ``--out``
where ``export`` writes. Every wrong invocation is refused, in one line, before a dataset is made.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
from dataclasses import dataclass
from pathlib import Path

from ..envs.mujoco import DATASETS, MAIN_DATASETS, PAPER_DATASETS
from ..lib import cli
from ..lib.fields import setting
from . import export
from .generate import DEFAULT_SIZE, QUICK_SIZE, dataset_path, load
from .stats import calibrate_threshold, markdown_table

COMMANDS = ["list", "make", "info", "table", "calibrate", "export"]
GROUPS = {"all": list(MAIN_DATASETS), "paper": list(PAPER_DATASETS)}
PROG = "python -m tinyoraac.data"


@dataclass
class DataOptions:
    """The numbers of a ``data`` command (``data_size`` and ``data_seed`` as in ``OfflineConfig``)."""
    data_size: int = setting(DEFAULT_SIZE, "transitions of the dataset (D4RL's size: 1000000)")
    data_seed: int = setting(0, "seed of the rollouts and of the reward realization")
    workers: int = setting(2, "rollout processes")
    episodes: int = setting(500, "table: episodes per reference policy (200 or more for the docs' tables)")


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description="the offline datasets of Table 1 (the paper's Sections 4.2–4.3)")
    p.add_argument("command", choices=COMMANDS,
                   help="list, make, info, table (the docs/datasets.md tables), calibrate (the threshold rule), "
                        "export (for other tools)")
    p.add_argument("name", nargs="?", help="dataset name (see list), 'all' (Table 1's six) or 'paper' (the -paper "
                                           "variants); export takes one dataset name")
    cli.add_fields(p, DataOptions, positive=("data_size", "workers", "episodes"), nonnegative=("data_seed",))
    p.add_argument("--force", action="store_true",
                   help="make, info, calibrate: regenerate the files even if valid ones exist; export --format "
                        "minari: replace the Minari dataset of that id in --out")
    p.add_argument("--quick", action="store_true",
                   help=f"a pipeline check's dataset: {QUICK_SIZE:,} transitions (what offline --quick trains "
                        f"on), a file of its own (NAME-n{QUICK_SIZE}-s0.npz), not Table 1's; --data-size wins")
    p.add_argument("--format", choices=["d4rl", "minari"], default=None,
                   help="export: d4rl, one D4RL-layout HDF5 file, or minari, a Minari dataset (default: d4rl)")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="export: the file (d4rl) or the Minari datasets folder (minari) (default: ./NAME.hdf5 for "
                        "d4rl; $MINARI_DATASETS_PATH, else ~/.minari/datasets, for minari)")
    cli.add_cache(p)
    return p


def main(argv=None) -> int:
    """``python -m tinyoraac.data``: the exit status (2 a wrong invocation, 1 a failure during the work)."""
    return cli.command(_main, argv, prog=PROG)


def _main(argv) -> int:
    """Parse and check the whole invocation (a :class:`cli.UsageError` for a wrong one), then do the work."""
    a = parser().parse_args(argv)
    opts = DataOptions(**{**({"data_size": QUICK_SIZE} if a.quick else {}), **cli.given(a, DataOptions)})
    names = _names(a.command, a.name)
    if a.command != "export" and (a.out is not None or a.format is not None):
        raise cli.UsageError(f"--out and --format are options of export; {a.command} works in the cache "
                             f"(--cache DIR)")
    out = _export_out(a.name, a.format or "d4rl", a.out, opts, a.force) if a.command == "export" else None
    cli.use_cache(a.cache)   # from here on the cache is $TINYORAAC_CACHE: pass cache=None below
    _run(a, opts, names, out)
    return 0


def _names(command: str, name: str | None) -> list[str]:
    """The datasets ``command`` acts on: a :class:`cli.UsageError` listing the valid names for a wrong one."""
    valid = f"choose one of {', '.join(sorted(DATASETS))}"
    if command == "list":
        if name is not None:
            raise cli.UsageError(f"list takes no dataset name (got {name!r}); it lists them all")
        return list(DATASETS)
    if name is None:
        if command in ("table", "calibrate"):
            return list(MAIN_DATASETS)
        raise cli.UsageError(f"{command} needs a dataset name" + (": " if command == "export" else
                             ", 'all' or 'paper': ") + valid)
    if name in GROUPS and command != "export":
        return GROUPS[name]
    if name not in DATASETS:
        groups = "" if command == "export" else ", or all or paper"
        raise cli.UsageError(f"unknown dataset {name!r}; {valid}{groups}")
    return [name]


def _export_out(name: str, fmt: str, out, opts: DataOptions, force: bool = False) -> Path:
    """Where ``export`` writes, checked before the dataset is loaded or made, with the extra it needs (an
    existing Minari dataset of the id is refused unless ``force``)."""
    module, extra = {"d4rl": ("h5py", "hdf5"), "minari": ("minari", "minari")}[fmt]
    if importlib.util.find_spec(module) is None:
        raise cli.UsageError(f"--format {fmt} needs {module}: pip install 'tinyoraac[{extra}]'")
    if fmt == "d4rl":
        default = Path(dataset_path(name, opts.data_size, opts.data_seed).stem + ".hdf5")
        return cli.check_file_out(out or default)
    root = cli.check_out(out or os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets")
    dataset_id = export.dataset_id(name, DATASETS[name].env, opts.data_size, opts.data_seed)
    folder = export.existing_minari(dataset_id, root)
    if folder is not None and not force:             # said now, not after the dataset is made
        raise cli.UsageError(export.exists_message(dataset_id, folder))
    return root


def _run(a: argparse.Namespace, opts: DataOptions, names: list[str], out: Path | None) -> None:
    """The work of a checked invocation."""
    size, seed, workers = opts.data_size, opts.data_seed, opts.workers
    if a.command == "list":
        for n, s in DATASETS.items():
            f = dataset_path(n, size, seed)
            print(f"{n:20s} {s.env_id:15s} horizon {s.horizon}  {s.risk.name} > {s.risk.threshold:g} "
                  f"penalty {s.risk.penalty:g}  {'[made] ' + str(f) if f.exists() else '[not made]'}")
        return
    if a.command == "export":
        ds = load(names[0], size, seed, None, workers)
        if a.format == "minari":
            folder = export.to_minari(ds, out, force=a.force)
            print(f"{names[0]}: minari -> {folder} (Minari id {export.minari_id(ds)})")
            print(export.how_to_load(export.minari_id(ds), out))
        else:
            print(f"{names[0]}: d4rl -> {export.to_d4rl(ds, out)}")
        return
    if a.command == "table":
        print(markdown_table({n: load(n, size, seed, None, workers) for n in names}, seed=seed,
                             episodes=opts.episodes))
        return
    for n in names:
        if a.force:
            dataset_path(n, size, seed).unlink(missing_ok=True)
        ds = load(n, size, seed, None, workers)
        st = ds["metadata"]["stats"]
        if a.command == "info":
            print(json.dumps(ds["metadata"], indent=2))
        elif a.command == "calibrate":
            thr, rule = calibrate_threshold(ds)
            print(f"{n}: threshold {thr:g} ({rule}); registry has {ds['metadata']['risk']['threshold']:g}")
        else:
            print(f"{n}: {st['transitions']} transitions, {st['episodes']} episodes, risky "
                  f"{st['risky_fraction']:.2f}, return {st['return_mean']:.1f} (CVaR_0.1 "
                  f"{st['return_cvar_0.1']:.1f}) -> {dataset_path(n, size, seed)}")


if __name__ == "__main__":
    raise SystemExit(main())
