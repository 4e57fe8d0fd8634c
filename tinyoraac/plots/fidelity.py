"""The critic-fidelity figure: what a critic has learned of the return's tail, beside the truth.

Data: the output of ``experiments.fidelity.critic_fidelity`` (``python -m tinyoraac.fidelity RUN_DIR``).
"""
from __future__ import annotations

import numpy as np

from .common import _save, plt


def fidelity(out: dict, title: str = "", path=None):
    """Two panels, risky and safe dataset states: the learned quantile function τ ↦ Z(s, π(s); τ) (solid) and the
    quantiles of the rollouts' discounted returns from the same states (dashed), each averaged over the states;
    the grey strip is τ ≤ 0.1, over which CVaR_0.1 averages (eq. 7)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, group in zip(axes, ("risky", "safe")):
        g = out[group]
        tau = (np.arange(len(g["learned_quantiles"])) + 0.5) / len(g["learned_quantiles"])    # (200,)
        ax.axvspan(0, 0.1, color="0.9", zorder=0)
        ax.plot(tau, g["learned_quantiles"], color="tab:blue",
                label=f"learned: mean {g['learned_mean']:.1f}, CVaR$_{{0.1}}$ {g['learned_cvar']:.1f}")
        ax.plot(tau, g["true_quantiles"], color="k", ls="--",
                label=f"rollouts: mean {g['true_mean']:.1f}, CVaR$_{{0.1}}$ {g['true_cvar']:.1f}")
        share = "n/a" if g["captured"] is None else f"{100 * g['captured']:.0f} %"
        ax.set_title(f"{g['states']} {group} dataset states: the critic has {share} of the\n"
                     f"true mean − CVaR$_{{0.1}}$ gap ({g['true_gap']:.1f})", fontsize=10)
        ax.set_xlabel("quantile level τ (grey: τ ≤ 0.1)")
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_ylabel(f"discounted return (γ = {out['gamma']:g})")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def compare(outs: dict, group: str = "risky", path=None, ncol: int = 3):
    """One panel per checkpoint (``outs``: {title: critic_fidelity output}): the learned and the true quantile
    functions at the ``group`` states, as in :func:`fidelity`, for setting recipes or checkpoints side by side."""
    n = len(outs)
    rows = -(-n // ncol)
    fig, axes = plt.subplots(rows, min(n, ncol), figsize=(4.2 * min(n, ncol), 3.4 * rows), squeeze=False)
    for ax, (title, out) in zip(axes.flat, outs.items()):
        g = out[group]
        tau = (np.arange(len(g["learned_quantiles"])) + 0.5) / len(g["learned_quantiles"])    # (200,)
        ax.axvspan(0, 0.1, color="0.9", zorder=0)
        ax.plot(tau, g["learned_quantiles"], color="tab:blue", label="learned Z(s, π(s); τ)")
        ax.plot(tau, g["true_quantiles"], color="k", ls="--", label="quantiles of the rollouts from s")
        share = "n/a" if g["captured"] is None else f"{100 * g['captured']:.0f} %"
        ax.set_title(f"{title}\nCVaR$_{{0.1}}$ learned {g['learned_cvar']:.1f}, true {g['true_cvar']:.1f}; "
                     f"gap captured {share}", fontsize=9)
        ax.set_xlabel("quantile level τ (grey: τ ≤ 0.1)", fontsize=9)
        ax.set_ylabel(f"discounted return (γ = {out['gamma']:g})", fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2, fontsize=9, frameon=False)
    return _save(fig, path)
