"""Behaviour policies trained by the project: Augmented Random Search (Mania, Guy & Recht 2018), NumPy only.

The paper's offline experiments (Section 4.2) use D4RL's *medium* and *expert* data, which were collected with
SAC policies. D4RL needs mujoco-py and downloads at run time, so tinyoraac trains its own behaviour policies
with ARS V2-t and ships them under ``tinyoraac/policies/``:

    a = clip(M (s − μ) / σ, −1, 1)         M (A, S) linear weights, μ, σ running state statistics

or, with ``hidden`` H > 0, a one-hidden-layer tanh MLP whose weights are one flat vector θ that ARS perturbs
like M (``policies.py``; Walker2d's shipped policies are an MLP, H = 32).

One ARS iteration (Algorithm 2 of Mania et al., version V2-t):
  1. draw N directions δ_k (A, S) ~ N(0, I) and roll out M ± ν δ_k (one episode each, μ, σ frozen);
  2. keep the top b directions by max(r⁺_k, r⁻_k); σ_R = std of those 2b returns;
  3. M ← M + α / (b σ_R) Σ_k (r⁺_k − r⁻_k) δ_k;
  4. update μ, σ with every state visited in the iteration.
Hopper and Walker2d train on the reward minus the alive bonus (``shift``, as in the ARS paper); HalfCheetah's
training episodes end when it flips (|rooty| > 1 rad), otherwise half of them are run on its back.

As in D4RL, **expert** = the best snapshot of a run, **medium** = the snapshot closest to 0.4 × the expert's
return (D4RL's medium is about one third to one half of expert). Returns reported are those of the
deterministic policy on the plain gymnasium task (no stochastic penalty) over the episode length the datasets
use (500 steps Hopper / Walker2d, 200 steps HalfCheetah).

Rollouts run in a pool of worker processes. Every episode's reset seed is drawn by the parent from one
``np.random.Generator``, so a seed gives the same policy whatever the number of workers.

Retrain the shipped policies with ``python -m tinyoraac.behavior train hopper --seed 0`` (see ``PRESETS``;
choosing and saving the snapshots is ``ship.py``).
"""
from __future__ import annotations

import multiprocessing as mp
import signal
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..lib.fields import setting
from ..training import checkpoint
from .policies import LinearPolicy, MLPPolicy, forward, init_params, load_policy
from ..utils import Progress, TinyOraacError, TrainingInterrupted, as_generator, interrupt_between_steps

__all__ = ["ARSConfig", "PRESETS", "LinearPolicy", "MLPPolicy", "load_policy", "train"]

ENV_IDS = {"hopper": "Hopper-v5", "walker2d": "Walker2d-v5", "halfcheetah": "HalfCheetah-v5"}
HORIZONS = {"hopper": 500, "walker2d": 500, "halfcheetah": 200}


@dataclass
class ARSConfig:
    env: str = setting("hopper", "hopper | walker2d | halfcheetah")
    seed: int = setting(0, "seeds directions and every episode's reset")
    iterations: int = setting(300, "ARS iterations (each runs 2 N episodes)")
    n_directions: int = setting(8, "N: directions per iteration")
    top: int = setting(4, "b: best directions kept for the update")
    step_size: float = setting(0.02, "α")
    noise: float = setting(0.025, "ν: exploration noise on the weights")
    shift: float = setting(1.0, "subtracted from every training reward (alive bonus)")
    flip_limit: float = setting(0.0, "end a training episode when |obs[1]| exceeds this (0 = never)")
    eval_every: int = setting(10, "evaluate (and snapshot) every this many iterations")
    eval_episodes: int = setting(5, "episodes per evaluation")
    workers: int = setting(2, "rollout processes")
    hidden: int = setting(0, "0: linear policy; H > 0: one hidden layer of H tanh units")
    speed_cap: float = setting(0.0, "> 0: forward velocity above this earns nothing in training (a gait's speed)")
    action_noise: float = setting(0.0, "std of Gaussian noise on training and selection actions (0 = none)")
    speed_lo: float = setting(0.0, "the lowest target speed v* of a speed-knob policy (with --speed-hi > 0)")
    speed_hi: float = setting(0.0, "> 0: the policy takes a target speed v* in [speed_lo, speed_hi] as an extra "
                                   "input and is rewarded for tracking it (a speed knob; see ars.rollout)")
    speed_switch: float = setting(0.01, "per-step probability that a training episode redraws its v*")

    @property
    def conditioned(self) -> bool:
        return self.speed_hi > 0


# Settings that produced the shipped policies (probed: see docs/datasets.md).
PRESETS = {
    "hopper": ARSConfig(env="hopper", iterations=600, n_directions=8, top=4, step_size=0.02, noise=0.025),
    "walker2d": ARSConfig(env="walker2d", iterations=800, n_directions=16, top=8, step_size=0.02, noise=0.03,
                          hidden=32),  # the linear policy (hidden=0) stayed near 1000 (docs/datasets.md)
    "halfcheetah": ARSConfig(env="halfcheetah", iterations=800, n_directions=16, top=8, step_size=0.02,
                             noise=0.03, shift=0.0, flip_limit=1.0, eval_episodes=10),
}


# ---------------------------------------------------------------------------------------------------------------
# Rollouts (run in worker processes; one env per process)
# ---------------------------------------------------------------------------------------------------------------
_ENV = None


def _make_raw_env(env: str):
    import gymnasium as gym
    return gym.make(ENV_IDS[env]).unwrapped  # no TimeLimit / checker wrappers: we count steps ourselves


def _init_worker(env: str) -> None:
    global _ENV
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the trainer's to handle, between iterations
    _ENV = _make_raw_env(env)


def rollout(env, M, mean, std, horizon: int, seed: int, cfg: ARSConfig):
    """One episode of the policy with parameters ``M`` (linear, or the MLP's θ when ``cfg.hidden`` > 0).

    The training reward is r − shift − max(0, v − speed_cap) (v the forward velocity; no cap when 0), with
    ``cfg.action_noise`` on the actions (drawn from ``default_rng([seed, 1])``) and the episode cut at
    ``cfg.flip_limit``. A speed-knob policy (``cfg.conditioned``) sees [s, v*] and its forward reward v is
    replaced by the tent v* − |v − v*| (v below v* earns v, above it loses), v* drawn uniformly in
    [speed_lo, speed_hi] at the start and again with probability ``speed_switch`` per step
    (``default_rng([seed, 2])``). Returns (training return, steps, Σx, Σx² of the inputs x, the same return
    without the shift, true return of r)."""
    obs, _ = env.reset(seed=int(seed))
    total = scored = true_total = 0.0
    s_sum, s_sq = np.zeros_like(mean), np.zeros_like(mean)
    noise = np.random.default_rng([int(seed), 1]) if cfg.action_noise else None
    knob = np.random.default_rng([int(seed), 2]) if cfg.conditioned else None
    v_star = knob.uniform(cfg.speed_lo, cfg.speed_hi) if knob else 0.0
    for t in range(horizon):
        if knob is not None and t and knob.random() < cfg.speed_switch:
            v_star = knob.uniform(cfg.speed_lo, cfg.speed_hi)
        x = np.append(obs, v_star) if knob is not None else obs
        s_sum += x
        s_sq += x * x
        a = forward(M, (x - mean) / std, cfg.hidden)
        if noise is not None:
            a = np.clip(a + cfg.action_noise * noise.standard_normal(a.shape), -1.0, 1.0)
        obs, r, terminated, _, info = env.step(a)
        v = info["x_velocity"]
        capped = r - v + v_star - abs(v - v_star) if knob is not None else \
            r - max(0.0, v - cfg.speed_cap) if cfg.speed_cap else r
        total += capped - cfg.shift
        scored += capped
        true_total += r
        if terminated or (cfg.flip_limit and abs(obs[1]) > cfg.flip_limit):
            return total, t + 1, s_sum, s_sq, scored, true_total
    return total, horizon, s_sum, s_sq, scored, true_total


def _pair_task(args):
    M, mean, std, delta, horizon, seed, cfg = args
    plus = rollout(_ENV, M + cfg.noise * delta, mean, std, horizon, seed, cfg)
    minus = rollout(_ENV, M - cfg.noise * delta, mean, std, horizon, seed, cfg)
    return plus, minus


def _eval_task(args):
    M, mean, std, horizon, seed, cfg, key = args
    return rollout(_ENV, M, mean, std, horizon, seed, cfg)[key]


def make_pool(env: str, workers: int):
    """A process pool whose workers each hold one ``env`` (fork on Linux: cheap to start)."""
    ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    return ctx.Pool(workers, initializer=_init_worker, initargs=(env,))


def evaluate(pool, M, mean, std, horizon: int, seeds, cfg: ARSConfig, scored: bool = True) -> np.ndarray:
    """Returns of the policy, one per reset seed: by the training rules without the shift (``scored``: what
    selection compares: capped speed, action noise, flip limit), or the plain gymnasium return of r."""
    key = 4 if scored else 5
    return np.array(pool.map(_eval_task, [(M, mean, std, horizon, int(s), cfg, key) for s in seeds]))


# ---------------------------------------------------------------------------------------------------------------
# ARS V2-t
# ---------------------------------------------------------------------------------------------------------------
def _save(folder, cfg, it, rng, M, mean, std, stats, steps, eval_seeds, history, snapshots) -> None:
    tree = {"M": M, "mean": mean, "std": std, "s_sum": stats[1], "s_sq": stats[2], "eval_seeds": eval_seeds,
            "snapshots": [{"M": m, "mean": a, "std": b} for m, a, b, _, _ in snapshots]}
    meta = {"config": asdict(cfg), "iteration": it, "rng": rng.bit_generator.state, "n": stats[0],
            "steps": steps, "history": history, "snapshot_scores": [(r, t) for *_, r, t in snapshots]}
    checkpoint.save_raw(folder, tree, meta)


def _load(folder, cfg, rng):
    tree, meta = checkpoint.load_raw(folder)
    if {"hidden": 0, **meta["config"]} != asdict(cfg):  # runs saved before ``hidden`` existed were linear
        raise checkpoint.CheckpointMismatch(f"{folder} holds an ARS run with other settings: {meta['config']}")
    rng.bit_generator.state = meta["rng"]
    snaps = [(d["M"], d["mean"], d["std"], r, t) for d, (r, t) in zip(tree.get("snapshots", []),
                                                                         meta["snapshot_scores"])]
    return (meta["iteration"], tree["M"], tree["mean"], tree["std"], (meta["n"], tree["s_sum"], tree["s_sq"]),
            meta["steps"], tree["eval_seeds"], meta["history"], snaps)


def train(cfg: ARSConfig, verbose: bool = True, checkpoint_dir=None, checkpoint_every: int = 10,
          resume: bool = False) -> dict:
    """Run ARS; returns ``{"config", "history": [...], "snapshots": [(M, mean, std, eval_return, steps)]}``
    (M: the (A, S) linear weights, or the MLP's flat θ when ``cfg.hidden`` > 0).

    With ``checkpoint_dir`` the run is saved every ``checkpoint_every`` iterations and on Ctrl-C (between
    iterations); ``resume=True`` continues it and ends with exactly the weights of an uninterrupted run.
    """
    if cfg.env not in ENV_IDS:
        raise TinyOraacError(f"unknown env {cfg.env!r}; choose one of {sorted(ENV_IDS)}")
    if cfg.hidden < 0:
        raise TinyOraacError(f"hidden={cfg.hidden} must be 0 (linear) or a number of hidden units")
    if not 0 < cfg.top <= cfg.n_directions:
        raise TinyOraacError(f"top b={cfg.top} must be in 1..N={cfg.n_directions}")
    rng = as_generator(cfg.seed)
    horizon = HORIZONS[cfg.env]
    probe = _make_raw_env(cfg.env)
    S, A = probe.observation_space.shape[0] + cfg.conditioned, probe.action_space.shape[0]   # [s, v*]
    mean, std = np.zeros(S), np.ones(S)
    n, s_sum, s_sq = 0, np.zeros(S), np.zeros(S)
    eval_seeds = rng.integers(2**31, size=cfg.eval_episodes)  # the same episodes at every evaluation
    M = init_params(S, A, cfg.hidden, rng)  # linear: zeros, no draw
    history, snapshots, steps, t0, start = [], [], 0, time.time(), 0
    if resume and checkpoint.exists(checkpoint_dir):
        start, M, mean, std, (n, s_sum, s_sq), steps, eval_seeds, history, snapshots = _load(checkpoint_dir, cfg, rng)
    with make_pool(cfg.env, cfg.workers) as pool, Progress(cfg.iterations, f"ARS {cfg.env}",
                                                          enabled=verbose) as bar, interrupt_between_steps() as ctrl_c:
        bar.update(start)
        for it in range(start, cfg.iterations + 1):
            if checkpoint_dir is not None and it > start and (it % checkpoint_every == 0 or ctrl_c.requested):
                _save(checkpoint_dir, cfg, it, rng, M, mean, std, (n, s_sum, s_sq), steps, eval_seeds, history,
                      snapshots)
            if ctrl_c.requested:
                raise TrainingInterrupted(it, checkpoint_dir)
            if it % cfg.eval_every == 0 or it == cfg.iterations:
                # selection uses the training episodes' end rule: a cheetah that flips scores low
                rets = evaluate(pool, M, mean, std, horizon, eval_seeds, cfg)
                ret = float(np.mean(rets))
                snapshots.append((M.copy(), mean.copy(), std.copy(), ret, steps))
                history.append({"iteration": it, "steps": steps, "eval_return": ret,
                                "seconds": time.time() - t0})
                bar.update(0, eval_return=ret, steps=steps)
            if it == cfg.iterations:
                break
            deltas = rng.standard_normal((cfg.n_directions, *M.shape))
            seeds = rng.integers(2**31, size=cfg.n_directions)
            tasks = [(M, mean, std, deltas[k], horizon, int(seeds[k]), cfg) for k in range(cfg.n_directions)]
            results = pool.map(_pair_task, tasks)
            r_plus = np.array([p[0] for p, _ in results])
            r_minus = np.array([m[0] for _, m in results])
            for pair in results:  # merged in direction order: reproducible sums
                for _, t, ss, sq, *_ in pair:
                    n, s_sum, s_sq = n + t, s_sum + ss, s_sq + sq
                    steps += t
            top = np.argsort(-np.maximum(r_plus, r_minus), kind="stable")[:cfg.top]
            sigma_r = np.std(np.concatenate([r_plus[top], r_minus[top]])) + 1e-8
            M = M + cfg.step_size / (cfg.top * sigma_r) * np.einsum("k,k...->...", r_plus[top] - r_minus[top],
                                                                    deltas[top])
            mean = s_sum / n
            var = s_sq / n - mean**2
            std = np.where(var > 1e-8, np.sqrt(np.maximum(var, 1e-8)), 1.0)
            bar.update(1)
    return {"config": asdict(cfg), "history": history, "snapshots": snapshots}

