"""``python -m tinyoraac.offline``: one offline MuJoCo run of Section 4.2 (train, select, evaluate, write results).

    python -m tinyoraac.offline --dataset hopper-medium --algo oraac --distortion cvar:0.1 --seed 0
    python -m tinyoraac.offline --dataset hopper-medium --set batch_size=64 --out runs/mine
    python -m tinyoraac.offline --out runs/mine --resume        # continue the interrupted run saved in runs/mine
    python -m tinyoraac.offline --dataset hopper-medium --quick # a pipeline check in seconds, not Table 1's numbers

The run is ``tinyoraac/experiments/offline.py`` (``from tinyoraac.experiments import offline``); this
is its command line, the entry point that sets the process-wide settings first. Its options are the fields of
``OfflineConfig`` and four of the agent's (``--steps``, ``--eval-every``, ``--lam``, ``--distortion``; any other
by ``--set KEY=VALUE``), made by ``lib/cli.py`` from the fields' own help lines and domains.
"""
from __future__ import annotations

from .lib import process

if __name__ == "__main__":
    process.start()  # one BLAS thread, glibc keeps freed memory: before NumPy is imported

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from .data.generate import DEFAULT_SIZE, QUICK_SIZE  # noqa: E402
from . import oraac  # noqa: E402
from .experiments.algorithms import config_class  # noqa: E402
from .experiments.offline import ALGORITHMS, OfflineConfig, run, saved_config  # noqa: E402
from .lib import cli  # noqa: E402
from .training import checkpoint  # noqa: E402

PROG = "python -m tinyoraac.offline"
OPTIONS = [f.name for f in dataclasses.fields(OfflineConfig) if f.name not in ("settings", "agent")]
AGENT_OPTIONS = ["steps", "eval_every", "lam", "distortion"]   # the agent's fields with options of their own
# --quick: a pipeline check in seconds on the dataset of ``data make NAME --quick``; options given win over it
QUICK = dict(data_size=QUICK_SIZE, eval_episodes=3, final_episodes=5)
QUICK_AGENT = dict(steps=300)                                   # with 3 evaluations (an agent's; the behaviour has none)


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description=__doc__.splitlines()[0])
    cli.add_fields(p, OfflineConfig, OPTIONS, help={"algo": f"algorithm: one of {sorted(ALGORITHMS)}"})
    cli.add_fields(p, oraac.Config, AGENT_OPTIONS, positive=("steps", "eval_every"),
                   help={"steps": "gradient steps (default: the preset's, 6,000 for cpu)",
                         "eval_every": "gradient steps between evaluations (default: steps / 20)",
                         "lam": "λ, the perturbation scale of π = b + λξ (eq. 8; default: 0.5 for "
                                "halfcheetah-medium-paper, else 0.25)",
                         "distortion": "risk distortion of oraac and raac (any spec, or file.py:function; "
                                       "default: cvar:0.1)"})
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a field of the algorithm's Config, converted by its type, e.g. --set gamma=0.9 "
                        "--set actor_hidden=[32,32] (repeatable)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="where the run writes run.json, checkpoints and results (default: "
                        "runs/offline/DATASET/ROW/seedN)")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run saved in --out, with its saved settings (an error if there "
                        "is none; a finished run is left as it is)")
    p.add_argument("--force", action="store_true",
                   help="replace the finished run in --out (without it, a folder holding results.json is refused)")
    p.add_argument("--quick", action="store_true",
                   help=f"a pipeline check in seconds, not Table 1's numbers: {QUICK_AGENT['steps']} steps on the "
                        f"{QUICK_SIZE:,}-transition dataset, {QUICK['eval_episodes']} episodes per evaluation, "
                        f"{QUICK['final_episodes']} final; its --out defaults to runs/offline/.../seedN-quick; "
                        f"options you give win over it")
    p.add_argument("--checkpoint-every", type=int, default=1000, metavar="STEPS",
                   help="save the training state every this many steps (default: 1000)")
    cli.add_cache(p)
    return p


def setup(argv=None) -> tuple[OfflineConfig, Path, argparse.Namespace]:
    """The run's config and folder from the command line, every value checked: nothing has run yet."""
    a = parser().parse_args(argv)
    if a.checkpoint_every < 1:
        raise cli.UsageError(f"--checkpoint-every {a.checkpoint_every}: must be at least 1")
    typed = {**(QUICK if a.quick else {}), **cli.given(a, OfflineConfig, OPTIONS)}
    with cli.usage():
        algo = typed.get("algo", OfflineConfig.algo)
        agent = {**cli.given(a, oraac.Config, AGENT_OPTIONS),
                 **cli.settings(a.set, config_class(algo), what=f"a setting of {algo}'s Config")}
        if a.quick and ALGORITHMS[algo].agent is not None:
            steps = agent.get("steps", QUICK_AGENT["steps"])
            agent = {**QUICK_AGENT, "eval_every": max(1, steps // 3), **agent}
        if a.resume:
            if a.out is None:
                raise cli.UsageError("--resume continues the run saved in --out: give --out DIR")
            if a.force:
                raise cli.UsageError("--resume continues an unfinished run and --force replaces a finished one: "
                                     "give one of them")
            if not checkpoint.exists(a.out) and not (Path(a.out) / "results.json").is_file():
                raise cli.nothing_to_resume(a.out, f"checkpoint ({checkpoint.FILE})")
            cfg = saved_config(a.out)
            differ = _differ(cfg, typed, agent)
            if differ:
                raise cli.UsageError(f"--resume {a.out}: the saved run has other settings ("
                                     + ", ".join(f"{k} {saved!r}, not {v!r}" for k, (saved, v) in differ.items())
                                     + "); drop those options, or start a new run in another --out")
        else:
            cfg = OfflineConfig(**typed, settings=agent)
        quick = "-quick" if a.quick else ""        # a pipeline check never lands in (or replaces) a real run
        out = cli.check_out(a.out or f"runs/offline/{cfg.dataset}/{cfg.label}/seed{cfg.seed}{quick}")
        if (out / "results.json").is_file() and not a.resume and not a.force:
            raise cli.UsageError(f"--out {out} holds a finished run ({out}/results.json); add --force to replace "
                                 "it, or give another --out")
        cli.use_cache(a.cache)
    return cfg, out, a


def _differ(cfg: OfflineConfig, typed: dict, agent: dict) -> dict:
    """``{name: (saved, given)}`` of the options given (run fields ``typed``, agent settings ``agent``) that the
    saved run ``cfg`` does not have; an agent setting is compared as the agent's config holds it."""
    out = {k: (getattr(cfg, k), v) for k, v in typed.items() if getattr(cfg, k) != v}
    if agent and cfg.agent is None:
        out.update({k: (None, v) for k, v in agent.items()})
    elif agent:
        saved = json.loads(json.dumps(cfg.agent.to_dict()))
        given = json.loads(json.dumps(dataclasses.replace(cfg, settings={**saved, **agent}).agent.to_dict()))
        out.update({k: (saved[k], v) for k, v in agent.items() if saved.get(k) != given.get(k)})
    return out


def _main(argv=None) -> int:
    cfg, out, a = setup(argv)
    if a.resume and (out / "results.json").is_file():      # finished: nothing to continue, nothing is written
        _show(json.loads((out / "results.json").read_text()))
        print(f"{PROG}: the run in {out} is finished ({out}/results.json): nothing to resume, nothing was written "
              "(to run it again, use --force instead of --resume)", file=sys.stderr)
        return 0
    if a.force:                                            # the finished run goes; no mix of two runs is left
        for name in ("results.json", "final.npz", "selected.npz"):
            (out / name).unlink(missing_ok=True)
    if not a.resume and checkpoint.exists(out):
        print(f"{PROG}: {out} holds a checkpoint of an earlier run; starting afresh (to continue it instead, add "
              f"--resume)", file=sys.stderr)
    res = run(cfg, out, checkpoint_every=a.checkpoint_every, resume=a.resume)
    _show(res)
    if a.quick:
        steps = f"{cfg.agent.steps:,} steps" if cfg.agent is not None else "no training"
        table1 = config_class(cfg.algo).preset(cfg.preset).steps
        print(f"--quick is a pipeline check ({steps} on {cfg.data_size:,} transitions), not the paper's numbers: "
              f"Table 1's runs take {table1:,} steps on {DEFAULT_SIZE:,}")
    print(f"wrote {out}/results.json ({res['runtime_s']:.0f} s)")
    return 0


def _show(res: dict) -> None:
    """The selected and the final policy's numbers of a run's results."""
    for key in ("selected", "final"):
        m = res[key]
        print(f"{key:>8}: CVaR_0.1 {m['cvar_0.1']:8.1f}  mean {m['mean']:8.1f}  duration {m['duration']:6.1f}"
              + (f"  risky fraction {m['risky_fraction']:.3f}" if "risky_fraction" in m else "")
              + (f"  (step {m['step']})" if "step" in m else ""))


def main(argv=None) -> int:
    return cli.command(_main, argv, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(main())
