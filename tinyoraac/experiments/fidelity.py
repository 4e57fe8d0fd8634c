"""Does the critic know the tail? A trained agent's learned Z(s, π(s); τ) against rollouts of π from the same state.

O-RAAC's actor maximises the CVaR_0.1 of its critic's distribution (eq. 5-7, Section 3): it can avoid a risk only
if the critic has learned the lower tail that risk puts into the return. This check measures it. At dataset
states in the risky region (the risk variable above its threshold) and in the safe region, it sets

  * the **learned** distribution, Z_w(s, π(s); τ) at 200 quantile levels τ (its mean is the area under the
    quantile function, its CVaR_0.1 the average over τ ≤ 0.1, eq. 7), beside
  * the **true** one: the discounted returns Σ_t γ^t r_t of ``episodes`` rollouts of the same deterministic policy
    from the very same physical state (the dataset stores MuJoCo's qpos and qvel before each step, ``StartAt``
    resets the env into them), cut after ``max_steps`` steps where γ^t is negligible; the penalties are their
    only randomness.

Per group of states it reports the learned and true mean and CVaR_0.1 (averages over the states), the true gap
mean − CVaR_0.1 (what the risk costs in the tail), the share of that gap the critic has learned, and the CVaR_0.1
error as a share of the gap. A critic without the tail has a learned gap near the width of its quantile
function's noise and a CVaR_0.1 far above the truth; one with the tail captures most of the gap.

The command is ``python -m tinyoraac.fidelity RUN_DIR`` (``tinyoraac/fidelity.py``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np

from .. import data, nn
from ..envs.mujoco import make_env, risk_variable, RiskSpec
from ..metrics import cvar
from ..training import evaluate
from ..utils import TinyOraacError
from .algorithms import ALGORITHMS
from .offline import saved_config

TAU = (np.arange(200) + 0.5) / 200      # (200,) the quantile levels at which a critic is read
TAIL = 2e-3                             # rollouts stop once γ^t falls below this (γ = 0.9: 59 steps)
ALPHA = 0.1                             # the CVaR level of the check (Table 1's)


class StartAt(gym.Wrapper):
    """The dataset's env, reset into a MuJoCo state (qpos, qvel) given by ``at``: rollouts from s instead of s0.

    ``env.reset(seed=...)`` still seeds the episode's penalty draws (``envs.mujoco.StochasticReward``); the state
    is set after it, and the observation returned is the env's own observation of that state."""

    def __init__(self, env, qpos, qvel):
        super().__init__(env)
        self.at(qpos, qvel)

    def at(self, qpos, qvel) -> None:
        """Start the next episodes from (qpos, qvel)."""
        self.qpos, self.qvel = np.asarray(qpos, np.float64), np.asarray(qvel, np.float64)

    def reset(self, **kwargs):
        _, info = self.env.reset(**kwargs)
        self.env.unwrapped.set_state(self.qpos, self.qvel)
        return self.env.unwrapped._get_obs(), info


def load_agent(folder, which: str = "selected"):
    """(config, agent, state) of a finished ``offline.run`` folder: its ``selected.npz`` or ``final.npz``; an error
    before anything is loaded when the run has no distributional critic or has not finished."""
    folder = Path(folder)
    cfg = saved_config(folder)
    agent = ALGORITHMS[cfg.algo].agent
    if agent is None or agent.quantiles is None:
        raise TinyOraacError(f"{folder}: {cfg.algo} has no distributional critic to check (O-RAAC's family has)")
    if not (folder / f"{which}.npz").is_file():
        raise TinyOraacError(f"{folder / (which + '.npz')} is missing: the run has not finished")
    saved = nn.load(folder / f"{which}.npz")
    S, A = saved["s_mean"].shape[0], saved["params"]["actor"][-1]["W"].shape[1]      # the actor's output is (A,)
    state = agent.init(cfg.agent, S, A, -1.0, 1.0, np.random.default_rng(0), saved["s_mean"], saved["s_std"])
    state.params.update(saved["params"])
    return cfg, agent, state


def pick_states(ds: dict, n: int, seed: int = 0) -> dict:
    """Indices of ``n`` dataset states in the risky region (risk variable above the threshold) and ``n`` in the
    safe region, drawn without replacement with ``seed``: {"risky": (n,), "safe": (n,)}."""
    if "infos/qpos" not in ds or "infos/qvel" not in ds:
        raise TinyOraacError("the dataset has no infos/qpos and infos/qvel (MuJoCo states): only datasets made "
                             "by tinyoraac.data store them")
    spec = RiskSpec.from_dict(ds["metadata"]["risk"])
    x = risk_variable(spec, ds["observations"])                      # (T,)
    rng = np.random.default_rng(seed)
    out = {}
    for group, where in (("risky", x > spec.threshold), ("safe", x <= spec.threshold)):
        pool = np.flatnonzero(where)
        if len(pool) < n:
            raise TinyOraacError(f"the dataset has {len(pool)} {group} states, fewer than the {n} asked for")
        out[group] = np.sort(rng.choice(pool, n, replace=False))
    return out


def rollout_returns(envs: list, act, qpos, qvel, gamma: float, max_steps: int,
                    seed: int = evaluate.FINAL_SEED) -> np.ndarray:
    """Discounted returns (len(envs),) of the policy ``act`` from the MuJoCo state (qpos, qvel), one episode per
    ``StartAt`` env, episode i with penalty draws seeded ``seed + i``: samples of the Z(s, π(s)) a critic should
    have learned."""
    for env in envs:
        env.at(qpos, qvel)
    return evaluate.rollouts(envs, act, seed=seed, gamma=gamma, max_steps=max_steps)["discounted"]


def horizon(gamma: float) -> int:
    """Steps after which γ^t < TAIL: the rollouts' length (the return beyond it is below TAIL / (1 − γ) per unit
    of reward)."""
    return 1 if gamma <= 0 else 10_000 if gamma >= 1 else max(1, math.ceil(math.log(TAIL) / math.log(gamma)))


def learned(agent, state, s) -> np.ndarray:
    """The learned quantile functions Z(s, π(s); τ) at the levels TAU for the policy's own actions: (n, 200)."""
    s = np.asarray(s, np.float32)
    return agent.quantiles(state, s, agent.act(state, s), np.tile(TAU, (len(s), 1)).astype(np.float32))


def group_summary(z: np.ndarray, G: np.ndarray) -> dict:
    """Learned quantiles z (n, 200) and true returns G (n, episodes) of n states: the group's averages and shares,
    and both quantile functions averaged over the states at the levels TAU (200,), for the figure."""
    lm, lc = z.mean(1), z[:, TAU < ALPHA].mean(1)                            # (n,) learned mean, CVaR_0.1 (eq. 7)
    tm, tc = G.mean(1), np.array([cvar(g, ALPHA) for g in G])                # (n,) true mean, CVaR_0.1
    out = {"states": int(len(z)), "learned_mean": float(lm.mean()), "learned_cvar": float(lc.mean()),
           "true_mean": float(tm.mean()), "true_cvar": float(tc.mean()),
           # the quantile functions averaged over the states (their mean and CVaR are the averages above)
           "learned_quantiles": z.mean(0), "true_quantiles": np.quantile(G, TAU, axis=1, method="inverted_cdf").mean(1)}
    out["true_gap"] = out["true_mean"] - out["true_cvar"]                    # what the risk costs in the tail
    out["learned_gap"] = out["learned_mean"] - out["learned_cvar"]
    out["cvar_error"] = out["learned_cvar"] - out["true_cvar"]               # > 0: the critic is too optimistic
    out["mean_error"] = out["learned_mean"] - out["true_mean"]
    out["abs_cvar_error"] = float(np.mean(np.abs(lc - tc)))                  # per state, then averaged
    if out["true_gap"] > 1e-6:
        out["captured"] = out["learned_gap"] / out["true_gap"]
        out["cvar_error_share"] = abs(out["cvar_error"]) / out["true_gap"]
    else:                                  # no tail to learn here: the shares are undefined, and said so
        out["captured"] = out["cvar_error_share"] = None
    return out


def critic_fidelity(agent, state, ds: dict, dataset: str, states: int = 24, episodes: int = 100,
                    seed: int = 0, max_steps: int | None = None, progress=None) -> dict:
    """The check on ``states`` risky and ``states`` safe dataset states (``pick_states`` with ``seed``).

    Returns ``{"risky": group_summary, "safe": group_summary, "per_state": [{index, group, v, learned_mean,
    learned_cvar, true_mean, true_cvar}], "gamma", "episodes", "max_steps", "states"}``; ``progress(k, n)`` is
    called after each state. Costs 2 · states · episodes · max_steps env steps (48 · 100 · 59 ≈ 280k, about 20 s
    of an idle core for HalfCheetah, docs/critic.md)."""
    if states < 1 or episodes < 1:
        raise TinyOraacError(f"the check needs at least one state and one episode, got {states} and {episodes}")
    gamma = float(state.config.gamma)
    max_steps = max_steps or horizon(gamma)
    picks = pick_states(ds, states, seed)
    spec = RiskSpec.from_dict(ds["metadata"]["risk"])
    act = lambda x: agent.act(state, x)
    envs = [StartAt(make_env(dataset), ds["infos/qpos"][0], ds["infos/qvel"][0]) for _ in range(episodes)]
    out: dict = {"gamma": gamma, "episodes": int(episodes), "max_steps": int(max_steps), "states": int(states),
                 "per_state": []}
    done = 0
    for group, idx in picks.items():
        z = learned(agent, state, ds["observations"][idx])                                  # (n, 200)
        G = np.stack([rollout_returns(envs, act, ds["infos/qpos"][i], ds["infos/qvel"][i], gamma, max_steps)
                      for i in idx])                                                       # (n, episodes)
        out[group] = group_summary(z, G)
        for k, i in enumerate(idx):
            out["per_state"].append({"index": int(i), "group": group,
                                     "x": float(risk_variable(spec, ds["observations"][i])),
                                     "learned_mean": float(z[k].mean()), "learned_cvar": float(z[k, TAU < ALPHA].mean()),
                                     "true_mean": float(G[k].mean()), "true_cvar": cvar(G[k], ALPHA)})
        done += len(idx)
        if progress:
            progress(done, 2 * states)
    return out


def check_run(folder, which: str = "selected", states: int = 24, episodes: int = 100, seed: int = 0,
              dataset: dict | None = None) -> dict:
    """``critic_fidelity`` of a finished run folder's ``which`` checkpoint, with the run's identity added."""
    cfg, agent, state = load_agent(folder, which)       # refused here, before a dataset is made or loaded
    ds = dataset if dataset is not None else data.load(cfg.dataset, size=cfg.data_size, seed=cfg.data_seed)
    out = critic_fidelity(agent, state, ds, cfg.dataset, states=states, episodes=episodes, seed=seed)
    out.update(dataset=cfg.dataset, algo=cfg.algo, seed=cfg.seed, which=which, run=cfg.to_dict())
    results = Path(folder) / "results.json"
    if which == "selected" and results.is_file():     # the step the protocol selected, where the run says it
        out["step"] = json.loads(results.read_text())["selected"].get("step")
    return out
