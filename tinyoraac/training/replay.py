"""The replay buffer of the off-policy loop (``training.online``), with the n-step returns of its targets.

``sample`` draws B transitions uniformly and, for ``n_step`` = n > 1, replaces each 1-step reward by the n-step
return along the agent's own actions: Σ_{k<m} γ^k r_{t+k}, bootstrapped with γ^m from row t+m−1's s', where
m ≤ n stops at the episode's end and before the first prefix or warm-up action after t (``online``'s docstring
gives the reasons). Vectorised over the n steps; ``tests/components/test_online.py`` checks it against a plain loop.
"""
from __future__ import annotations

import numpy as np

from ..nn import F32


class ReplayBuffer:
    """A ring buffer of raw transitions; ``sample`` returns a normalised float32 batch for ``update``.

    Each transition also records whether its action was the agent's (``agent``) and whether the episode ended
    with it (``end``: terminated or truncated), which is where an n-step return (``n_step`` > 1) must stop."""
    FIELDS = ("s", "a", "r", "s2", "d", "agent", "end")   # its arrays, as checkpoints save them

    def __init__(self, S: int, A: int, size: int, n_step: int = 1, gamma: float = 0.99):
        self.s, self.s2 = np.zeros((size, S), F32), np.zeros((size, S), F32)
        self.a, self.r, self.d = np.zeros((size, A), F32), np.zeros(size, F32), np.zeros(size, F32)
        self.agent, self.end = np.zeros(size, bool), np.zeros(size, bool)
        self.size, self.n, self.i, self.n_step, self.gamma = size, 0, 0, int(n_step), float(gamma)

    def add(self, s, a, r, s2, d, agent: bool = True, end: bool = False) -> None:
        i = self.i
        self.s[i], self.a[i], self.r[i], self.s2[i], self.d[i] = s, a, r, s2, d
        self.agent[i], self.end[i] = agent, end or bool(d)
        self.i, self.n = (i + 1) % self.size, min(self.n + 1, self.size)

    def sample(self, rng: np.random.Generator, B: int, s_mean, s_std) -> dict:
        idx = rng.integers(0, self.n, B)                                         # (B,)
        if self.n_step == 1:
            return {"s": (self.s[idx] - s_mean) / s_std, "a": self.a[idx], "r": self.r[idx],  # (B, S) − (S,)
                    "s2": (self.s2[idx] - s_mean) / s_std, "d": self.d[idx]}
        J = (idx[:, None] + np.arange(self.n_step)) % self.size                 # (B, n): rows t, t+1, ..., t+n−1
        # step k may follow step k − 1 if that did not end the episode, k is not the write head (not yet written)
        # and k's action was the agent's (not a prefix or warm-up action)
        go_on = ~self.end[J[:, :-1]] & (J[:, 1:] != self.i) & self.agent[J[:, 1:]]     # (B, n − 1)
        live = np.logical_and.accumulate(go_on, axis=1)                      # (B, n − 1): r_{t+k} is in the return
        gk = np.cumprod(np.full(self.n_step, self.gamma))                    # (n,) γ, γ², ..., γⁿ
        terms = live * gk[:-1] * self.r[J[:, 1:]]                            # (B, n − 1) γᵏ r_{t+k}, or 0
        R = np.cumsum(np.concatenate([self.r[idx, None].astype(np.float64), terms], 1), 1)[:, -1]  # (B,) in order
        m = 1 + live.sum(1)                                                  # (B,) the return has m ≤ n rewards
        last = J[np.arange(B), m - 1]                                        # (B,) bootstrap from this row's s'
        return {"s": (self.s[idx] - s_mean) / s_std, "a": self.a[idx], "r": R.astype(F32),
                "s2": (self.s2[last] - s_mean) / s_std, "d": self.d[last],
                "g": (gk[m - 1] * (1.0 - self.d[last])).astype(F32)}    # the bootstrap's discount γ^m (1 − d)
