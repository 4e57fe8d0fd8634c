"""Shipping behaviour policies: pick the snapshots of an ARS run (``ars.train``) and save them, and the CLI.

    python -m tinyoraac.behavior train hopper --seed 0            # hopper-medium.npz, hopper-expert.npz
    python -m tinyoraac.behavior train hopper --speed-lo 0.8 --speed-hi 2.4 --gait hopper-knob   # one policy
    python -m tinyoraac.behavior show hopper-knob                 # the metadata of a shipped policy

Each saved policy records the command that made it, its return on the plain task (no penalty, no noise) over
``final_episodes`` fresh episodes, and the run's history (``ENV-history.json`` or ``NAME-history.json``).
The run is saved every 10 iterations in ``OUT/checkpoints/NAME-sSEED`` (NAME the gait, else the env); after
Ctrl-C the same command with ``--resume`` continues it, and ends exactly as an uninterrupted run.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .ars import ENV_IDS, HORIZONS, PRESETS, ARSConfig, evaluate, make_pool, train
from .policies import POLICY_DIR, load_policy, make_policy
from ..lib import cli, fields
from ..training import checkpoint
from ..utils import TrainingInterrupted, as_generator, write_json


def pick_snapshots(snapshots, medium_fraction: float = 0.4) -> tuple[int, int]:
    """Indices of (medium, expert): expert = best return; medium = closest to ``medium_fraction`` × expert."""
    rets = np.array([s[3] for s in snapshots])
    expert = int(np.argmax(rets))
    cand = np.arange(1, expert + 1) if expert > 0 else np.array([0])  # snapshot 0 is the untrained policy
    medium = int(cand[np.argmin(np.abs(rets[cand] - medium_fraction * rets[expert]))])
    return medium, expert


def train_and_ship(cfg: ARSConfig, out_dir=POLICY_DIR, final_episodes: int = 20, verbose: bool = True,
                   checkpoint_dir=None, resume: bool = False, gait: str | None = None) -> dict:
    """Train, pick medium and expert, re-evaluate them on ``final_episodes`` fresh episodes, save both ``.npz``.

    With ``gait`` (a name such as "hopper-cap0.8"), save only the best snapshot, as ``{gait}.npz``: one gait of
    a two-gait dataset (``envs.mujoco.MAIN_DATASETS``), usually trained with ``speed_cap`` and ``action_noise``."""
    t0 = time.time()
    run = train(cfg, verbose=verbose, checkpoint_dir=checkpoint_dir, resume=resume)
    medium, expert = pick_snapshots(run["snapshots"])
    picks = {gait: expert} if gait else {f"{cfg.env}-medium": medium, f"{cfg.env}-expert": expert}
    rng = as_generator([cfg.seed, 1])  # fresh evaluation episodes, not the ones used for selection
    seeds = rng.integers(2**31, size=final_episodes)
    preset = asdict(PRESETS[cfg.env])
    flags = "".join(f" --{k.replace('_', '-')} {v}" for k, v in asdict(cfg).items()
                    if k not in ("env", "seed", "workers") and v != preset[k])
    command = f"python -m tinyoraac.behavior train {cfg.env} --seed {cfg.seed}{flags}" + (f" --gait {gait}" if gait else "")
    out, plain = {}, replace(cfg, flip_limit=0.0, action_noise=0.0)  # the plain task: no cut, no noise
    with make_pool(cfg.env, cfg.workers) as pool:
        for name, i in picks.items():
            M, mean, std, sel_ret, steps = run["snapshots"][i]
            rets = evaluate(pool, M, mean, std, HORIZONS[cfg.env], seeds, plain, scored=False)
            meta = {"env": cfg.env, "env_id": ENV_IDS[cfg.env], "level": name[len(cfg.env) + 1:],
                    "horizon": HORIZONS[cfg.env],
                    "return_mean": float(rets.mean()), "return_std": float(rets.std()),
                    "return_min": float(rets.min()), "eval_episodes": final_episodes,
                    "selection_return": sel_ret, "iteration": run["history"][i]["iteration"],
                    "env_steps": int(steps), "seed": cfg.seed, "command": command, "config": asdict(cfg)}
            if cfg.conditioned:
                meta["speed_range"] = [cfg.speed_lo, cfg.speed_hi]
            make_policy(M, mean, std, meta, cfg.hidden).save(Path(out_dir) / f"{name}.npz")
            out[name] = meta
    out["history"], out["seconds"] = run["history"], time.time() - t0
    write_json(Path(out_dir) / f"{gait or cfg.env}-history.json", out).chmod(0o644)
    return out


PROG = "python -m tinyoraac.behavior"
FIELDS = [f for f in asdict(ARSConfig()) if f != "env"]     # the options of train, from ARSConfig
POSITIVE = ("iterations", "n_directions", "top", "eval_every", "eval_episodes", "workers")
NONNEGATIVE = ("seed", "hidden", "flip_limit", "speed_cap", "action_noise", "speed_lo", "speed_hi", "speed_switch")
OUT = "runs/behavior"      # train's --out: a folder of the user's, not the installed package's


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description="train the behaviour policies of the datasets (ARS), or show one")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{train,show}", help="what to do")
    t = sub.add_parser("train", help="train ARS and save ENV-medium.npz and ENV-expert.npz (or --gait NAME.npz)",
                       description="Train ARS (options: ARSConfig, defaults: the env's PRESETS) and save the "
                                   "picked snapshots in --out; the run is saved every 10 iterations in "
                                   "OUT/checkpoints/NAME-sSEED and --resume continues it.")
    t.add_argument("env", choices=sorted(ENV_IDS), help="the environment")
    cli.add_fields(t, ARSConfig, names=FIELDS, positive=POSITIVE, nonnegative=NONNEGATIVE)
    _preset_defaults(t)
    t.add_argument("--out", default=OUT, metavar="DIR",
                   help="folder for the policy .npz files; the run's checkpoints go in OUT/checkpoints/ (default: "
                        f"{OUT}, in the working folder; the shipped policies the datasets use are in {POLICY_DIR})")
    t.add_argument("--resume", action="store_true",
                   help="continue the interrupted run of the same command, saved in OUT/checkpoints/")
    t.add_argument("--gait", default=None, metavar="NAME", help="save only the best snapshot, as NAME.npz")
    s = sub.add_parser("show", help="print the metadata of a shipped policy")
    s.add_argument("name", help="a shipped policy (e.g. hopper-expert) or a policy .npz file")
    return p


def _preset_defaults(train: argparse.ArgumentParser) -> None:
    """Each ARSConfig option's help with the default it really has: the env's preset (``PRESETS``), which
    differs between the envs for some fields (``add_fields`` shows ARSConfig's own default)."""
    notes = fields.help_of(ARSConfig)
    for action in train._actions:
        if action.dest in FIELDS:
            values = {env: getattr(PRESETS[env], action.dest) for env in sorted(PRESETS)}
            shown = (f"{next(iter(values.values()))}" if len(set(values.values())) == 1
                     else ", ".join(f"{env} {v}" for env, v in values.items()))
            action.help = f"{notes[action.dest]} (default: {shown})".replace("%", "%%")


def checkpoint_folder(out, cfg: ARSConfig, gait: str | None = None) -> Path:
    """Where ``train`` saves its run: ``OUT/checkpoints/NAME-sSEED`` (NAME the gait, else the env)."""
    return Path(out) / "checkpoints" / f"{gait or cfg.env}-s{cfg.seed}"


def main(argv=None) -> int:
    """``python -m tinyoraac.behavior``: the exit status (2 a wrong invocation, 1 a failure during the work)."""
    return cli.command(_main, argv, prog=PROG)


def _main(argv) -> int:
    """Parse and check the whole invocation (a :class:`cli.UsageError` for a wrong one), then do the work."""
    a = parser().parse_args(argv)
    if a.cmd == "show":
        print(json.dumps(load_policy(_shipped(a.name)).metadata, indent=2))
        return 0
    cfg = replace(PRESETS[a.env], **cli.given(a, ARSConfig, FIELDS))
    _check(cfg)
    if a.gait is not None and (not a.gait.strip() or "/" in a.gait):
        raise cli.UsageError(f"--gait {a.gait!r}: give a policy name such as {cfg.env}-cap1 (no folder)")
    out = cli.check_out(a.out)
    folder = checkpoint_folder(out, cfg, a.gait)
    if a.resume and not checkpoint.exists(folder):
        raise cli.nothing_to_resume(folder, "ARS run")
    try:
        res = train_and_ship(cfg, out_dir=out, checkpoint_dir=folder, resume=a.resume, gait=a.gait)
    except TrainingInterrupted as e:
        raise KeyboardInterrupt(f"interrupted at iteration {e.step}: saved to {folder}; "
                                f"add --resume to the same command to continue") from None
    for name in [k for k in res if k not in ("history", "seconds")]:
        m = res[name]
        print(f"{name}: return {m['return_mean']:.1f} ± {m['return_std']:.1f} "
              f"(iteration {m['iteration']}, {m['env_steps']} steps)")
    print(f"{res['seconds']:.0f} s; the policies are in {out} (show one with: {PROG} show {out}/NAME.npz)")
    return 0


def _shipped(name: str) -> str:
    """``name`` if it is a shipped policy or a policy file; else a UsageError listing the shipped names."""
    path = Path(name) if name.endswith(".npz") else POLICY_DIR / f"{name}.npz"
    if not path.is_file():
        shipped = sorted(p.stem for p in POLICY_DIR.glob("*.npz"))
        raise cli.UsageError(f"no behaviour policy {name!r}; shipped: {', '.join(shipped)} (or a policy .npz file)")
    return name


def _check(cfg: ARSConfig) -> None:
    """The settings ``ars.train`` needs, checked before a process starts (counts and signs: by the parser)."""
    if cfg.top > cfg.n_directions:
        raise cli.UsageError(f"--top {cfg.top}: the best directions kept must be at most --n-directions "
                             f"{cfg.n_directions}")
    for flag, value in (("--step-size", cfg.step_size), ("--noise", cfg.noise)):
        if not value > 0:
            raise cli.UsageError(f"{flag} {value:g}: it must be positive")
    if cfg.speed_switch > 1:
        raise cli.UsageError(f"--speed-switch {cfg.speed_switch:g}: a probability, in [0, 1]")
    if cfg.speed_hi > 0 and cfg.speed_lo > cfg.speed_hi:
        raise cli.UsageError(f"--speed-lo {cfg.speed_lo:g} is above --speed-hi {cfg.speed_hi:g}")
