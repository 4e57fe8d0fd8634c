"""The offline MuJoCo figures (Section 4.2, Appendix "MuJoCo"), each drawn from plain data.

Every function takes ``runs = {dataset: {row: [results.json of each seed, ...]}}`` (``table.load_runs``),
returns the Figure and, given a ``path``, saves a PNG. Legends go under the panels (``_legend_below``), so that
they never cover data; every panel has a title and both axis labels.

* ``learning_curves``: CVaR_0.1 and mean return of the training-time evaluations against gradient steps, the
  mean over seeds with a band of ±1 std over seeds, the behaviour policy's dataset estimate as a dashed line
  (the paper's figures "learning-medium" / "learning-expert"), each seed's selected checkpoint marked;
* ``risk_histograms``: a grid, one panel per dataset, of where the risk variable lies under the data and under
  the selected O-RAAC and O-D4PG policies, the safe region shaded (the paper's figure "medium_hist"); values
  beyond the plotted range are taken out of the edge bins and reported as a percentage;
* ``lambda_ablation``: CVaR_0.1 of the selected policy against λ per dataset, mean ± std over seeds and every
  seed (figure "lambda_analysis");
* ``gaussian_vs_empirical``: O-WCPG's learned Gaussian return against its rollouts' returns (Section 4.2's
  "possibly because the return distribution is not Gaussian"; takes ``owcpg.return_distribution``'s dict);
* ``dataset_risk``: a dataset's risk variable and its behaviour's episode returns.
"""
from __future__ import annotations

import numpy as np

from ..data import episode_returns
from ..training.evaluate import risk_histogram
from .common import _save, plt

COLORS = {"O-RAAC_0.1": "tab:blue", "O-RAAC_0.25": "tab:cyan", "O-RAAC_CPW": "tab:purple", "O-D4PG": "tab:red",
          "RAAC": "tab:orange", "VAE": "tab:green", "O-WCPG": "tab:olive", "BEAR": "tab:brown", "Behavior": "gray"}
BEHAVIOUR = "Behavior"       # the row whose results are the dataset's own estimate (no curve: a reference line)
UNITS = {"velocity": "m/s", "pitch": "rad", "angle": "rad", "height": "m"}   # of the risk variables, by name


def _with_unit(variable: str) -> str:
    """"forward velocity (m/s)": the risk variable's name with its unit, when UNITS knows it."""
    unit = next((u for word, u in UNITS.items() if word in variable), "")
    return f"{variable} ({unit})" if unit else variable


def _color(row: str, i: int):
    return f"C{i % 10}" if "λ=" in row else COLORS.get(row, f"C{i % 10}")


def _legend_below(fig, handles, labels, ncol: int = 4):
    """One legend for the whole figure, under its panels (``_save`` keeps it in the PNG: bbox_inches="tight")."""
    return fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=min(ncol, len(labels)),
                      fontsize=9, frameon=False)


def _seeds(ns) -> str:
    lo, hi = min(ns), max(ns)
    return f"{lo} seed{'s' * (hi > 1)}" if lo == hi else f"{lo}–{hi} seeds"


def learning_curves(runs: dict, path=None):
    """Two panels per dataset, two datasets to a row: CVaR_0.1 (left) and mean (right) of the evaluation returns
    against steps; a triangle marks each seed's selected checkpoint on its row's curve."""
    names = [n for n in runs if any(s.get("evals") for seeds in runs[n].values() for s in seeds)]
    per_row = 1 if len(names) <= 1 else 2                      # datasets side by side
    nrows = max(-(-len(names) // per_row), 1)
    height = 2.9 * nrows
    fig, grid = plt.subplots(nrows, 2 * per_row, figsize=(10 * per_row, height), squeeze=False)
    for ax in grid.ravel()[2 * len(names):]:
        ax.set_visible(False)
    axes = grid.reshape(nrows * per_row, 2)                    # (dataset, CVaR | mean) panels, row-major
    handles, counts, episodes = {}, {}, set()
    for name in names:
        for row, seeds in runs[name].items():
            if any(s.get("evals") for s in seeds):
                counts.setdefault(row, []).append(sum(bool(s.get("evals")) for s in seeds))
    for r, name in enumerate(names):
        n_of = {}
        for i, (row, seeds) in enumerate(runs[name].items()):
            curves = [s["evals"] for s in seeds if s.get("evals")]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            steps = np.array([e["step"] for e in curves[0][:n]])
            episodes.update(e.get("n") for c in curves for e in c if e.get("n"))
            chosen = [s["selected"]["step"] for s in seeds if s.get("evals") and "step" in s.get("selected", {})]
            at = [int(np.argmin(np.abs(steps - c))) for c in chosen]   # the evaluations of the selected steps
            for c, metric in enumerate(("cvar_0.1", "mean")):
                y = np.array([[e[metric] for e in run[:n]] for run in curves])  # (seeds, n)
                m, sd = y.mean(0), y.std(0)
                (line,) = axes[r, c].plot(steps, m, color=_color(row, i), lw=1.6)
                axes[r, c].fill_between(steps, m - sd, m + sd, color=_color(row, i), alpha=0.15, lw=0)
                if at:
                    handles["selected"] = axes[r, c].plot(steps[at], m[at], "v", color=_color(row, i), ms=6,
                                                          mec="k", mew=0.5, ls="none", zorder=5)[0]
            handles.setdefault(row, line)
            n_of[row] = len(curves)
        behaviour = runs[name].get(BEHAVIOUR) or []
        for c, metric in enumerate(("cvar_0.1", "mean")):
            if behaviour:
                handles[BEHAVIOUR] = axes[r, c].axhline(np.mean([s["selected"][metric] for s in behaviour]),
                                                        color="k", ls="--", lw=1.4, zorder=4)  # above the curves
            axes[r, c].set_xlabel("gradient steps")
        axes[r, 0].set_title(f"{name}: CVaR$_{{0.1}}$ of the return", fontsize=10)
        axes[r, 1].set_title(f"{name}: mean return", fontsize=10)
        fewer = [f"{row} {n}" for row, n in n_of.items() if n < max(counts[row])]
        if fewer:                        # an unfinished sweep: say which curves have fewer seeds here
            axes[r, 1].set_title(f"{name}: mean return (seeds: {', '.join(fewer)})", fontsize=10)
    ep = f"{episodes.pop()} episodes" if len(episodes) == 1 else "the evaluation episodes"
    for r in range(len(names)):      # the axes of the dataset panels only (a hidden last pair has none)
        axes[r, 0].set_ylabel(f"CVaR$_{{0.1}}$ of {ep}")
        axes[r, 1].set_ylabel(f"mean of {ep}")
    ns = [n for per_dataset in counts.values() for n in per_dataset] or [1]    # seeds per curve
    what = "line = mean over seeds, band = ±1 std over seeds" + (" (none for one seed)" if min(ns) == 1 else "")
    fig.suptitle("Evaluations during training: " + ("one seed per curve" if max(ns) == 1 else what), fontsize=11)
    fig.tight_layout()                                    # makes room for the suptitle too
    selected = handles.pop("selected", None)
    labels = [f"{row} ({_seeds(counts[row])})" if row in counts else "behaviour policy (dataset estimate)"
              for row in handles]
    if selected is not None:
        handles["selected"] = selected
        labels.append("the selected checkpoints (one per seed, on its row's curve)")
    if handles:
        _legend_below(fig, list(handles.values()), labels)
    return _save(fig, path)


def _grid(n: int, width: float, height: float):
    """A grid of ``n`` panels, 2 (or 3, for 3) columns, the unused ones hidden; returns (fig, the n axes)."""
    ncols = 1 if n == 1 else 3 if n == 3 else 2
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(width * ncols, height * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, list(axes.ravel()[:n])


def _in_range(counts, outside):
    """The counts of the bins within the range (the edge bins less what lies beyond them) and the number of
    values beyond it; ``outside`` None (results made before it was stored): the counts as they are, and None."""
    counts = np.asarray(counts, float).copy()
    if outside is None:
        return counts, None
    counts[0] -= outside[0]
    counts[-1] -= outside[1]
    return counts, float(np.sum(outside))


def _percent(part: float, whole: float) -> str:
    p = 100.0 * part / max(whole, 1.0)
    return "0 %" if part == 0 else "< 0.1 %" if p < 0.1 else f"{p:.1f} %"


def risk_histograms(runs: dict, rows=("O-RAAC_0.1", "O-D4PG"), path=None):
    """A grid, one panel per dataset: density of the risk variable under the data (bars) and under the selected
    policies of ``rows`` (lines: the states of the final evaluation episodes, all seeds pooled).

    Each density is over all the (finite) values, so the area within the plotted range is the fraction inside
    it; the values beyond it are not drawn but given as a percentage in the panel's title. Results stored before
    ``risk_histogram`` counted them (no ``data_outside``) are drawn as they are, and the title says that their
    edge bins hold the values beyond the range."""
    names = [n for n in runs if any(runs[n].get(r) for r in rows)]
    fig, axes = _grid(max(len(names), 1), 4.6, 3.5)
    handles = {}
    for ax, name in zip(axes, names):
        first = next(runs[name][r][0] for r in rows if runs[name].get(r))
        h = first["risk_histogram"]
        edges = np.asarray(h["edges"])
        centres, width = (edges[1:] + edges[:-1]) / 2, np.diff(edges)
        data, beyond = _in_range(h["data"], h.get("data_outside"))
        total = np.sum(data) + (beyond or 0)
        handles["behaviour data"] = ax.bar(centres, data / max(total, 1) / width, width=width, color="lightgray")
        notes, folded = [("data", beyond, total)], beyond is None     # (what, values beyond, all values)
        seeds_of = []
        for i, row in enumerate(rows):
            seeds = runs[name].get(row) or []
            if not seeds:
                continue
            parts = [_in_range(s["risk_histogram"]["policy"], s["risk_histogram"].get("policy_outside"))
                     for s in seeds]
            counts = np.sum([c for c, _ in parts], axis=0)
            folded |= any(b is None for _, b in parts)
            beyond = sum(b or 0 for _, b in parts)
            total = np.sum(counts) + beyond
            (handles[row],) = ax.step(centres, counts / max(total, 1) / width, where="mid", color=_color(row, i))
            notes.append((row, beyond, total))
            seeds_of.append(f"{row} {len(seeds)}")
        note = "edge bins include the values beyond the range" if folded else \
            "beyond the range: " + ", ".join(f"{w} {_percent(b, t)}" for w, b, t in notes)
        thr, two = h["threshold"], h["two_sided"]
        lo_safe = -thr if two else edges[0]
        handles["safe region"] = ax.axvspan(max(lo_safe, edges[0]), min(thr, edges[-1]), color="tab:green",
                                            alpha=0.1)
        ax.set_title(f"{name} (seeds: {', '.join(seeds_of)})\n{note}", fontsize=9)
        variable = h.get("variable") or "risk variable"
        ax.set_xlabel(f"{_with_unit(variable)}; safe: {f'|{variable}| ' if two else ''}≤ {thr:g}")
        ax.set_ylabel("density")
    fig.suptitle("Risk variable of the visited states: behaviour data and selected policies", fontsize=11)
    fig.tight_layout()
    if handles:
        _legend_below(fig, list(handles.values()), [k if k in ("behaviour data", "safe region") else
                                                    f"{k}, selected policy" for k in handles],
                      ncol=2 if len(names) == 1 else 4)
    return _save(fig, path)


def lambda_ablation(points: dict, path=None, title: str = "CVaR$_{0.1}$ of the selected policy against λ",
                    reference: dict | None = None):
    """``points = {dataset: {λ: [CVaR_0.1 per seed]}}``: CVaR_0.1 (mean ± std over seeds, and each seed) against λ;
    ``reference = {dataset: CVaR_0.1}``, the behaviour policy's, as a dashed line in the dataset's colour."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    reference = reference or {}
    for i, (name, by_lam) in enumerate(points.items()):
        if name in reference:
            ax.axhline(reference[name], color=f"C{i}", ls="--", lw=1.0, alpha=0.8)
        lams = sorted(by_lam)
        m = [np.mean(by_lam[l]) for l in lams]
        sd = [np.std(by_lam[l]) for l in lams]
        ax.errorbar(lams, m, yerr=sd, marker="o", capsize=3, color=f"C{i}",
                    label=f"{name} ({_seeds([len(by_lam[l]) for l in lams])})")
        for l in lams:                                   # every seed, so that n = 1 points read as such
            ax.scatter([l] * len(by_lam[l]), by_lam[l], s=12, color=f"C{i}", alpha=0.4)
    ax.set_xscale("log")
    ticks = sorted({l for by_lam in points.values() for l in by_lam})
    ax.set_xticks(ticks, [f"{l:g}" for l in ticks])
    ax.minorticks_off()
    ax.set_xlabel("λ (perturbation scale of the actor, π = b + λξ)")
    ax.set_ylabel("CVaR$_{0.1}$ of the selected policy")
    one = all(len(v) == 1 for by_lam in points.values() for v in by_lam.values())
    ax.set_title(f"{title}\n" + ("one seed per point" if one else
                                  "points and bars: mean ± 1 std over seeds; dots: each seed"), fontsize=10)
    fig.tight_layout()
    handles, labels = ax.get_legend_handles_labels()
    handles.append(ax.scatter([], [], s=12, color="gray", alpha=0.5))
    labels = labels + ["each seed (colour of its dataset)"]
    if any(name in reference for name in points):
        handles += ax.plot([], [], color="gray", ls="--", lw=1.0)
        labels.append("behaviour policy, dataset estimate (colour of its dataset)")
    _legend_below(fig, handles, labels, ncol=2)
    return _save(fig, path)


def dataset_risk(ds: dict, path=None):
    """The risk variable of a dataset's next states (histogram) with the risky region shaded, and the
    distribution of its episode returns under the deterministic r̄ and the stochastic R."""
    h = risk_histogram(ds)
    edges = np.asarray(h["edges"])
    data, beyond = _in_range(h["data"], h.get("data_outside"))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.5))
    ax.hist(edges[:-1], edges, weights=data, color="lightgray")
    thr = h["threshold"]
    ax.axvspan(thr, edges[-1], color="tab:red", alpha=0.12, label="risky region")
    if h["two_sided"]:
        ax.axvspan(edges[0], -thr, color="tab:red", alpha=0.12)
    ax.set_xlabel(_with_unit(h["variable"] or "risk variable"))
    ax.set_ylabel("transitions (next states)")
    ax.set_title(f"{ds['metadata']['name']}: {np.mean(ds['risky']):.0%} of transitions risky\n"
                 f"{_percent(beyond, np.sum(data) + beyond)} beyond the plotted range", fontsize=10)
    for key, colour, name in (("rewards_bar", "tab:gray", "r̄ (deterministic)"), ("rewards", "tab:red", "R (stochastic)")):
        bx.hist(episode_returns(ds, key), 40, histtype="step", color=colour, label=name)
    bx.set_xlabel("episode return of the behaviour policy")
    bx.set_ylabel("episodes")
    bx.set_title("the dataset's episode returns, without and with the penalties", fontsize=10)
    fig.tight_layout()
    _legend_below(fig, *[a + b for a, b in zip(ax.get_legend_handles_labels(), bx.get_legend_handles_labels())])
    return _save(fig, path)


def gaussian_vs_empirical(dist: dict, title: str = "O-WCPG", path=None):
    """Histogram of the discounted returns with the critic's Gaussian mixture density, both CVaR_0.1 marked."""
    G, g, e = np.asarray(dist["returns"]), dist["gaussian"], dist["empirical"]
    fig, (ax, aq) = plt.subplots(1, 2, figsize=(10, 3.6))
    heights, _, _ = ax.hist(G, bins=min(40, max(10, G.size // 3)), density=True, color="tab:gray", alpha=0.6,
                            label=f"rollouts' returns (n = {G.size})")
    ax.plot(dist["grid"]["x"], dist["grid"]["pdf"], color="tab:olive", label="critic's Gaussian N(μ(s0), σ²(s0))")
    ax.axvline(e["cvar_0.1"], color="k", ls="--", label=f"rollouts' CVaR$_{{0.1}}$ {e['cvar_0.1']:.1f}")
    ax.axvline(g["cvar_0.1"], color="tab:olive", ls="--", label=f"Gaussian's CVaR$_{{0.1}}$ {g['cvar_0.1']:.1f}")
    cut = np.max(dist["grid"]["pdf"]) > 3 * heights.max()   # a near-degenerate Gaussian would hide the data
    if cut:
        ax.set_ylim(0, 3 * heights.max())
    ax.set_xlabel(f"discounted return (γ = {dist['gamma']:g})")
    ax.set_ylabel("density")
    ax.set_title(f"{title}\nskewness {e['skewness']:.2f}, KS distance {dist['ks']:.2f}"
                 + ("; the Gaussian's peak is cut off" if cut else ""), fontsize=10)
    levels = sorted(float(q) for q in e["quantiles"])
    aq.plot(levels, [e["quantiles"][f"{q:g}"] for q in levels], "o-", color="k", label="rollouts' quantiles")
    aq.plot(levels, [g["quantiles"][f"{q:g}"] for q in levels], "s--", color="tab:olive", label="Gaussian's quantiles")
    aq.set_xlabel("level τ")
    aq.set_ylabel(f"discounted return (γ = {dist['gamma']:g})")
    aq.set_title("quantiles of the discounted return", fontsize=10)
    fig.tight_layout()
    _legend_below(fig, *[a + b for a, b in zip(ax.get_legend_handles_labels(), aq.get_legend_handles_labels())],
                  ncol=3)
    return _save(fig, path)
