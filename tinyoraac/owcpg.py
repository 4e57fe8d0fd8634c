"""O-WCPG, the risk-averse offline baseline of Table 1 (paper Section 5.2, "Benchmarks").

    python -m tinyoraac.offline --dataset hopper-medium --algo o-wcpg --seed 0
    python -m tinyoraac.owcpg RUN_DIR        # its Gaussian return against its rollouts: numbers and a PNG

"We augment WCPG with a VAE to yield the O-WCPG algorithm": the Gaussian critic of the return's first two moments
and the Gaussian-CVaR_α actor of ``tinyoraac.wcpg`` (Tang et al. 2020), with O-RAAC's VAE and perturbation actor
π = b + λξ(s, b), b ~ VAE(s) (``wcpg.Config(use_vae=True)``). Nothing of the agent is re-implemented here: this
file is the offline plumbing (the shared loop of ``tinyoraac.loop``, the run's config) and the evidence behind
the paper's explanation of O-WCPG's poor CVaR, "possibly because the return distribution is not Gaussian":
:func:`return_distribution` sets the learned N(μ, σ²) at the start states beside the empirical distribution of
the discounted returns of the policy's own rollouts.
"""
from __future__ import annotations

import numpy as np

from . import evaluate as evaluation, loop, wcpg
from .distortions import normal_cdf, normal_pdf
from .envs.mujoco import make_env
from .metrics import cvar

act = wcpg.act


def train(config: wcpg.Config, dataset: dict, low=-1.0, high=1.0, evaluate=None, progress: bool = True,
          checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False) -> dict:
    """``oraac.train``'s contract, for WCPG / O-WCPG (``wcpg.init``, ``wcpg.update``, ``wcpg.act``)."""
    name = "O-WCPG" if config.use_vae else "WCPG"
    return loop.train(wcpg, config, dataset, low, high, evaluate, progress, checkpoint_dir, checkpoint_every,
                      resume, name=name)


def offline_config(cfg) -> wcpg.Config:
    """The ``wcpg.Config`` of an ``offline.OfflineConfig``: the same budget, γ, μ, λ and sizes as O-RAAC's rows."""
    from .offline import BUDGETS  # here, not at import: offline.py imports this module to register it
    r = cfg.resolved()
    kw = {**BUDGETS[cfg.preset]["agent"], "seed": cfg.seed, "steps": r["steps"], "lam": r["lam"],
          "eval_every": r["eval_every"], **cfg.agent}
    return wcpg.Config.preset("paper" if cfg.preset == "paper" else "cpu", "o-wcpg", **kw)


def train_offline(cfg, dataset: dict, evaluate_fn, checkpoint_dir=None, checkpoint_every: int = 0,
                  resume: bool = False) -> dict:
    """The ``train`` of ``offline.register("o-wcpg", ...)``."""
    return train(offline_config(cfg), dataset, evaluate=evaluate_fn, checkpoint_dir=checkpoint_dir,
                 checkpoint_every=checkpoint_every, resume=resume)


def load_run(folder, which: str = "selected"):
    """The trained state of an ``offline.run`` folder (``run.json`` and ``selected.npz`` or ``final.npz``)."""
    from pathlib import Path

    from . import nn, offline
    cfg = offline.saved_config(folder)
    saved = nn.load(Path(folder) / f"{which}.npz")
    S, A = saved["s_mean"].shape[0], saved["params"]["actor"][-1]["W"].shape[1]
    state = wcpg.init(offline_config(cfg), S, A, -1.0, 1.0, np.random.default_rng(0), saved["s_mean"], saved["s_std"])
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
        # alone (Section 5.2's "not Gaussian"), apart from the critic's error in estimating μ and σ
        "matched": {f"cvar_{alpha:g}": float(G.mean() - G.std() * wcpg.cvar_factor(alpha))},
        "ks": ks, "grid": {"x": x, "pdf": pdf},
    }


def main(argv=None) -> int:
    """``python -m tinyoraac.owcpg RUN_DIR [RUN_DIR ...]``: the return-distribution evidence of finished O-WCPG runs.

    Per run: the numbers, RUN/return_distribution.png and .json. With several runs it ends with a table of
    per-dataset medians: the critic's CVaR error and the moment-matched Gaussian's (the shape's share of it)."""
    import argparse
    import json
    from pathlib import Path

    from . import plots_offline
    from .utils import TinyOraacError, write_json
    p = argparse.ArgumentParser(prog="python -m tinyoraac.owcpg", description=main.__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="folders of finished O-WCPG runs (run.json, selected.npz)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--which", default="selected", choices=["selected", "final"])
    p.add_argument("--out", default=None, help="PNG path for a single run (default RUN/return_distribution.png)")
    a = p.parse_args(argv)
    if a.out and len(a.runs) > 1:
        p.error("--out names one PNG: give one RUN_DIR with it")
    summary: dict = {}
    for run in map(Path, a.runs):
        try:
            cfg = json.loads((run / "run.json").read_text()) if (run / "run.json").exists() else None
            if cfg is None or cfg.get("algo") != "o-wcpg":
                raise TinyOraacError(f"{run} is not a finished O-WCPG run (need run.json with algo o-wcpg and "
                                     f"{a.which}.npz); train one with `python -m tinyoraac.offline --algo o-wcpg`")
            if not (run / f"{a.which}.npz").exists():
                raise TinyOraacError(f"{run / (a.which + '.npz')} is missing: the run has not finished")
            d = return_distribution(load_run(run, a.which), cfg["dataset"], episodes=a.episodes)
        except TinyOraacError as e:
            p.error(str(e))
        g, e = d["gaussian"], d["empirical"]
        print(f"{cfg['dataset']} O-WCPG seed {cfg['seed']} ({a.which}), {d['episodes']} episodes, discounted "
              f"γ = {d['gamma']:g}:\n  Gaussian  mean {g['mean']:8.1f}  std {g['std']:7.1f}  CVaR_0.1 "
              f"{g['cvar_0.1']:8.1f}\n  rollouts  mean {e['mean']:8.1f}  std {e['std']:7.1f}  CVaR_0.1 "
              f"{e['cvar_0.1']:8.1f}  skewness {e['skewness']:.2f}\n  Gaussian of the rollouts' mean and std: "
              f"CVaR_0.1 {d['matched']['cvar_0.1']:8.1f}\n  KS distance {d['ks']:.2f}")
        out = Path(a.out) if a.out else run / "return_distribution.png"
        plots_offline.gaussian_vs_empirical(d, f"{cfg['dataset']} O-WCPG seed {cfg['seed']}", out)
        write_json(out.with_suffix(".json"), {k: v for k, v in d.items() if k != "grid"})
        print(f"wrote {out}, {out.with_suffix('.json')}")
        summary.setdefault(cfg["dataset"], []).append(
            (g["cvar_0.1"] - e["cvar_0.1"], d["matched"]["cvar_0.1"] - e["cvar_0.1"], e["skewness"]))
    if len(a.runs) > 1:
        print("\nMedians over runs (discounted returns):\n| dataset | runs | critic's Gaussian − true CVaR_0.1 | "
              "optimistic | matched Gaussian − true | skewness |\n|---|---|---|---|---|---|")
        for name, rows in summary.items():
            err, matched, skew = (np.array(c) for c in zip(*rows))
            print(f"| {name} | {len(rows)} | {np.median(err):+.1f} (size {np.median(np.abs(err)):.1f}) | "
                  f"{int(np.sum(err > 0))}/{len(rows)} | {np.median(matched):+.2f} | {np.median(skew):+.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
