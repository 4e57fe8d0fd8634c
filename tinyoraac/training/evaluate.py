"""Batched evaluation: many episodes at once, the policy called once per time step for all of them.

``rollouts(envs, policy, seed)`` runs one episode in each of ``n`` gymnasium envs side by side: at every time
step the observations of the episodes still running are stacked into an (n_active, S) array, ``policy`` maps
it to (n_active, A) actions, and each env steps. Episode i is reset with ``seed + i``, so the same seed gives
the same returns. It works for any gymnasium env (the car, the MuJoCo wrappers); the risk counts read
``info["risky"]`` (missing: never risky).

``summary(result)`` gives the numbers of the paper's tables: CVaR_0.1 and mean of the returns
(``metrics.summarize``), mean duration (steps) and the mean number of risky steps per episode: steps whose
*next* state is risky (``info["risky"]`` of the step), i.e. the risky time points among s_1 … s_T, which is what
Table 2's "Risky Steps" counts. ``risk_histogram`` puts the states a policy visits beside a dataset's on the
risk variable (the paper's figure "medium_hist").
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..metrics import summarize
from ..utils import TinyOraacError

# Episode seeds of the offline protocol (offline.py): training-time evaluations, final evaluations (+1000 per
# training seed); the reference check of the datasets (data/tradeoff.py) uses the final ones.
EVAL_SEED, FINAL_SEED = 100_000, 200_000


def rollouts(envs: Sequence, policy: Callable[[np.ndarray], np.ndarray], seed: int = 0,
             max_steps: int | None = None, record: bool = False, gamma: float | None = None) -> dict:
    """One episode per env in ``envs``, batched over envs. ``policy``: obs (n, S) -> actions (n, A).

    Returns ``{"returns" (n,), "lengths" (n,) int, "risky" (n,) int, "penalties" (n,), "terminated" (n,) bool}``
    and, with ``record``, ``"obs"`` (n, L+1, S) and ``"actions"`` (n, L, A) padded with NaN after each episode's
    end (L the longest episode). ``max_steps`` stops (truncates) every episode after that many steps. With
    ``gamma``, also ``"discounted"`` (n,) = Σ_t γ^t r_t, the quantity a critic learns.
    """
    n = len(envs)
    if n == 0:
        raise TinyOraacError("rollouts needs at least one environment")
    obs = np.stack([np.asarray(env.reset(seed=int(seed) + i)[0], np.float32) for i, env in enumerate(envs)])
    returns, penalties, discounted = np.zeros(n), np.zeros(n), np.zeros(n)
    lengths, risky = np.zeros(n, int), np.zeros(n, int)
    terminated = np.zeros(n, bool)
    active = np.ones(n, bool)
    obs_log, act_log = [obs.copy()], []
    while active.any():
        idx = np.flatnonzero(active)                                           # (n_active,)
        actions = np.asarray(policy(obs[idx]), np.float32).reshape(len(idx), -1)  # (n_active, A)
        if record:
            step_actions = np.full((n, actions.shape[1]), np.nan, np.float32)
            step_actions[idx] = actions
            act_log.append(step_actions)
        for j, i in enumerate(idx):
            o, r, term, trunc, info = envs[i].step(actions[j])
            obs[i] = o
            returns[i] += r
            discounted[i] += (gamma or 0.0) ** lengths[i] * r
            lengths[i] += 1
            risky[i] += bool(info.get("risky", False))
            penalties[i] += float(info.get("penalty", 0.0))
            if term or trunc or (max_steps is not None and lengths[i] >= max_steps):
                active[i], terminated[i] = False, bool(term)
        if record:
            step_obs = obs.copy()
            step_obs[~active & (lengths < len(act_log))] = np.nan             # finished before this step
            obs_log.append(step_obs)
    out = {"returns": returns, "lengths": lengths, "risky": risky, "penalties": penalties,
           "terminated": terminated}
    if gamma is not None:
        out["discounted"] = discounted
    if record:
        out["obs"] = np.stack(obs_log, axis=1)                                 # (n, L+1, S)
        out["actions"] = np.stack(act_log, axis=1)                             # (n, L, A)
    return out


def evaluate(make_env: Callable[[], object], policy: Callable, episodes: int = 100, seed: int = 0,
             **kwargs) -> dict:
    """``rollouts`` on ``episodes`` fresh envs from ``make_env()``."""
    return rollouts([make_env() for _ in range(int(episodes))], policy, seed, **kwargs)


def summary(result: dict, alpha: float = 0.1) -> dict:
    """``{"cvar_0.1", "mean", "n", "duration", "risky_steps"}`` of a ``rollouts`` result (episode means)."""
    out = summarize(result["returns"], alpha)
    out["duration"] = float(np.mean(result["lengths"]))
    out["risky_steps"] = float(np.mean(result["risky"]))
    return out


def risk_histogram(ds: dict, obs=None, bins: int = 60) -> dict:
    """Histogram of the risk variable (signed: velocity, or pitch) of the dataset's next states and, given
    rollout observations ``obs`` (n, L+1, S; NaN-padded), of the states a policy visits, on the same bins.
    The data for the paper's figure "medium_hist"; the safe region is ``x ≤ threshold`` (|x| for pitch).

    The bins span [lo, hi] (the data's 0.1 % and 99.9 % quantiles, widened to show the threshold); a value
    beyond them is counted in the edge bin it lies past (``data``, ``policy``), and also in ``data_outside`` /
    ``policy_outside`` = [below lo, above hi], so that a plot can take it out of the edge bins: the edge bins
    minus these are the in-range counts, and ``sum(bins)`` is the number of finite values."""
    risk = ds["metadata"]["risk"]
    index = risk["index"]
    x_data = np.asarray(ds["next_observations"])[:, index]
    lo, hi = np.quantile(x_data, [0.001, 0.999])
    thr = risk["threshold"]
    lo, hi = min(lo, -1.25 * thr) if risk["two_sided"] else min(lo, 0.75 * thr), max(hi, 1.25 * thr)
    edges = np.linspace(lo, hi, bins + 1)
    out = {"edges": edges, "data": np.histogram(np.clip(x_data, lo, hi), edges)[0],
           "threshold": risk["threshold"], "two_sided": risk["two_sided"], "variable": risk.get("name", ""),
           "data_outside": _outside(x_data, lo, hi)}
    if obs is not None:
        x = np.asarray(obs)[:, 1:, index].ravel()            # (n·L,) the states reached by the steps
        out["policy"] = np.histogram(np.clip(x[np.isfinite(x)], lo, hi), edges)[0]
        out["policy_outside"] = _outside(x, lo, hi)
    return out


def _outside(x, lo: float, hi: float) -> list:
    """[number of finite values below lo, number above hi]."""
    x = np.asarray(x)
    x = x[np.isfinite(x)]
    return [int(np.sum(x < lo)), int(np.sum(x > hi))]
