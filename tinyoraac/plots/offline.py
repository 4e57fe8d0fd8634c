"""The offline MuJoCo figures (Section 5.2, Appendix "MuJoCo"), each drawn from plain data.

Every function takes ``runs = {dataset: {row: [results.json of each seed, ...]}}`` (``table.load_runs``),
returns the Figure and, given a ``path``, saves a PNG:

* ``learning_curves``: CVaR_0.1 and mean return of the 20-episode evaluations against gradient steps, mean ±
  std over seeds (the paper's figures "learning-medium" / "learning-expert");
* ``risk_histograms``: where the risk variable lies under the data and under the selected O-RAAC and O-D4PG
  policies, the safe region shaded (the paper's figure "medium_hist");
* ``lambda_ablation``: CVaR_0.1 of the selected policy against λ per dataset (figure "lambda_analysis");
* ``gaussian_vs_empirical``: O-WCPG's learned Gaussian return against its rollouts' returns (Section 5.2's
  "possibly because the return distribution is not Gaussian"; takes ``owcpg.return_distribution``'s dict).
"""
from __future__ import annotations

import numpy as np

from ..data import episode_returns
from ..training.evaluate import risk_histogram
from .common import _save, plt

COLORS = {"O-RAAC_0.1": "tab:blue", "O-RAAC_0.25": "tab:cyan", "O-RAAC_CPW": "tab:purple", "O-D4PG": "tab:red",
          "RAAC": "tab:orange", "VAE": "tab:green", "O-WCPG": "tab:olive", "BEAR": "tab:brown", "Behavior": "gray"}


def _color(row: str, i: int):
    return f"C{i % 10}" if "λ=" in row else COLORS.get(row, f"C{i % 10}")


def learning_curves(runs: dict, path=None):
    """A row of panels per dataset: CVaR_0.1 (left) and mean (right) against gradient steps."""
    names = list(runs)
    fig, axes = plt.subplots(len(names), 2, figsize=(10, 2.6 * len(names)), squeeze=False)
    for r, name in enumerate(names):
        for i, (row, seeds) in enumerate(runs[name].items()):
            curves = [s["evals"] for s in seeds if s.get("evals")]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            steps = np.array([e["step"] for e in curves[0][:n]])
            for c, metric in enumerate(("cvar_0.1", "mean")):
                y = np.array([[e[metric] for e in run[:n]] for run in curves])  # (seeds, n)
                m, sd = y.mean(0), y.std(0)
                ax = axes[r, c]
                ax.plot(steps, m, color=_color(row, i), label=f"{row} ({len(curves)})")
                ax.fill_between(steps, m - sd, m + sd, color=_color(row, i), alpha=0.15)
        for c, metric in enumerate(("CVaR$_{0.1}$", "mean return")):
            axes[r, c].set_title(f"{name}: {metric}", fontsize=10)
            axes[r, c].set_xlabel("gradient steps")
        axes[r, 0].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def risk_histograms(runs: dict, rows=("O-RAAC_0.1", "O-D4PG"), path=None):
    """One panel per dataset: density of the risk variable under the data and the selected policies."""
    names = [n for n in runs if any(runs[n].get(r) for r in rows)]
    fig, axes = plt.subplots(1, max(len(names), 1), figsize=(4.2 * max(len(names), 1), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        first = next(runs[name][r][0] for r in rows if runs[name].get(r))
        h = first["risk_histogram"]
        edges = np.asarray(h["edges"])
        centres, width = (edges[1:] + edges[:-1]) / 2, np.diff(edges)
        dens = lambda c: np.asarray(c, float) / max(np.sum(c), 1) / width
        ax.bar(centres, dens(h["data"]), width=width, color="lightgray", label="behaviour data")
        for i, row in enumerate(rows):
            seeds = runs[name].get(row) or []
            if seeds:
                counts = np.sum([s["risk_histogram"]["policy"] for s in seeds], axis=0)
                ax.step(centres, dens(counts), where="mid", color=_color(row, i), label=f"{row} ({len(seeds)})")
        thr = h["threshold"]
        lo_safe = -thr if h["two_sided"] else edges[0]
        ax.axvspan(max(lo_safe, edges[0]), min(thr, edges[-1]), color="tab:green", alpha=0.1, label="safe region")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(h.get("variable") or "risk variable")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("density")
    fig.tight_layout()
    return _save(fig, path)


def lambda_ablation(points: dict, path=None):
    """``points = {dataset: {λ: [CVaR_0.1 per seed]}}``: CVaR_0.1 (mean ± std over seeds, and each seed) against λ."""
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for i, (name, by_lam) in enumerate(points.items()):
        lams = sorted(by_lam)
        m = [np.mean(by_lam[l]) for l in lams]
        sd = [np.std(by_lam[l]) for l in lams]
        ax.errorbar(lams, m, yerr=sd, marker="o", capsize=3, label=name, color=f"C{i}")
        for l in lams:                                   # every seed, so that n = 1 points read as such
            ax.scatter([l] * len(by_lam[l]), by_lam[l], s=10, color=f"C{i}", alpha=0.4)
    ax.set_xscale("log")
    ticks = sorted({l for by_lam in points.values() for l in by_lam})
    ax.set_xticks(ticks, [f"{l:g}" for l in ticks])
    ax.minorticks_off()
    ax.set_xlabel("λ (perturbation scale)")
    ax.set_ylabel("CVaR$_{0.1}$ of the selected policy")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def dataset_risk(ds: dict, path=None):
    """The risk variable of a dataset's next states (histogram) with the risky region shaded, and the
    distribution of its episode returns under the deterministic r̄ and the stochastic R."""
    h = risk_histogram(ds)
    edges = np.asarray(h["edges"])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.3))
    ax.hist(edges[:-1], edges, weights=h["data"], color="lightgray")
    thr = h["threshold"]
    ax.axvspan(thr, edges[-1], color="tab:red", alpha=0.12, label="risky region")
    if h["two_sided"]:
        ax.axvspan(edges[0], -thr, color="tab:red", alpha=0.12)
    ax.set_xlabel(h["variable"] or "risk variable")
    ax.set_ylabel("transitions")
    ax.set_title(f"{ds['metadata']['name']}: {np.mean(ds['risky']):.0%} of transitions risky", fontsize=10)
    ax.legend(fontsize=8)
    for key, colour, name in (("rewards_bar", "tab:gray", "r̄ (deterministic)"), ("rewards", "tab:red", "R (stochastic)")):
        bx.hist(episode_returns(ds, key), 40, histtype="step", color=colour, label=name)
    bx.set_xlabel("episode return of the behaviour policy")
    bx.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def gaussian_vs_empirical(dist: dict, title: str = "O-WCPG", path=None):
    """Histogram of the discounted returns with the critic's Gaussian mixture density, both CVaR_0.1 marked."""
    G, g, e = np.asarray(dist["returns"]), dist["gaussian"], dist["empirical"]
    fig, (ax, aq) = plt.subplots(1, 2, figsize=(10, 3.4))
    heights, _, _ = ax.hist(G, bins=min(40, max(10, G.size // 3)), density=True, color="tab:gray", alpha=0.6,
                            label=f"rollouts (n = {G.size})")
    ax.plot(dist["grid"]["x"], dist["grid"]["pdf"], color="tab:olive", label="critic: N(μ(s0), σ²(s0))")
    ax.axvline(e["cvar_0.1"], color="k", ls="--", label=f"empirical CVaR$_{{0.1}}$ {e['cvar_0.1']:.0f}")
    ax.axvline(g["cvar_0.1"], color="tab:olive", ls="--", label=f"Gaussian CVaR$_{{0.1}}$ {g['cvar_0.1']:.0f}")
    if np.max(dist["grid"]["pdf"]) > 3 * heights.max():     # a near-degenerate Gaussian would hide the data
        ax.set_ylim(0, 3 * heights.max())
        ax.text(0.99, 0.97, "Gaussian density clipped", transform=ax.transAxes, ha="right", va="top", fontsize=7)
    ax.set_xlabel(f"discounted return (γ = {dist['gamma']:g})")
    ax.set_title(f"{title}: skewness {e['skewness']:.2f}, KS distance {dist['ks']:.2f}", fontsize=10)
    ax.legend(fontsize=7)
    levels = sorted(float(q) for q in e["quantiles"])
    aq.plot(levels, [e["quantiles"][f"{q:g}"] for q in levels], "o-", color="k", label="rollouts")
    aq.plot(levels, [g["quantiles"][f"{q:g}"] for q in levels], "s--", color="tab:olive", label="Gaussian")
    aq.set_xlabel("level τ")
    aq.set_title("quantiles of the return", fontsize=10)
    aq.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)
