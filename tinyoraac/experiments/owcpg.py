"""Is O-WCPG's return Gaussian? The evidence behind the paper's explanation of its poor CVaR (Section 4.2).

O-WCPG, the risk-averse offline baseline of Table 1, is ``baselines.wcpg`` with ``use_vae=True`` ("we augment
WCPG with a VAE to yield the O-WCPG algorithm"), trained by ``python -m tinyoraac.offline --algo o-wcpg``. The paper
explains its poor CVaR as "possibly because the return distribution is not Gaussian": :func:`return_distribution`
sets the learned N(μ, σ²) at the start states beside the empirical distribution of the discounted returns of the
policy's own rollouts. The command ``python -m tinyoraac.owcpg RUN_DIR`` (``tinyoraac/owcpg.py``) prints it and
draws the figure.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import nn
from ..baselines import wcpg
from ..envs.mujoco import make_env
from ..lib.normal import normal_cdf, normal_pdf
from ..metrics import cvar
from ..training import evaluate as evaluation
from .offline import saved_config


def load_run(folder, which: str = "selected"):
    """The trained state of an ``offline.run`` folder (``run.json`` and ``selected.npz`` or ``final.npz``)."""
    cfg = saved_config(folder)
    saved = nn.load(Path(folder) / f"{which}.npz")
    S, A = saved["s_mean"].shape[0], saved["params"]["actor"][-1]["W"].shape[1]
    state = wcpg.init(cfg.agent, S, A, -1.0, 1.0, np.random.default_rng(0), saved["s_mean"], saved["s_std"])
    state.params = saved["params"]
    return state


# ---------------------------------------------------------------------------------------------------------------
# Is the return Gaussian? The learned N(μ, σ²) at s0 against the empirical returns of the policy's rollouts
# ---------------------------------------------------------------------------------------------------------------
def return_distribution(state, dataset: str, episodes: int = 100, seed: int = 200_000,
                        levels=(0.01, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9), alpha: float = 0.1) -> dict:
    """Numbers for the figure "O-WCPG's Gaussian vs its empirical return distribution" (plotting: plots.py).

    Runs ``episodes`` episodes of ``wcpg.act`` (deterministic) in the dataset's stochastic-reward env, episode i
    reset with ``seed + i``, and records each discounted return G_i = Σ_t γ^t r_t (γ of the critic: the quantity
    it learns). The critic's prediction for episode i is N(μ(s0_i, a0_i), σ²(s0_i, a0_i)) at its start state;
    over the episodes that is the mixture F(x) = (1/n) Σ_i Φ((x − μ_i)/σ_i). Returns
    ``{"gamma", "returns" (n,) discounted, "undiscounted" (n,), "mu" (n,), "sigma" (n,),
    "gaussian": {mean, std, cvar, quantiles}, "empirical": {mean, std, skewness, cvar, quantiles},
    "matched": {cvar} (the Gaussian of the rollouts' own mean and std), "ks": sup_x |F_emp(x) − F(x)|,
    "grid": {"x", "pdf"} (the mixture's density, for the plot)}``.
    """
    cfg = state.config
    res = evaluation.evaluate(lambda: make_env(dataset), lambda s: wcpg.act(state, s), episodes=episodes,
                            seed=seed, gamma=cfg.gamma)
    s0 = np.stack([np.asarray(make_env(dataset).reset(seed=seed + i)[0], np.float32) for i in range(episodes)])
    mu, sd = (np.asarray(x, np.float64) for x in wcpg.gaussian(state, s0, wcpg.act(state, s0)))  # (n,), (n,)
    G = np.asarray(res["discounted"], np.float64)                                                 # (n,)
    lo, hi = min(G.min(), (mu - 6 * sd).min()), max(G.max(), (mu + 6 * sd).max())
    x = np.linspace(lo, hi, 4001)                                                                 # (X,)
    z = (x[:, None] - mu[None, :]) / sd[None, :]                                                  # (X, n)
    cdf, pdf = normal_cdf(z).mean(1), (normal_pdf(z) / sd[None, :]).mean(1)                       # (X,)
    mix_quantile = lambda u: float(np.interp(u, cdf, x))
    # CVaR_α of the mixture by Acerbi's formula: (1/α) ∫_0^α F⁻¹(u) du on a fine grid of u
    u = (np.arange(2000) + 0.5) / 2000 * alpha
    gauss_cvar = float(np.mean(np.interp(u, cdf, x)))
    Gs = np.sort(G)
    emp_hi, emp_lo = np.arange(1, G.size + 1) / G.size, np.arange(G.size) / G.size                # F_emp at/below G
    F_at = normal_cdf((Gs[:, None] - mu[None, :]) / sd[None, :]).mean(1)                          # (n,)
    ks = float(max(np.max(np.abs(emp_hi - F_at)), np.max(np.abs(emp_lo - F_at))))
    c = G - G.mean()
    return {
        "gamma": cfg.gamma, "episodes": int(episodes), "returns": G, "undiscounted": res["returns"],
        "mu": mu, "sigma": sd,
        "gaussian": {"mean": float(mu.mean()), "std": float(np.sqrt(np.mean(sd ** 2) + np.var(mu))),
                     f"cvar_{alpha:g}": gauss_cvar,
                     "quantiles": {f"{q:g}": mix_quantile(q) for q in levels}},
        "empirical": {"mean": float(G.mean()), "std": float(G.std()),
                      "skewness": float(np.mean(c ** 3) / max(np.mean(c ** 2), 1e-12) ** 1.5),
                      f"cvar_{alpha:g}": cvar(G, alpha),
                      "quantiles": {f"{q:g}": float(np.quantile(G, q)) for q in levels}},
        # the Gaussian with the rollouts' own mean and std: its CVaR error is the cost of the Gaussian shape
        # alone (Section 4.2's "not Gaussian"), apart from the critic's error in estimating μ and σ
        "matched": {f"cvar_{alpha:g}": float(G.mean() - G.std() * wcpg.cvar_factor(alpha))},
        "ks": ks, "grid": {"x": x, "pdf": pdf},
    }
