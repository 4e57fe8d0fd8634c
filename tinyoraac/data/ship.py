"""Shipping behaviour policies: pick the snapshots of an ARS run (``ars.train``) and save them, and the CLI.

    python -m tinyoraac.behavior train hopper --seed 0            # hopper-medium.npz, hopper-expert.npz
    python -m tinyoraac.behavior train hopper --speed-lo 0.8 --speed-hi 2.4 --gait hopper-knob   # one policy
    python -m tinyoraac.behavior show hopper-knob                 # the metadata of a shipped policy

Each saved policy records the command that made it, its return on the plain task (no penalty, no noise) over
``final_episodes`` fresh episodes, and the run's history (``ENV-history.json`` or ``NAME-history.json``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .ars import ENV_IDS, HORIZONS, PRESETS, ARSConfig, evaluate, make_pool, train
from .policies import POLICY_DIR, load_policy, make_policy
from ..utils import TinyOraacError, TrainingInterrupted, as_generator, write_json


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


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m tinyoraac.behavior", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train ARS and save ENV-medium.npz and ENV-expert.npz")
    t.add_argument("env", choices=sorted(ENV_IDS))
    for f, v in asdict(ARSConfig()).items():
        if f != "env":
            t.add_argument(f"--{f.replace('_', '-')}", type=type(v), default=None)
    t.add_argument("--out", default=str(POLICY_DIR), help="folder for the policy .npz files")
    t.add_argument("--checkpoint", default=None, metavar="DIR", help="save the run every 10 iterations in DIR")
    t.add_argument("--resume", action="store_true", help="continue the run saved in --checkpoint DIR")
    t.add_argument("--gait", default=None, metavar="NAME", help="save only the best snapshot, as NAME.npz")
    s = sub.add_parser("show", help="print the metadata of a shipped policy")
    s.add_argument("name", help="e.g. hopper-expert")
    a = p.parse_args(argv)
    if a.cmd == "show":
        print(json.dumps(load_policy(a.name).metadata, indent=2))
        return
    overrides = {f: getattr(a, f) for f in asdict(ARSConfig()) if f != "env" and getattr(a, f) is not None}
    try:
        res = train_and_ship(replace(PRESETS[a.env], **overrides), out_dir=a.out, checkpoint_dir=a.checkpoint,
                             resume=a.resume, gait=a.gait)
    except TrainingInterrupted as e:
        print(f"\n{e} (add --resume to the same command)", file=sys.stderr)
        raise SystemExit(130)
    except TinyOraacError as e:
        raise SystemExit(f"error: {e}")
    for name in [k for k in res if k not in ("history", "seconds")]:
        m = res[name]
        print(f"{name}: return {m['return_mean']:.1f} ± {m['return_std']:.1f} "
              f"(iteration {m['iteration']}, {m['env_steps']} steps)")
    print(f"{res['seconds']:.0f} s")


