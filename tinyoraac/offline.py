"""``python -m tinyoraac.offline``: one offline MuJoCo run of Section 5.2 (train, select, evaluate, write results).

    python -m tinyoraac.offline --dataset hopper-medium --algo oraac --distortion cvar:0.1 --seed 0

The run is ``tinyoraac/experiments/offline.py`` (``from tinyoraac import offline`` gives its functions too); this
is its command line, the entry point that sets the process-wide settings first.
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import sys  # noqa: E402

from .data import DEFAULT_SIZE  # noqa: E402
from .experiments.offline import *  # noqa: E402,F401,F403  (the run's names, for ``from tinyoraac import offline``)
from .experiments.offline import ALGORITHMS, BUDGETS, OfflineConfig, label, run, saved_config  # noqa: E402
from .training import checkpoint  # noqa: E402
from .utils import DivergenceError, TinyOraacError, TrainingInterrupted, parse_settings  # noqa: E402


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.offline", description=__doc__.splitlines()[0])
    p.add_argument("--dataset", default="hopper-medium", help="dataset name (python -m tinyoraac.data list)")
    p.add_argument("--algo", default="oraac", help=f"one of {sorted(ALGORITHMS)}")
    p.add_argument("--distortion", default="cvar:0.1", help="spec (cvar:0.1, cpw:0.71, file.py:fn, module:fn)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--preset", default="cpu", help=f"one of {sorted(BUDGETS)}")
    p.add_argument("--steps", type=int, default=None, help="gradient steps (default: the preset's)")
    p.add_argument("--eval-every", type=int, default=None, help="steps between evaluations (default steps/20)")
    p.add_argument("--eval-episodes", type=int, default=20)
    p.add_argument("--final-episodes", type=int, default=100)
    p.add_argument("--lam", type=float, default=None, help="λ (default: the paper's per dataset)")
    p.add_argument("--data-size", type=int, default=DEFAULT_SIZE)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of the algorithm's Config, e.g. --set gamma=0.9 (repeatable)")
    p.add_argument("--out", default=None, help="output folder (default runs/offline/DATASET/ALGO/seedN)")
    p.add_argument("--checkpoint-every", type=int, default=1000, help="save the training state every N steps")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the interrupted run saved in DIR")
    a = p.parse_args(argv)
    try:
        agent = parse_settings(a.set, "a setting of the algorithm's Config")
    except TinyOraacError as e:
        p.error(str(e))
    try:
        cfg = saved_config(a.resume) if a.resume else OfflineConfig(
            dataset=a.dataset, algo=a.algo, distortion=a.distortion, seed=a.seed, preset=a.preset, steps=a.steps,
            eval_every=a.eval_every, eval_episodes=a.eval_episodes, final_episodes=a.final_episodes, lam=a.lam,
            data_size=a.data_size, agent=agent)
        out = a.resume or a.out or f"runs/offline/{a.dataset}/{label(cfg)}/seed{a.seed}"
        if a.resume and not checkpoint.exists(a.resume):
            raise TinyOraacError(f"--resume {a.resume}: no checkpoint there ({checkpoint.FILE} missing)")
        res = run(cfg, out, checkpoint_every=a.checkpoint_every, resume=True if a.resume else "auto")
    except (TinyOraacError, DivergenceError) as e:
        raise SystemExit(f"error: {e}")
    except TrainingInterrupted as e:
        print(f"\n{e}", file=sys.stderr)
        raise SystemExit(130)
    for key in ("selected", "final"):
        m = res[key]
        print(f"{key:>8}: CVaR_0.1 {m['cvar_0.1']:8.1f}  mean {m['mean']:8.1f}  duration {m['duration']:6.1f}"
              + (f"  risky fraction {m['risky_fraction']:.3f}" if "risky_fraction" in m else "")
              + (f"  (step {m['step']})" if "step" in m else ""))
    print(f"wrote {out}/results.json ({res['runtime_s']:.0f} s)")


if __name__ == "__main__":
    main()
