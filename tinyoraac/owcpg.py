"""``python -m tinyoraac.owcpg RUN_DIR [RUN_DIR ...]``: O-WCPG's learned Gaussian return against its rollouts.

    python -m tinyoraac.offline --dataset hopper-medium --algo o-wcpg --seed 0     # an O-WCPG run
    python -m tinyoraac.owcpg RUN_DIR        # its Gaussian return against its rollouts: numbers and a PNG

The study is ``tinyoraac/experiments/owcpg.py`` (``from tinyoraac import owcpg`` gives its functions too).
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from .experiments.owcpg import *  # noqa: E402,F401,F403  (the study's names, for ``from tinyoraac import owcpg``)
from .experiments.owcpg import load_run, return_distribution  # noqa: E402
from .plots import offline as plots_offline  # noqa: E402
from .utils import TinyOraacError, write_json  # noqa: E402


def main(argv=None) -> int:
    """``python -m tinyoraac.owcpg RUN_DIR [RUN_DIR ...]``: the return-distribution evidence of finished O-WCPG runs.

    Per run: the numbers, RUN/return_distribution.png and .json. With several runs it ends with a table of
    per-dataset medians: the critic's CVaR error and the moment-matched Gaussian's (the shape's share of it)."""
    p = argparse.ArgumentParser(prog="python -m tinyoraac.owcpg", description=main.__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="folders of finished O-WCPG runs (run.json, selected.npz)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--which", default="selected", choices=["selected", "final"])
    p.add_argument("--out", default=None, help="PNG path for a single run (default RUN/return_distribution.png)")
    a = p.parse_args(argv)
    if a.out and len(a.runs) > 1:
        p.error("--out names one PNG: give one RUN_DIR with it")
    summary: dict = {}
    for run in map(Path, a.runs):
        try:
            cfg = json.loads((run / "run.json").read_text()) if (run / "run.json").exists() else None
            if cfg is None or cfg.get("algo") != "o-wcpg":
                raise TinyOraacError(f"{run} is not a finished O-WCPG run (need run.json with algo o-wcpg and "
                                     f"{a.which}.npz); train one with `python -m tinyoraac.offline --algo o-wcpg`")
            if not (run / f"{a.which}.npz").exists():
                raise TinyOraacError(f"{run / (a.which + '.npz')} is missing: the run has not finished")
            d = return_distribution(load_run(run, a.which), cfg["dataset"], episodes=a.episodes)
        except TinyOraacError as e:
            p.error(str(e))
        g, e = d["gaussian"], d["empirical"]
        print(f"{cfg['dataset']} O-WCPG seed {cfg['seed']} ({a.which}), {d['episodes']} episodes, discounted "
              f"γ = {d['gamma']:g}:\n  Gaussian  mean {g['mean']:8.1f}  std {g['std']:7.1f}  CVaR_0.1 "
              f"{g['cvar_0.1']:8.1f}\n  rollouts  mean {e['mean']:8.1f}  std {e['std']:7.1f}  CVaR_0.1 "
              f"{e['cvar_0.1']:8.1f}  skewness {e['skewness']:.2f}\n  Gaussian of the rollouts' mean and std: "
              f"CVaR_0.1 {d['matched']['cvar_0.1']:8.1f}\n  KS distance {d['ks']:.2f}")
        out = Path(a.out) if a.out else run / "return_distribution.png"
        plots_offline.gaussian_vs_empirical(d, f"{cfg['dataset']} O-WCPG seed {cfg['seed']}", out)
        write_json(out.with_suffix(".json"), {k: v for k, v in d.items() if k != "grid"})
        print(f"wrote {out}, {out.with_suffix('.json')}")
        summary.setdefault(cfg["dataset"], []).append(
            (g["cvar_0.1"] - e["cvar_0.1"], d["matched"]["cvar_0.1"] - e["cvar_0.1"], e["skewness"]))
    if len(a.runs) > 1:
        print("\nMedians over runs (discounted returns):\n| dataset | runs | critic's Gaussian − true CVaR_0.1 | "
              "optimistic | matched Gaussian − true | skewness |\n|---|---|---|---|---|---|")
        for name, rows in summary.items():
            err, matched, skew = (np.array(c) for c in zip(*rows))
            print(f"| {name} | {len(rows)} | {np.median(err):+.1f} (size {np.median(np.abs(err)):.1f}) | "
                  f"{int(np.sum(err > 0))}/{len(rows)} | {np.median(matched):+.2f} | {np.median(skew):+.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
