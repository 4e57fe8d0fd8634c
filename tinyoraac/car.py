"""``python -m tinyoraac.car``: the paper's Table 2 (Section 4.1, off-policy car), RAAC vs D4PG vs WCPG.

The experiment is ``tinyoraac/experiments/car.py`` (``from tinyoraac.experiments import car``); this
is its command line, the entry point that sets the process-wide settings first.

    python -m tinyoraac.car                        # 3 algorithms × 3 seeds, about 5½ minutes on 2 cores
    python -m tinyoraac.car --seeds 0 1 2 3 4      # the paper's 5 seeds, about 8 minutes
    python -m tinyoraac.car --quick                # a pipeline check in seconds: a tiny budget, not Table 2
    python -m tinyoraac.car --algos raac --distortion wang:-0.75 --seeds 0 1
    python -m tinyoraac.car --distortion my_risk.py:my_beta      # your distortion, for RAAC
    python -m tinyoraac.car --algos raac d4pg --trace-every 1000  # how the policies change while training
    python -m tinyoraac.car --resume --out runs/car                # continue the runs an interrupted call saved

Every wrong invocation (an unknown name, a count below 1, a negative or repeated seed, a --set value of the
wrong type, an --out that is a file or not writable, --resume with nothing saved) is refused before training.
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from .experiments.car import (ALGOS, NAMES, OWN, CarConfig, Diverged, batch_size,  # noqa: E402
                              checkpoint_dir, format_table, jobs_of, quick_budget, run, save)
from .lib import cli  # noqa: E402
from .training import checkpoint  # noqa: E402
from .training.online import OnlineConfig  # noqa: E402

PROG = "python -m tinyoraac.car"
FIELDS = ["algos", "seeds", "distortion", "env_steps", "warmup", "eval_episodes", "workers", "population",
          "checkpoint_every", "trace_every", "out"]
AGENT_CONFIGS = tuple(dict.fromkeys(agent.Config for agent, _, _ in ALGOS.values()))   # oraac's, wcpg's


def parser() -> argparse.ArgumentParser:
    """The command's options, made from CarConfig's fields (their help lines and domains, ``lib/fields.py``)."""
    p = cli.Parser(prog=PROG, description=__doc__.split("\n\n")[0],
                   formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_fields(p, CarConfig, names=FIELDS, flags={"env_steps": "--steps", "eval_episodes": "--episodes"},
                   help={"algos": f"algorithms to run, any of {' '.join(sorted(ALGOS))}",
                         "distortion": "RAAC's distortion: cvar:0.1, wang:-0.75, neutral, file.py:fn, module:fn"},
                   nonnegative=("seeds",))
    p.add_argument("--resume", action="store_true",
                   help="continue the runs saved in OUT/checkpoints (same settings); an error if there are none")
    q = CarConfig.QUICK
    p.add_argument("--quick", action="store_true",
                   help=f"a pipeline check in seconds, not Table 2's numbers: a tiny budget ({len(q['seeds'])} "
                        f"seed, {q['env_steps']} steps, warm-up and actor delay scaled to them, {q['eval_episodes']} "
                        f"episodes); options you give win over it")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting of the online loop (OnlineConfig) or of the agents (their Config; also as "
                        "agent.NAME) for every run that has it, e.g. --set noise=0.1 --set kappa=0.05 (repeatable)")
    return p


def setup(args: argparse.Namespace) -> CarConfig:
    """The CarConfig of the parsed options: --quick's budget, then what the user typed; checked, and its --out
    checked writable. A cli.UsageError for anything wrong, before any work."""
    kw = cli.given(args, CarConfig, FIELDS)
    online = online_settings(args.set)
    if args.quick:   # QUICK's budget, then the options given; the warm-up scaled to the steps (unless given)
        kw = quick_budget(batch_size(online), **kw)
    kw["algos"] = tuple(a.lower() for a in kw.get("algos", CarConfig.algos))
    with cli.usage():
        cfg = CarConfig(**kw, online=online, resume=args.resume)
        cfg.check()
    if cfg.resume and not saved_runs(cfg):
        raise cli.nothing_to_resume(cfg.out, "checkpoint of these algorithms and seeds")
    cli.check_out(cfg.out)   # made now if missing, and tried by writing: not after training
    return cfg


def online_settings(items: list) -> dict:
    """``--set KEY=VALUE`` items as ``CarConfig.online``: a field of OnlineConfig or of an agent's Config by its
    name, or ``agent.NAME`` (the agent's field, also where the loop has one of that name), converted by its type."""
    what = ("a setting of the online loop or of the agents (algorithm, seeds, steps, warm-up and distortion have "
            "options of their own)")
    agent = [item for item in items if item.startswith("agent.")]
    out = cli.settings([item for item in items if item not in agent], (OnlineConfig, *AGENT_CONFIGS),
                       exclude=OWN, what=what)
    given = cli.settings(agent, AGENT_CONFIGS, exclude=OWN, what="a setting of the agents")
    return {**out, **{f"agent.{k}": v for k, v in given.items()}}


def saved_runs(cfg: CarConfig) -> list[Path]:
    """The runs of ``cfg`` with a checkpoint in ``OUT/checkpoints`` (what ``--resume`` continues)."""
    if not cfg.checkpoint_every:
        return []
    dirs = [checkpoint_dir(cfg, a, s) for a, seeds in jobs_of(cfg) for s in seeds]
    return [d for d in dirs if checkpoint.exists(d)]


def _main(argv) -> int:
    args = parser().parse_args(argv)
    cfg = setup(args)
    print(f"car: {len(cfg.algos)} algorithms × {len(cfg.seeds)} seeds, {cfg.env_steps} steps each, "
          f"{cfg.eval_episodes} evaluation episodes, {cfg.workers} workers", flush=True)
    diverged = None
    try:
        results = run(cfg)
    except Diverged as e:       # the other runs finished: their table and files, then the one-line error
        results, diverged = e.results, e
    except KeyboardInterrupt:
        print(f"\ninterrupted: the runs are saved in {cfg.out}/checkpoints; continue with the same command "
              f"and --resume", file=sys.stderr)
        return 130
    if results["runs"]:
        left = "".join(f", without {NAMES[d['algo']]} seed {d['seed']} (diverged)" for d in results.get("diverged", []))
        print(f"\nTable 2, car, off-policy: mean (std) over {len(cfg.seeds)} seed{'s' * (len(cfg.seeds) > 1)}{left} "
              f"({results['seconds']:.0f} s)\n" + format_table(results["algorithms"]))
        if args.quick:
            delay, d = cfg.run_config(cfg.algos[0], cfg.seeds[0]).actor_delay, CarConfig()
            print(f"--quick is a pipeline check ({cfg.env_steps:,} steps, the actor frozen for its first {delay:,} "
                  f"updates), not the paper's numbers: those take {d.env_steps:,} steps × {len(d.seeds)} seeds, "
                  f"without --quick")
        paths = save(results, cfg.out)
        print("wrote " + ", ".join(str(x) for x in paths))
    if diverged is not None:
        raise diverged
    return 0


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
