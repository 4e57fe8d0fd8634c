"""``python -m tinyoraac.car``: the paper's Table 2 (Section 5.1, off-policy car), RAAC vs D4PG vs WCPG.

The experiment is ``tinyoraac/experiments/car.py`` (``from tinyoraac import car`` gives its functions too); this
is its command line, the entry point that sets the process-wide settings first.

    python -m tinyoraac.car                        # 3 algorithms × 3 seeds, about 5½ minutes on 2 cores
    python -m tinyoraac.car --seeds 0 1 2 3 4      # the paper's 5 seeds, about 8 minutes
    python -m tinyoraac.car --quick                # a smoke test in seconds (numbers meaningless)
    python -m tinyoraac.car --algos raac --distortion wang:-0.75 --seeds 0 1
    python -m tinyoraac.car --distortion my_risk.py:my_beta      # your distortion, for RAAC
    python -m tinyoraac.car --algos raac d4pg --trace-every 1000  # how the policies change while training
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import sys  # noqa: E402

from .experiments.car import *  # noqa: E402,F401,F403  (the experiment's names, for ``from tinyoraac import car``)
from .experiments.car import CarConfig, format_table, run, save  # noqa: E402
from .training.online import ALGOS, OnlineConfig  # noqa: E402
from .utils import TinyOraacError, parse_settings  # noqa: E402


def main(argv=None) -> int:
    d = CarConfig()
    p = argparse.ArgumentParser(prog="python -m tinyoraac.car", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", nargs="+", default=list(d.algos), help=f"any of {sorted(ALGOS)}")
    p.add_argument("--seeds", nargs="+", type=int, default=list(d.seeds), help="training seeds")
    p.add_argument("--distortion", default=d.distortion.spec,
                   help="RAAC's distortion: cvar:0.1, wang:-0.75, neutral, file.py:fn, module:fn")
    p.add_argument("--steps", type=int, default=d.env_steps, help="environment steps per run")
    p.add_argument("--warmup", type=int, default=d.warmup, help="warm-up steps per run")
    p.add_argument("--episodes", type=int, default=d.eval_episodes, help="evaluation episodes per policy")
    p.add_argument("--workers", type=int, default=d.workers, help="parallel processes (1: in this process)")
    p.add_argument("--population", type=int, default=d.population, metavar="N",
                   help="train up to N seeds of an algorithm as one population, one update for all (same numbers, "
                        "faster; 0: all seeds, 1: one run at a time)")
    p.add_argument("--out", default=d.out, help="output folder")
    p.add_argument("--resume", action="store_true", help="continue the runs saved in OUT/checkpoints")
    p.add_argument("--quick", action="store_true",
                   help="a tiny budget (1 seed, 400 steps, 20 episodes): checks the pipeline in seconds")
    p.add_argument("--trace-every", type=int, default=0, metavar="N",
                   help="every N environment steps record the policy a(x=1, v) and its greedy episode "
                        "(results.json 'traces', policy_trace.png)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of OnlineConfig for every run, e.g. --set mu=0.05 (repeatable)")
    args = p.parse_args(argv)
    fields = {f.name for f in dataclasses.fields(OnlineConfig)} - {"algo", "seed", "env_steps", "warmup",
                                                                           "distortion"}
    try:
        overrides = parse_settings(args.set, f"one of {sorted(fields)}")
    except TinyOraacError as e:
        p.error(str(e))
    for key, value in overrides.items():
        if key not in fields:
            p.error(f"--set {key}=...: {key} is not one of {sorted(fields)} "
                    f"(algorithm, seeds, steps, warm-up and distortion have their own options)")
        default = getattr(OnlineConfig, key)
        kinds = {bool: (bool,), int: (int,), float: (int, float), str: (str,), tuple: (list,)}.get(
            type(default), (int, float))            # a None default (learning_starts, warmup_low...) is a number
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            p.error(f"--set {key}={value!r}: {key} takes a {kinds[-1].__name__}, like its default {default!r}")
    kw = dict(algos=tuple(a.lower() for a in args.algos), seeds=tuple(args.seeds), distortion=args.distortion,
              env_steps=args.steps, warmup=args.warmup, eval_episodes=args.episodes, workers=args.workers,
              population=args.population,
              out=args.out, resume=args.resume, online=overrides, trace_every=args.trace_every)
    if args.quick:
        kw.update({k: v for k, v in CarConfig.QUICK.items() if k != "seeds" or args.seeds == list(d.seeds)})
    try:
        cfg = CarConfig(**kw)
        cfg.check()
    except (TinyOraacError, TypeError) as e:
        p.error(str(e))
    print(f"car: {len(cfg.algos)} algorithms × {len(cfg.seeds)} seeds, {cfg.env_steps} steps each, "
          f"{cfg.eval_episodes} evaluation episodes, {cfg.workers} workers", flush=True)
    try:
        results = run(cfg)
    except KeyboardInterrupt:
        print(f"\ninterrupted: the runs are saved in {cfg.out}/checkpoints; continue with the same command "
              f"and --resume", file=sys.stderr)
        return 130
    print(f"\nTable 2, car, off-policy: mean (std) over {len(cfg.seeds)} seeds "
          f"({results['seconds']:.0f} s)\n" + format_table(results["algorithms"]))
    paths = save(results, cfg.out)
    print("wrote " + ", ".join(str(x) for x in paths))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
