"""``python -m tinyoraac.fidelity RUN_DIR [RUN_DIR ...]``: does a trained critic know the tail its agent avoids?

    python -m tinyoraac.offline --dataset halfcheetah-expert --algo oraac --seed 0 --out runs/hce0   # a run
    python -m tinyoraac.fidelity runs/hce0                   # its selected critic against rollouts from the same states
    python -m tinyoraac.fidelity runs/table/*/O-RAAC_0.1/seed* --which final     # every run of a sweep, last checkpoint

For each run: the learned and true mean and CVaR_0.1 at 24 risky and 24 safe dataset states, the share of the true
mean − CVaR_0.1 gap the critic has learned and its CVaR_0.1 error as a share of that gap; written to
``RUN_DIR/fidelity_<which>.json``, with the figure ``fidelity_<which>.png`` (the learned quantile function beside the
rollouts', averaged over the risky and over the safe states). With several runs it ends with a table, one row per run.

The check is ``tinyoraac/experiments/fidelity.py`` (``critic_fidelity``, ``check_run``).
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import json  # noqa: E402
from pathlib import Path  # noqa: E402

from .experiments import fidelity  # noqa: E402
from .lib import cli  # noqa: E402
from .plots import close, fidelity as figure  # noqa: E402
from .utils import write_json  # noqa: E402

PROG = "python -m tinyoraac.fidelity"


def parser():
    p = cli.Parser(prog=PROG, description=_main.__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR",
                   help="folders of finished offline runs of the O-RAAC family (run.json, selected.npz)")
    p.add_argument("--which", default="selected", choices=["selected", "final"],
                   help="the checkpoint to check: the one selected by CVaR_0.1, or the last (default: selected)")
    p.add_argument("--states", type=int, default=24, metavar="N",
                   help="risky and as many safe dataset states to read the critic at (default: 24)")
    p.add_argument("--episodes", type=int, default=100, metavar="N",
                   help="rollouts of the policy from each state (default: 100)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the choice of states (default: 0)")
    cli.add_cache(p)
    return p


def check_run_dir(run: Path, which: str) -> dict:
    """The run.json of a finished run with a distributional critic, else a cli.UsageError naming what is missing."""
    try:
        cfg = json.loads((run / "run.json").read_text()) if (run / "run.json").is_file() else None
    except (OSError, ValueError) as e:
        raise cli.UsageError(f"{run / 'run.json'} cannot be read ({e}): is {run} an offline run folder?") from None
    if not isinstance(cfg, dict) or "algo" not in cfg:
        raise cli.UsageError(f"{run} is not an offline run folder (no run.json); make one with "
                             f"`python -m tinyoraac.offline --out {run}`")
    if cfg["algo"] not in ("oraac", "o-d4pg", "raac"):
        raise cli.UsageError(f"{run} is a {cfg['algo']} run: only the O-RAAC family (oraac, o-d4pg, raac) has a "
                             f"distributional critic to check (O-WCPG's Gaussian: python -m tinyoraac.owcpg)")
    if not (run / f"{which}.npz").is_file():
        raise cli.UsageError(f"{run / (which + '.npz')} is missing: the run has not finished "
                             f"(continue it with python -m tinyoraac.offline --out {run} --resume)")
    return cfg


def _share(x) -> str:
    return "   n/a" if x is None else f"{100 * x:5.0f}%"


def _main(argv) -> int:
    """``python -m tinyoraac.fidelity RUN_DIR [RUN_DIR ...]``: each run's critic against rollouts from the same states."""
    a = parser().parse_args(argv)
    if a.states < 1 or a.episodes < 1:
        raise cli.UsageError(f"--states {a.states} --episodes {a.episodes}: give at least 1 of each")
    runs = [Path(r) for r in a.runs]
    cfgs = [check_run_dir(run, a.which) for run in runs]         # every run checked before any work
    if a.cache:
        cli.use_cache(a.cache)
    rows = []
    for run, cfg in zip(runs, cfgs):
        out = fidelity.check_run(run, a.which, states=a.states, episodes=a.episodes, seed=a.seed)
        step = f" (step {out['step']})" if out.get("step") is not None else ""
        print(f"{cfg['dataset']} {cfg['algo']} seed {cfg['seed']}, {a.which} checkpoint{step}: "
              f"{a.episodes} rollouts of {out['max_steps']} steps (γ = {out['gamma']:g}) from each of "
              f"{a.states} risky and {a.states} safe states")
        for group in ("risky", "safe"):
            g = out[group]
            print(f"  {group:>5}: mean learned {g['learned_mean']:7.1f} true {g['true_mean']:7.1f} | CVaR_0.1 learned "
                  f"{g['learned_cvar']:7.1f} true {g['true_cvar']:7.1f} | gap learned {g['learned_gap']:6.1f} true "
                  f"{g['true_gap']:6.1f}: captured {_share(g['captured'])}, CVaR error {_share(g['cvar_error_share'])}"
                  f" of the gap")
        path = run / f"fidelity_{a.which}.json"
        write_json(path, out)
        close(figure.fidelity(out, f"{cfg['dataset']}, {cfg['algo']} seed {cfg['seed']}: the {a.which} checkpoint's "
                                   f"critic{step}", path.with_suffix(".png")))
        print(f"wrote {path}, {path.with_suffix('.png')}")
        rows.append((run, out))
    if len(rows) > 1:
        print("\n| run | step | risky: captured | CVaR error / gap | learned CVaR_0.1 | true CVaR_0.1 |\n"
              "|---|---|---|---|---|---|")
        for run, out in rows:
            g = out["risky"]
            print(f"| {run} | {out.get('step', '')} | {_share(g['captured'])} | {_share(g['cvar_error_share'])} | "
                  f"{g['learned_cvar']:.1f} | {g['true_cvar']:.1f} |")
    return 0


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
