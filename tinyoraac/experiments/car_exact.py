"""Exact return distributions on the car, and one step of per-state CVaR policy improvement with them.

The car's dynamics are deterministic (``envs/car.py``); its only randomness is the fine, 25·B_t with
B_t ~ Bernoulli(0.2) i.i.d., charged at every step taken with v_t > 1. So a deterministic policy's discounted
return from a state is a constant plus a weighted sum of independent Bernoullis,

    G = Σ_t γ^t (−10) + γ^(T−1)·370·1{goal reached} − Σ_{t fined} 25 γ^t B_t,

whose distribution is finite and computed here exactly (the weighted sums are enumerated, atoms merged to
1e-9). CVaR_α is Acerbi's formula (paper eq. 7) on that distribution, so nothing is sampled.

``improvement(policy)`` runs along the policy's own trajectory and, at every state s_t, compares the exact
CVaR_α of Z^π(s_t, a) = "take a, then follow π" over a grid of actions: the greedy step RAAC's actor takes at
every state when its critic is exact (paper eq. 5 with the true Z instead of Z_w). It answers whether a policy
is a fixed point of per-state CVaR improvement, e.g.

    python -m tinyoraac.car_exact            # full throttle and the speed-saturating policy, γ = 0.99

prints that under full throttle coasting (a = 0) at v = 0.9 and v = 1.0 beats accelerating by about 8 in
discounted CVaR_0.1 (and by about 5 in the mean), so full throttle is *not* a fixed point of exact per-state
improvement, while the saturating policy is one, for the CVaR *and* the mean. It then prints the exact mean and
CVaR of two policy families (``families``) and shows that Z^π(s, a) is a step function of a (``action_profile``).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..envs.car import DT, FINE, FINE_PROB, GOAL, GOAL_REWARD, MAX_STEPS, SPEED_LIMIT, STEP_REWARD, dynamics
from ..metrics import distribution_cvar
from ..utils import TinyOraacError

Policy = Callable[[float, float], float]   # (x, v) -> a


def full_throttle(x: float, v: float) -> float:
    """a ≡ 1: the risk-neutral optimum (Table 2's D4PG: 24 / 13 steps)."""
    return 1.0


def hold(c: float) -> Policy:
    """Accelerate to speed c and hold it: a = clip((c − v)/Δt, −1, 1), the action that reaches c in one step."""
    return lambda x, v: float(np.clip((c - v) / DT, -1.0, 1.0))


def saturate(x: float, v: float) -> float:
    """Accelerate to v = 1 and hold it (``hold(1.0)``): the CVaR-optimal policy the paper's RAAC learns."""
    return hold(SPEED_LIMIT)(x, v)


def constant(c: float) -> Policy:
    """a ≡ c: constant throttle (c = 1 is full throttle)."""
    return lambda x, v: float(c)


def path(policy: Policy, x: float = 0.0, v: float = 0.0, first=None, gamma: float = 0.99, t0: int = 0):
    """Follow ``policy`` from (x, v) at time t0 (``first``: the first action instead of the policy's).

    Returns ``(base, weights, T)``: the discounted return without fines, the discount weights γ^t of the fined
    steps (relative to t0), and the number of steps T (the episode ends at the goal or at MAX_STEPS)."""
    base, weights, a = 0.0, [], policy(x, v) if first is None else first
    for k in range(MAX_STEPS - t0):
        g = gamma ** k
        if v > SPEED_LIMIT:
            weights.append(g)
        x, v = dynamics(x, v, a)
        base += g * STEP_REWARD
        if x >= GOAL:
            return base + g * GOAL_REWARD, np.array(weights), k + 1
        a = policy(x, v)
    return base, np.array(weights), MAX_STEPS - t0


def distribution(base: float, weights) -> tuple[np.ndarray, np.ndarray]:
    """Atoms and probabilities of base − FINE·Σ_i w_i B_i, B_i ~ Bernoulli(FINE_PROB) i.i.d. (sorted)."""
    weights = np.asarray(weights, np.float64)
    if weights.size > 24:
        raise TinyOraacError(f"{weights.size} fined steps: exact enumeration would need 2^{weights.size} "
                             f"atoms; this tool is for policies that reach the goal in a few dozen steps")
    atoms = {0.0: 1.0}
    for w in weights:                            # convolve with one Bernoulli fine at a time
        nxt = {}
        for val, p in atoms.items():
            for fined, q in ((0.0, 1.0 - FINE_PROB), (FINE * w, FINE_PROB)):
                key = round(val - fined, 9)
                nxt[key] = nxt.get(key, 0.0) + p * q
        atoms = nxt
    vals = np.array(sorted(atoms), np.float64)
    return base + vals, np.array([atoms[k] for k in sorted(atoms)], np.float64)


def cvar(values, probs, alpha: float = 0.1) -> float:
    """Acerbi's CVaR_α = (1/α) ∫_0^α F⁻¹(u) du of a finite distribution (values sorted ascending)."""
    return distribution_cvar(values, probs, alpha)


def stats(policy: Policy, x=0.0, v=0.0, first=None, gamma=0.99, alpha=0.1, t0=0) -> dict:
    """Exact mean and CVaR_α of the return of (first, then policy) from (x, v), plus T and the fined steps."""
    base, weights, T = path(policy, x, v, first, gamma, t0)
    vals, probs = distribution(base, weights)
    return {"mean": float(np.dot(vals, probs)), "cvar": cvar(vals, probs, alpha), "T": T,
            "fined": int(weights.size)}


def improvement(policy: Policy, actions=np.linspace(-1, 1, 21), gamma: float = 0.99, alpha: float = 0.1,
                key: str = "cvar"):
    """Per-state greedy step along the policy's trajectory from rest, on ``key`` ("cvar": CVaR_α, RAAC's actor;
    "mean": D4PG's): one row per visited state."""
    rows, x, v = [], 0.0, 0.0
    for t in range(MAX_STEPS):
        a_pi = policy(x, v)
        here = stats(policy, x, v, None, gamma, alpha, t)[key]
        vals = action_profile(policy, x, v, actions, gamma, alpha, key, t)                        # (n_a,)
        rows.append({"t": t, "x": x, "v": v, "a": a_pi, "value": here, "best_a": float(actions[vals.argmax()]),
                     "best_value": float(vals.max()), "gain": float(vals.max() - here)})
        x, v = dynamics(x, v, a_pi)
        if x >= GOAL:
            break
    return rows


def families(gamma: float = 0.99, alpha: float = 0.1, grid=(0.3, 0.5, 0.7, 0.9, 1.0)) -> dict:
    """Exact mean and CVaR_α from rest of two one-parameter policy families, {"constant": {c: stats}, "hold": ...}.

    The paths a gradient-following actor can take from the coasting start: raising the throttle everywhere
    (``constant(c)``) or raising a held speed (``hold(c)``); ``hold`` also takes speeds above the limit."""
    return {"constant": {c: stats(constant(c), gamma=gamma, alpha=alpha) for c in grid},
            "hold": {c: stats(hold(c), gamma=gamma, alpha=alpha) for c in (*grid, 1.1, 1.2)}}


def action_profile(policy: Policy, x: float, v: float, actions=np.linspace(-1, 1, 201), gamma: float = 0.99,
                   alpha: float = 0.1, key: str = "cvar", t0: int = 0) -> np.ndarray:
    """Exact CVaR_α (``key="mean"``: mean) of Z^π(s, a) (first a, then π; at time t0) over a grid of actions: (n_a,).

    The return depends on the first action only through *when* the goal is reached and *which* steps are
    fined, both integers, so this is a step function of a: its derivative, the deterministic policy gradient's
    ∂Z/∂a, is 0 almost everywhere. An actor following a learned critic's ∂Z/∂a moves only because the critic
    smooths these steps."""
    return np.array([stats(policy, x, v, float(a), gamma, alpha, t0)[key] for a in actions])
