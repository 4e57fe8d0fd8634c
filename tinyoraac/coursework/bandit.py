"""The grader's behaviour check: a one-step "risky bandit" on which a risk-averse β must make O-RAAC play safe.

The offline problem (the same one as ``tests/components/test_oraac.py``, rebuilt here so the grader needs no tests):
the action a ∈ [−1, 1] sets w = (a + 1)/2 ∈ [0, 1], the share put on a risky lever, and

    r = 1 + 0.1·ε + w·(X − 1),   ε ~ N(0, 1),   X = 3 w.p. 0.9, −8 w.p. 0.1.

Every transition is terminal, so the return is the reward. The mean 1 + 0.9w is best at a = +1 (risky); the
CVaR_0.1 ≈ 1 − 9w is best at a = −1 (safe). Behaviour actions are uniform on [−1, 1], so the data covers both.

With a distortion β the actor maximises E_u[Z(a; β(u))] (paper eq. 6). The risky lever's quantile function is −8
below τ = 0.1 and 3 above, so at w = 1 the distorted value is 3 − 11·P_u(β(u) < 0.1), against ≈ 1 at w = 0:
a β that puts weight P_u(β(u) < 0.1) > 2/11 ≈ 0.18 on the worst 10% of outcomes prefers the safe side.
CVaR_0.1 puts weight 1 there, the mean 0.1, an "upper tail" CVaR (τ ∈ [0.9, 1]) 0.
"""
from __future__ import annotations

import time

import numpy as np

from .. import distortions, oraac
from ..training import loop

SAFE_BELOW, RISKY_ABOVE = -0.5, 0.5     # the agent "chose" safe if its mean action is below −0.5, risky above 0.5
TAIL_WEIGHT_NEEDED = 2.0 / 11.0         # P_u(β(u) < 0.1) above which the safe action is the better one
# O-RAAC on the bandit: sizes and budget that finish in about 15 s on one core (test_oraac.py's learning test)
CONFIG = dict(steps=1500, lam=1.0, critic_width=32, actor_hidden=(32, 32), vae_hidden=(32, 32), batch_size=64,
              lr_actor=1e-3, log_every=500)


def risky_bandit(T: int = 4000, seed: int = 0) -> dict:
    """T transitions of the bandit as a D4RL-style dataset (2-D states carry no information)."""
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(T, 2)).astype("f4")                       # (T, 2)
    a = rng.uniform(-1, 1, (T, 1)).astype("f4")                    # (T, 1)
    X = np.where(rng.uniform(size=T) < 0.1, -8.0, 3.0)             # (T,)
    r = 1 + 0.1 * rng.standard_normal(T) + (a[:, 0] + 1) / 2 * (X - 1)
    return {"observations": s, "actions": a, "rewards": r.astype("f4"), "next_observations": s,
            "terminals": np.ones(T, bool)}


def tail_weight(beta) -> float:
    """P_u(β(u) < 0.1): how much of the actor's attention goes to the worst 10% of outcomes (u on a fine grid)."""
    u = (np.arange(10_000) + 0.5) / 10_000
    return float(np.mean(np.asarray(beta(u), dtype=np.float64) < 0.1))


def expected_choice(beta) -> str:
    """"safe" or "risky": the side the exact distorted values prefer (see the module docstring)."""
    return "safe" if tail_weight(beta) > TAIL_WEIGHT_NEEDED else "risky"


class Interpolated:
    """β̂(u): τ known at the points ``u`` (sorted), linear in between. The grader trains with this, built from the
    numbers the student's process returned, never with the student's function itself."""

    def __init__(self, u, tau):
        self.u, self.tau = np.asarray(u, dtype=np.float64), np.asarray(tau, dtype=np.float64)

    def __call__(self, x):
        return np.interp(np.asarray(x, dtype=np.float64), self.u, self.tau)


def from_values(u, tau, name: str) -> distortions.Distortion:
    """A checked distortion from τ on a grid of u (``Interpolated``), named ``name`` in messages."""
    return distortions.Distortion(Interpolated(u, tau), name)


def run(distortion, seed: int = 0, **overrides) -> dict:
    """Train O-RAAC offline on the bandit with ``distortion`` (spec or callable); return its choice.

    Returns ``{"action": mean action over 16 states, "choice": "safe" | "risky" | "undecided", "seconds"}``.
    """
    t0 = time.time()
    cfg = oraac.Config(distortion=distortion, seed=seed, **{**CONFIG, **overrides})   # γ 0.99: a one-step bandit
    state = loop.train(oraac.AGENT, cfg, risky_bandit(seed=seed), progress=False)["state"]
    s = np.random.default_rng(seed + 1).normal(size=(16, 2)).astype("f4")    # (16, 2): any states will do
    a = float(np.mean(oraac.act(state, s)))
    choice = "safe" if a < SAFE_BELOW else "risky" if a > RISKY_ABOVE else "undecided"
    return {"action": a, "choice": choice, "seconds": time.time() - t0}
