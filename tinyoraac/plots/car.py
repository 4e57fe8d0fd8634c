"""The car's figures (Section 4.1, Appendix "Car"). Each function takes plain data (arrays, dicts), returns the
Figure and, given a ``path``, saves it as a PNG.

* ``trajectories``: the paper's "car_trajs" figure (Appendix "Car"): position, velocity (with the speed limit)
  and acceleration against time, one line per seed (shade and line style named in a legend), one column per
  algorithm;
* ``the_choice``: the exact return distributions of two policies side by side (full throttle against holding the
  limit), mean and CVaR_α marked: the choice a mean and a CVaR agent make differently;
* ``return_histograms``: the distribution of evaluation returns per algorithm, seeds pooled, pooled mean and
  CVaR_α marked and given in the title, on one return axis for all panels;
* ``quantile_functions``: the learned quantile function Z(s0, π(s0); τ) against the empirical quantiles of the
  discounted returns of rollouts from s0 (for WCPG the Gaussian μ + σΦ⁻¹(τ));
* ``policy_trace``: the car's policy a(x = 1, v) against training time, one panel per algorithm and seed.
"""
from __future__ import annotations

import numpy as np

from ..metrics import cvar, distribution_cvar
from .common import _save, plt

COLORS = {"RAAC": "tab:blue", "D4PG": "tab:red", "WCPG": "tab:green"}
SHADES = {"RAAC": "Blues", "D4PG": "Reds", "WCPG": "Greens"}        # one colour map per algorithm: a shade per seed
STYLES = ["-", "--", "-.", ":", (0, (5, 1, 1, 1))]                  # and a line style per seed


def _color(name: str, i: int = 0):
    return COLORS.get(name.upper(), f"C{i % 10}")


def _seed_looks(name: str, j: int, n: int) -> list[dict]:
    """n (colour, line style) pairs for the seeds of algorithm ``name`` (column j): shades of its colour from
    mid to dark, so that every seed can be told apart and the algorithm still reads as one colour."""
    cmap = plt.get_cmap(SHADES.get(name.upper(), "Greys"))
    if name.upper() not in SHADES and n == 1:
        return [dict(color=_color(name, j), ls="-")]
    return [dict(color=cmap(0.45 + 0.5 * k / max(n - 1, 1)), ls=STYLES[k % len(STYLES)]) for k in range(n)]


def _by_seed(runs) -> dict:
    """{seed: value} from a dict (kept) or a list (seeds 0, 1, ... in order)."""
    return dict(runs) if isinstance(runs, dict) else dict(enumerate(runs))


def _groups(trajs: dict) -> list[tuple[list, tuple]]:
    """Seeds whose trajectories are identical, grouped: [([seeds], (obs, actions)), ...] in seed order."""
    groups = []
    for seed, (obs, act) in trajs.items():
        obs, act = np.asarray(obs), np.asarray(act)
        for seeds, (o, a) in groups:
            if o.shape == obs.shape and np.array_equal(o, obs, equal_nan=True) and np.array_equal(a, act):
                seeds.append(seed)
                break
        else:
            groups.append(([seed], (obs, act)))
    return groups


def _seeds_label(seeds: list) -> str:
    return f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {', '.join(map(str, seeds))} (identical)"


def trajectories(trajs: dict, dt: float = 0.1, speed_limit: float = 1.0, goal: float = 2.5, path=None):
    """``trajs`` = {algo: {seed: (obs (L+1, 2), actions (L, 1))}} (or a list, one pair per seed 0, 1, ...): a
    3 × n_algos grid, one line per seed (a shade and a line style each, named in the column's legend; seeds that
    drove exactly the same trajectory share one line)."""
    names = list(trajs)
    fig, axes = plt.subplots(3, len(names), figsize=(4.2 * len(names), 8.0), sharex=True, sharey="row",
                             squeeze=False)
    reached = []
    for j, name in enumerate(names):
        groups = _groups(_by_seed(trajs[name]))
        for (seeds, (obs, act)), look in zip(groups, _seed_looks(name, j, len(groups))):
            t = np.arange(len(obs)) * dt                                            # (L+1,)
            kw = dict(look, alpha=0.9, lw=1.6)
            axes[0, j].plot(t, obs[:, 0], label=_seeds_label(seeds), **kw)
            axes[1, j].plot(t, obs[:, 1], **kw)
            axes[2, j].step(t[:-1], act[:, 0], where="post", **kw)
            if np.nanmax(obs[:, 0]) >= goal:
                reached.append(len(obs))
        axes[0, j].axhline(goal, color="k", ls=":", lw=1)
        axes[1, j].axhline(speed_limit, color="k", ls="--", lw=1)
        axes[1, j].text(0.02, speed_limit, " speed limit", va="bottom", transform=axes[1, j].get_yaxis_transform())
        axes[0, j].set_title(name)
        axes[0, j].legend(fontsize=7.5, loc="upper left", handlelength=3)      # the road starts at x = 0: room
        axes[2, j].set_xlabel("time (s)")
    for i, label in enumerate(["position x (goal 2.5 dotted)", "velocity v", "acceleration a"]):
        axes[i, 0].set_ylabel(label)
    axes[2, 0].set_ylim(-1.1, 1.1)
    # a policy that never reaches the goal drives off for 400 steps: keep the axes on the interesting region
    axes[0, 0].set_ylim(-0.3, goal + 1.6)
    axes[1, 0].set_ylim(-0.3, 2.6)
    if reached:
        axes[2, 0].set_xlim(0, 1.15 * max(reached) * dt)
    fig.suptitle("Car trajectories of the final policies (one line per seed; axes clipped to the road to the goal)")
    fig.tight_layout()
    return _save(fig, path)


def the_choice(distributions: dict, alpha: float = 0.1, path=None):
    """``distributions`` = {policy name: (returns, probabilities)}, exact finite distributions of the episode return
    (``experiments.car_exact.distribution``, returns ascending): one bar chart per policy on a shared return axis,
    the mean (solid) and Acerbi's CVaR_α (dashed) marked and given in the title."""
    names = list(distributions)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False, sharex=True, sharey=True)
    colors = ["tab:red", "tab:blue", "tab:green", "tab:purple"]
    for j, name in enumerate(names):
        values, probs = (np.asarray(x, float) for x in distributions[name])
        m, c = float(probs @ values), distribution_cvar(values, probs, alpha)
        ax = axes[0, j]
        ax.bar(values, probs, width=6.0, color=colors[j % len(colors)], alpha=0.75)
        ax.axvline(m, color="k", lw=1.5)
        ax.axvline(c, color="k", ls="--", lw=1.5)
        ax.set_title(f"{name}\nmean {m:.1f}, CVaR$_{{{alpha:g}}}$ {c:.1f}", fontsize=10)
        ax.set_xlabel("episode return (undiscounted)")
    axes[0, 0].set_ylabel("probability")
    handles = [plt.Line2D([], [], color="k", lw=1.5), plt.Line2D([], [], color="k", ls="--", lw=1.5)]
    fig.legend(handles, ["mean", f"CVaR$_{{{alpha:g}}}$: the mean of the worst {alpha:.0%}"], loc="lower center",
               ncol=2, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)


def return_histograms(returns: dict, alpha: float = 0.1, path=None):
    """``returns`` = {algo: [episode returns of seed 0, of seed 1, ...]} (or one array): one panel per
    algorithm, the episodes of all seeds pooled; the title gives the pooled mean and CVaR_α (Table 2 averages
    the per-seed values instead), the lines mark them."""
    names = list(returns)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False, sharex=True)
    pooled = {name: np.concatenate([np.asarray(x, float).ravel() for x in (
        returns[name] if isinstance(returns[name], (list, tuple)) else [returns[name]])]) for name in names}
    lo, hi = min(r.min() for r in pooled.values()), max(r.max() for r in pooled.values())   # one axis for all
    bins = np.arange(lo - 2.5, hi + 7.5, 5.0) if hi - lo <= 400 else np.linspace(lo - 5, hi + 5, 40)  # car: × 5
    for j, name in enumerate(names):
        per_seed = returns[name] if isinstance(returns[name], (list, tuple)) else [returns[name]]
        r, ax = pooled[name], axes[0, j]
        ax.hist(r, bins=bins, color=_color(name, j), alpha=0.7)
        m, c = r.mean(), cvar(r, alpha)
        ax.axvline(m, color="k", lw=1.5)
        ax.axvline(c, color="k", ls="--", lw=1.5)
        seeds = f"{len(per_seed)} seeds pooled, " if len(per_seed) > 1 else ""
        ax.set_title(f"{name} ({seeds}{r.size} episodes)\nmean {m:.1f}, CVaR$_{{{alpha:g}}}$ {c:.1f}", fontsize=10)
        ax.set_xlabel("episode return")
    axes[0, 0].set_ylabel("episodes")
    handles = [plt.Line2D([], [], color="k", lw=1.5), plt.Line2D([], [], color="k", ls="--", lw=1.5)]
    fig.legend(handles, ["mean (pooled)", f"CVaR$_{{{alpha:g}}}$ (pooled)"], loc="lower center", ncol=2,
               fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))                                  # the legend below the panels
    return _save(fig, path)


def quantile_functions(curves: dict, path=None):
    """``curves`` = {algo: {"tau" (N,), "learned" (seeds, N), "empirical" (seeds, n) discounted returns
    from s0, optional "seeds" (their numbers), "gaussian"}}: per seed (a shade each), the critic's quantile
    curve (solid) and that policy's empirical quantiles from rollouts (dashed, same shade)."""
    names = list(curves)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.9), sharey=True, squeeze=False)
    for j, name in enumerate(names):
        c, ax = curves[name], axes[0, j]
        tau = np.asarray(c["tau"])
        learned = np.atleast_2d(c["learned"])                                      # (seeds, N)
        empirical = np.atleast_2d(np.asarray(c["empirical"], float))               # (seeds, n)
        seeds = list(c.get("seeds", range(len(learned))))
        for k, (z, e, look) in enumerate(zip(learned, empirical, _seed_looks(name, j, len(learned)))):
            emp = np.quantile(e, tau, method="inverted_cdf")                        # (N,)
            ax.plot(tau, z, color=look["color"], lw=1.6, label=f"seed {seeds[k]}")
            ax.plot(tau, emp, color=look["color"], lw=1.2, ls="--")
        ax.axvspan(0, 0.1, color="0.9", zorder=0)
        ax.set_title(name + (" (Gaussian μ + σΦ⁻¹(τ))" if c.get("gaussian") else ""))
        ax.set_xlabel("quantile level τ (grey: τ ≤ 0.1, the CVaR's tail)")
        ax.legend(fontsize=7.5, loc="lower right")
    axes[0, 0].set_ylabel("discounted return from s0")
    handles = [plt.Line2D([], [], color="0.3", lw=1.6), plt.Line2D([], [], color="0.3", lw=1.2, ls="--")]
    fig.legend(handles, ["learned Z(s0, π(s0); τ)", "empirical quantiles of that policy's rollouts"],
               loc="lower center", ncol=2, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(fig, path)


def policy_trace(traces: dict, v, x: float = 1.0, speed_limit: float = 1.0, path=None):
    """``traces`` = {algo: {seed: [{"env_step", "policy" (n_v,), "total_steps", "risky_steps"}, ...]}}: per
    algorithm (row) and seed (column), the policy a(x, v) at position x against training time (colour: −1 brake,
    +1 full throttle), the speed limit dashed; each title gives the greedy episode of the final policy: its time
    points and how many of them are risky (Table 2's "Total Steps" / "Risky Steps")."""
    names = list(traces)
    n_seeds = max(len(t) for t in traces.values())
    fig, axes = plt.subplots(len(names), n_seeds, figsize=(2.6 * n_seeds + 1, 2.5 * len(names) + 0.4),
                             squeeze=False, sharex=True, sharey=True)
    v = np.asarray(v)
    for i, name in enumerate(names):
        for j in range(n_seeds):
            ax = axes[i, j]
            if j >= len(traces[name]):
                ax.axis("off")
                continue
            seed, rows = list(traces[name].items())[j]
            steps = np.array([r["env_step"] for r in rows])                      # (n_evals,)
            img = np.array([r["policy"] for r in rows]).T                        # (n_v, n_evals)
            half = (steps[1] - steps[0]) / 2 if len(steps) > 1 else 0.5
            im = ax.imshow(img, aspect="auto", origin="lower", cmap="coolwarm", vmin=-1, vmax=1,
                           extent=[steps[0] - half, steps[-1] + half, v[0], v[-1]])
            ax.axhline(speed_limit, color="k", ls="--", lw=0.8)
            last = rows[-1]
            ax.set_title(f"{name}, seed {seed}\nfinal: {last['total_steps']} time points, {last['risky_steps']} risky",
                         fontsize=8)
            if i == len(names) - 1:
                ax.set_xlabel("environment step")
        axes[i, 0].set_ylabel(f"speed v (at x = {x:g})")
    fig.colorbar(im, ax=axes, shrink=0.8, label="action a(x, v): −1 brake, +1 full throttle")
    fig.suptitle(f"The policy a(x = {x:g}, v) during training, one panel per run (dashed: the speed limit; "
                 f"near-white: a ≈ 0, as while the actor is still frozen)", fontsize=10)
    return _save(fig, path)
