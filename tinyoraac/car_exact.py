"""``python -m tinyoraac.car_exact``: the car's exact return distributions and per-state CVaR improvement.

The analysis is ``tinyoraac/experiments/car_exact.py`` (``from tinyoraac.experiments import car_exact``);
this is its command line: it prints that full throttle is not a fixed point of exact per-state improvement and
the speed-saturating policy is, the two policy families and the step-shaped action profile.
"""
from __future__ import annotations

import argparse

import numpy as np

from .experiments.car_exact import action_profile, families, full_throttle, improvement, saturate, stats
from .lib import cli

PROG = "python -m tinyoraac.car_exact"


def parser() -> argparse.ArgumentParser:
    ap = cli.Parser(prog=PROG, description=__doc__.split("\n")[0])
    ap.add_argument("--gamma", type=float, default=0.99, metavar="X",
                    help="discount γ in (0, 1] of the discounted rows (the undiscounted γ = 1 is always printed) "
                         "(default: 0.99)")
    ap.add_argument("--alpha", type=float, default=0.1, metavar="X",
                    help="CVaR level α in (0, 1]: the mean of the worst α of returns (default: 0.1)")
    return ap


def check(args: argparse.Namespace) -> None:
    """γ and α in (0, 1] (NaN and inf fail too), else a cli.UsageError naming the value."""
    for flag, value, name in (("--gamma", args.gamma, "γ"), ("--alpha", args.alpha, "α")):
        if not 0 < value <= 1:
            raise cli.UsageError(f"{flag} {value:g}: {name} must be in (0, 1]")


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


def _main(argv) -> int:
    args = parser().parse_args(argv)
    check(args)
    for name, pi in (("full throttle", full_throttle), ("saturate at v = 1", saturate)):
        for g in (1.0, args.gamma):
            s = stats(pi, gamma=g, alpha=args.alpha)
            print(f"{name:18s} γ={g:<5g} T={s['T']:3d} fined={s['fined']:2d} "
                  f"mean={s['mean']:7.1f} CVaR_{args.alpha:g}={s['cvar']:7.1f}")
        for key, name in (("cvar", "CVaR"), ("mean", "mean")):
            rows = improvement(pi, gamma=args.gamma, alpha=args.alpha, key=key)
            better = [r for r in rows if r["gain"] > 1e-6]
            print(f"  per-state {name} improvement (γ={args.gamma:g}): {len(better)} of {len(rows)} states improve")
            for r in better:
                print(f"    t={r['t']:2d} x={r['x']:.2f} v={r['v']:.2f}: a={r['a']:+.2f} gives {r['value']:7.2f}, "
                      f"a={r['best_a']:+.2f} gives {r['best_value']:7.2f} (+{r['gain']:.2f})")
    fam = families(args.gamma, args.alpha)
    for name, rows in fam.items():
        print(f"{name + '(c)':12s} γ={args.gamma:g} " + "  ".join(
            f"c={c:g}: {r['mean']:6.1f}/{r['cvar']:6.1f}" for c, r in rows.items()) + "   (mean/CVaR)")
    prof = action_profile(saturate, 0.5, 0.95, gamma=args.gamma, alpha=args.alpha)
    print(f"Z(s=(0.5, 0.95), a) under saturate, 201 actions in [-1, 1]: {len(np.unique(prof.round(6)))} distinct "
          f"CVaR values, ∂/∂a = 0 at {np.mean(np.diff(prof) == 0):.0%} of the grid")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
