"""``python -m tinyoraac.owcpg RUN_DIR [RUN_DIR ...]``: O-WCPG's learned Gaussian return against its rollouts.

    python -m tinyoraac.offline --dataset hopper-medium --algo o-wcpg --seed 0     # an O-WCPG run
    python -m tinyoraac.owcpg RUN_DIR        # its Gaussian return against its rollouts: numbers and a PNG
    python -m tinyoraac.owcpg runs/table/*/O-WCPG/seed* --out runs/owcpg   # every run of a sweep, one folder

Each run's return_distribution.png and .json go into the run's folder, or with ``--out DIR`` into ``DIR`` (one
run) or ``DIR/<the run's path below the runs' common folder>`` (several: ``DIR/hopper-medium/O-WCPG/seed0``).

The study is ``tinyoraac/experiments/owcpg.py`` (``from tinyoraac.experiments import owcpg``).
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from .experiments.owcpg import load_run, return_distribution  # noqa: E402
from .lib import cli  # noqa: E402
from .plots import offline as plots_offline  # noqa: E402
from .utils import write_json  # noqa: E402

PROG = "python -m tinyoraac.owcpg"


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description=_main.__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR",
                   help="folders of finished O-WCPG runs (run.json, selected.npz)")
    p.add_argument("--episodes", type=int, default=100, metavar="N",
                   help="rollouts of each policy whose discounted returns the Gaussian is compared with (default: 100)")
    p.add_argument("--which", default="selected", choices=["selected", "final"],
                   help="the checkpoint to study: the one selected by CVaR_0.1, or the last (default: selected)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder for return_distribution.png and .json (default: each RUN_DIR; with several runs, "
                        "DIR/<the run's path below the runs' common folder>)")
    return p


def outputs(runs: list[Path], out) -> list[Path]:
    """The output folder of each run: the run itself without ``out``; ``out`` for one run; for several,
    ``out/<the run's path relative to the runs' common folder>`` (distinct runs, distinct folders)."""
    if out is None:
        return list(runs)
    full = [r.resolve() for r in runs]
    common = Path(os.path.commonpath(full))
    return [Path(out) / r.relative_to(common) if len(set(full)) > 1 else Path(out) for r in full]


def check_run(run: Path, which: str) -> dict:
    """The run.json of a finished O-WCPG run, else a cli.UsageError naming what is missing."""
    try:
        cfg = json.loads((run / "run.json").read_text()) if (run / "run.json").is_file() else None
    except (OSError, ValueError) as e:
        raise cli.UsageError(f"{run / 'run.json'} cannot be read ({e}): is {run} a finished O-WCPG run?") from None
    if not isinstance(cfg, dict) or cfg.get("algo") != "o-wcpg":
        raise cli.UsageError(f"{run} is not a finished O-WCPG run (need run.json with algo o-wcpg and {which}.npz); "
                             f"train one with `python -m tinyoraac.offline --algo o-wcpg`")
    if not (run / f"{which}.npz").exists():
        raise cli.UsageError(f"{run / (which + '.npz')} is missing: the run has not finished")
    return cfg


def _main(argv) -> int:
    """``python -m tinyoraac.owcpg RUN_DIR [RUN_DIR ...]``: the return-distribution evidence of finished O-WCPG runs.

    Per run: the numbers, return_distribution.png and .json. With several runs it ends with a table of per-dataset
    medians: the critic's CVaR error and the moment-matched Gaussian's (the shape's share of it)."""
    a = parser().parse_args(argv)
    if a.episodes < 1:
        raise cli.UsageError(f"--episodes {a.episodes}: give at least 1 episode")
    runs = [Path(r) for r in a.runs]
    cfgs = [check_run(run, a.which) for run in runs]             # every run and output checked before any work
    outs = [cli.check_out(o) for o in outputs(runs, a.out)]
    summary: dict = {}
    for run, cfg, folder in zip(runs, cfgs, outs):
        d = return_distribution(load_run(run, a.which), cfg["dataset"], episodes=a.episodes)
        g, e = d["gaussian"], d["empirical"]
        print(f"{cfg['dataset']} O-WCPG seed {cfg['seed']} ({a.which}), {d['episodes']} episodes, discounted "
              f"γ = {d['gamma']:g}:\n  Gaussian  mean {g['mean']:8.1f}  std {g['std']:7.1f}  CVaR_0.1 "
              f"{g['cvar_0.1']:8.1f}\n  rollouts  mean {e['mean']:8.1f}  std {e['std']:7.1f}  CVaR_0.1 "
              f"{e['cvar_0.1']:8.1f}  skewness {e['skewness']:.2f}\n  Gaussian of the rollouts' mean and std: "
              f"CVaR_0.1 {d['matched']['cvar_0.1']:8.1f}\n  KS distance {d['ks']:.2f}")
        folder.mkdir(parents=True, exist_ok=True)
        png = folder / "return_distribution.png"
        plots_offline.gaussian_vs_empirical(d, f"{cfg['dataset']} O-WCPG seed {cfg['seed']}", png)
        write_json(png.with_suffix(".json"), {k: v for k, v in d.items() if k != "grid"})
        print(f"wrote {png}, {png.with_suffix('.json')}")
        summary.setdefault(cfg["dataset"], []).append(
            (g["cvar_0.1"] - e["cvar_0.1"], d["matched"]["cvar_0.1"] - e["cvar_0.1"], e["skewness"]))
    if len(runs) > 1:
        print("\nMedians over runs (discounted returns):\n| dataset | runs | critic's Gaussian − true CVaR_0.1 | "
              "optimistic | matched Gaussian − true | skewness |\n|---|---|---|---|---|---|")
        for name, rows in summary.items():
            err, matched, skew = (np.array(c) for c in zip(*rows))
            print(f"| {name} | {len(rows)} | {np.median(err):+.1f} (size {np.median(np.abs(err)):.1f}) | "
                  f"{int(np.sum(err > 0))}/{len(rows)} | {np.median(matched):+.2f} | {np.median(skew):+.2f} |")
    return 0


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
