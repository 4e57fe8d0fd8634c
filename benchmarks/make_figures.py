"""Redraw the offline figures of docs/figures from a finished Table 1 sweep, reading it only.

    python benchmarks/make_figures.py runs/table                         # -> docs/figures/offline_*.png
    python benchmarks/make_figures.py runs/table --out /tmp/figs         # somewhere else first, to look at
    python benchmarks/make_figures.py runs/table --rollouts              # exact risk histograms for old runs
    python benchmarks/make_figures.py --owcpg docs/figures               # redraw owcpg_return_*.png from their .json

The sweep folder (``OUT/<dataset>/<row>[/lam<λ>]/seed<k>/results.json``, as ``python -m tinyoraac.table`` writes
it) is read, never written: the runs found there, finished or not (a run without results.json is left out), go
to ``table.write_figures`` with the prefix ``offline_`` (learning curves and risk histograms of the Table 1 runs;
the λ ablation of the ``lam*`` runs with each dataset's default-λ run beside them). Which runs were drawn is
printed. The figures are drawn in a temporary folder and then moved to ``--out``.

Results written before ``risk_histogram`` counted the values beyond its range (no ``policy_outside``) have
those values in their edge bins; the figure says so. ``--rollouts`` re-runs the final evaluation episodes of
each such O-RAAC_0.1 / O-D4PG run's selected policy in memory (the same episode seeds as the run: about 10 s a
run on one core; the dataset must be in the cache) and uses the new histogram if its bins equal the stored
ones, which they do when the machine is the same. ``--owcpg DIR`` redraws every ``DIR/owcpg_return_*.json``
(``python -m tinyoraac.owcpg``'s, without the density grid, which is recomputed) as its PNG, seed 0 runs.
"""
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tinyoraac.experiments import offline, table  # noqa: E402
from tinyoraac.experiments.algorithms import default_lam  # noqa: E402
from tinyoraac.lib.normal import normal_pdf  # noqa: E402

RISK_ROWS = ("O-RAAC_0.1", "O-D4PG")


def discover(sweep: Path) -> tuple[list, list]:
    """``(jobs of the Table 1 runs, jobs of the λ runs)`` found in ``sweep`` (``table.make_jobs``'s triples)."""
    main, lam = [], []
    order = list(table.MAIN_DATASETS)            # Table 1's order: an environment's medium data, then its expert
    rank = lambda p: (order.index(p.name.replace("-paper", "")) if p.name.replace("-paper", "") in order
                      else len(order), p.name)
    for ds_dir in sorted((p for p in sweep.iterdir() if p.is_dir()), key=rank):
        for row in table.ROWS:
            row_dir = ds_dir / row
            if not row_dir.is_dir():
                continue
            seeds = sorted(int(p.name[4:]) for p in row_dir.glob("seed*") if p.name[4:].isdigit())
            lams = sorted(float(p.name[3:]) for p in row_dir.glob("lam*") if p.is_dir())
            if seeds:
                main += table.make_jobs([ds_dir.name], [row], seeds, sweep)
            if lams:
                default = default_lam(ds_dir.name)
                lam_seeds = sorted({int(p.name[4:]) for p in row_dir.glob("lam*/seed*")} | set(seeds))
                lam += table.make_jobs([ds_dir.name], [row], lam_seeds, sweep,
                                       lambdas=tuple(sorted(set(lams) | {default})))
    return main, lam


def rerun_histogram(folder: Path, stored: dict) -> dict | None:
    """The risk histogram of a finished run's selected policy on its own final episodes (with the counts beyond
    the range), or None when it cannot be remade or its bins differ from the stored ones."""
    from tinyoraac import data, nn
    from tinyoraac.experiments.algorithms import ALGORITHMS
    from tinyoraac.training.evaluate import FINAL_SEED, risk_histogram
    cfg = offline.saved_config(folder)
    if not data.dataset_path(cfg.dataset, cfg.data_size, cfg.data_seed).exists():
        print(f"  {folder}: dataset not in the cache, histogram kept as stored")
        return None
    ds = data.load(cfg.dataset, size=cfg.data_size, seed=cfg.data_seed, verbose=False)
    agent, saved = ALGORITHMS[cfg.algo].agent, nn.load(folder / "selected.npz")
    S, A = np.asarray(ds["observations"]).shape[1], np.asarray(ds["actions"]).shape[1]
    state = agent.init(cfg.agent, S, A, -1.0, 1.0, np.random.default_rng(0), saved["s_mean"],
                       saved["s_std"])
    state.params = saved["params"]
    _, rollouts = offline.evaluate_policy(cfg.dataset, lambda s: agent.act(state, s), cfg.final_episodes,
                                          FINAL_SEED + 1000 * cfg.seed, record=True)
    h = risk_histogram(ds, rollouts["obs"])
    same = all(np.array_equal(np.asarray(h[k]), np.asarray(stored[k])) for k in ("edges", "data", "policy"))
    if not same:
        print(f"  {folder}: the re-run's bins differ from the stored ones, histogram kept as stored")
        return None
    return h


def owcpg_figures(folder: Path, out: Path) -> list:
    """Redraw ``folder/owcpg_return_<dataset>.json`` as ``out/owcpg_return_<dataset>.png`` (the grid recomputed
    as ``owcpg.return_distribution`` makes it)."""
    from tinyoraac.plots import close, offline as plots_offline
    paths = []
    for js in sorted(folder.glob("owcpg_return_*.json")):
        d = json.loads(js.read_text())
        G, mu, sd = (np.asarray(d[k], np.float64) for k in ("returns", "mu", "sigma"))
        x = np.linspace(min(G.min(), (mu - 6 * sd).min()), max(G.max(), (mu + 6 * sd).max()), 4001)
        d["grid"] = {"x": x, "pdf": (normal_pdf((x[:, None] - mu) / sd) / sd).mean(1)}
        name = js.stem[len("owcpg_return_"):]
        paths.append(out / f"{js.stem}.png")
        close(plots_offline.gaussian_vs_empirical(d, f"{name}: O-WCPG seed 0, selected policy", paths[-1]))
    return paths


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("sweep", nargs="?", type=Path, help="the sweep folder (python -m tinyoraac.table's --out)")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "figures", help="where the PNGs go")
    p.add_argument("--rollouts", action="store_true", help="remake old runs' risk histograms (see above)")
    p.add_argument("--owcpg", type=Path, metavar="DIR", help="redraw DIR/owcpg_return_*.json as PNGs")
    a = p.parse_args(argv)
    if a.sweep is None and a.owcpg is None:
        p.error("give a sweep folder, --owcpg DIR, or both")
    with tempfile.TemporaryDirectory() as tmp:
        made = []
        if a.sweep is not None:
            main_jobs, lam_jobs = discover(a.sweep)
            runs = table.load_runs(main_jobs)
            for name, rows in runs.items():
                print(f"{name}: " + ", ".join(f"{row} {len(seeds)}" for row, seeds in rows.items()))
            if a.rollouts:
                for row, cfg, folder in main_jobs:
                    res = next((r for r in runs.get(cfg.dataset, {}).get(row, []) if r["config"]["seed"] == cfg.seed),
                               None)
                    if row in RISK_ROWS and res and "policy_outside" not in res["risk_histogram"]:
                        res["risk_histogram"] = rerun_histogram(folder, res["risk_histogram"]) or res["risk_histogram"]
            lam_runs = table.load_runs(lam_jobs)
            for name, rows in lam_runs.items():
                print(f"λ runs, {name}: " + ", ".join(f"{row} {len(seeds)}" for row, seeds in rows.items()))
            made += table.write_figures(main_jobs + lam_jobs, Path(tmp), runs=runs, prefix="offline_")
        if a.owcpg is not None:
            made += owcpg_figures(a.owcpg, Path(tmp))
        a.out.mkdir(parents=True, exist_ok=True)
        for path in made:
            shutil.move(str(path), a.out / path.name)
            print(f"wrote {a.out / path.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
