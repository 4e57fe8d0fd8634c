"""The car's figures (Section 5.1, Appendix "Car"). Each function takes plain data (arrays, dicts), returns the
Figure and, given a ``path``, saves it as a PNG.

* ``trajectories``: the paper's "car_trajs" figure (Appendix "Car"): position, velocity (with the speed limit)
  and acceleration against time, one line per seed, one column per algorithm;
* ``return_histograms``: the distribution of evaluation returns per algorithm, mean and CVaR_α marked;
* ``quantile_functions``: the learned quantile function Z(s0, π(s0); τ) against the empirical quantiles of the
  discounted returns of rollouts from s0 (for WCPG the Gaussian μ + σΦ⁻¹(τ));
* ``policy_trace``: the car's policy a(x = 1, v) against training time, one panel per algorithm and seed.
"""
from __future__ import annotations

import numpy as np

from ..metrics import cvar
from .common import _save, plt

COLORS = {"RAAC": "tab:blue", "D4PG": "tab:red", "WCPG": "tab:green"}


def _color(name: str, i: int = 0):
    return COLORS.get(name.upper(), f"C{i % 10}")


def trajectories(trajs: dict, dt: float = 0.1, speed_limit: float = 1.0, goal: float = 2.5, path=None):
    """``trajs`` = {algo: [(obs (L+1, 2), actions (L, 1)), ...] one pair per seed}: a 3 × n_algos grid."""
    names = list(trajs)
    fig, axes = plt.subplots(3, len(names), figsize=(4.2 * len(names), 7.5), sharex=True, sharey="row",
                             squeeze=False)
    for j, name in enumerate(names):
        for k, (obs, act) in enumerate(trajs[name]):
            obs, act = np.asarray(obs), np.asarray(act)
            t = np.arange(len(obs)) * dt                                            # (L+1,)
            kw = dict(color=_color(name, j), alpha=0.75, lw=1.4, label=f"seed {k}" if j == 0 else None)
            axes[0, j].plot(t, obs[:, 0], **kw)
            axes[1, j].plot(t, obs[:, 1], **kw)
            axes[2, j].step(t[:-1], act[:, 0], where="post", **kw)
        axes[0, j].axhline(goal, color="k", ls=":", lw=1)
        axes[1, j].axhline(speed_limit, color="k", ls="--", lw=1)
        axes[1, j].text(0.02, speed_limit, " speed limit", va="bottom", transform=axes[1, j].get_yaxis_transform())
        axes[0, j].set_title(name)
        axes[2, j].set_xlabel("time (s)")
    for i, label in enumerate(["position x", "velocity v", "acceleration a"]):
        axes[i, 0].set_ylabel(label)
    axes[2, 0].set_ylim(-1.1, 1.1)
    # a policy that never reaches the goal drives off for 400 steps: keep the axes on the interesting region
    axes[0, 0].set_ylim(-0.3, goal + 0.5)
    axes[1, 0].set_ylim(-0.3, 2.6)
    reached = [len(o) for runs in trajs.values() for o, _ in runs if np.nanmax(np.asarray(o)[:, 0]) >= goal]
    if reached:
        axes[2, 0].set_xlim(0, 1.3 * max(reached) * dt)
    fig.suptitle("Car trajectories of the final policies (one line per seed; axes clipped to the road to the goal)")
    fig.tight_layout()
    return _save(fig, path)


def return_histograms(returns: dict, alpha: float = 0.1, path=None):
    """``returns`` = {algo: array of episode returns (pooled over seeds)}: one panel per algorithm."""
    names = list(returns)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.2), squeeze=False)
    for j, name in enumerate(names):
        r, ax = np.asarray(returns[name], float).ravel(), axes[0, j]
        lo, hi = r.min(), r.max()                  # own range per panel; the car's returns are multiples of 5
        bins = np.arange(lo - 2.5, hi + 7.5, 5.0) if hi - lo <= 400 else np.linspace(lo - 5, hi + 5, 40)
        ax.hist(r, bins=bins, color=_color(name, j), alpha=0.7)
        m, c = r.mean(), cvar(r, alpha)
        ax.axvline(m, color="k", lw=1.5, label=f"mean {m:.1f}")
        ax.axvline(c, color="k", ls="--", lw=1.5, label=f"CVaR$_{{{alpha:g}}}$ {c:.1f}")
        ax.set_title(name)
        ax.set_xlabel("episode return")
        ax.legend(fontsize=8, loc="best")
    axes[0, 0].set_ylabel("episodes")
    fig.tight_layout()
    return _save(fig, path)


def quantile_functions(curves: dict, path=None):
    """``curves`` = {algo: {"tau" (N,), "learned" (seeds, N), "empirical" (seeds, n) discounted returns
    from s0}}: per seed, the critic's quantile curve (colour) and that policy's empirical quantiles (dashed)."""
    names = list(curves)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), sharey=True, squeeze=False)
    for j, name in enumerate(names):
        c, ax = curves[name], axes[0, j]
        tau = np.asarray(c["tau"])
        for k, z in enumerate(np.atleast_2d(c["learned"])):
            ax.plot(tau, z, color=_color(name, j), alpha=0.6, lw=1.2, label="learned Z(s0, π(s0); τ)" if k == 0
                    else None)
        for k, e in enumerate(np.atleast_2d(np.asarray(c["empirical"], float))):   # one row per seed
            emp = np.quantile(e, tau, method="inverted_cdf")                        # (N,)
            ax.plot(tau, emp, color="k", lw=1, ls="--", label="empirical (rollouts)" if k == 0 else None)
        ax.axvspan(0, 0.1, color="0.9", zorder=0)
        ax.set_title(name + (" (Gaussian)" if c.get("gaussian") else ""))
        ax.set_xlabel("quantile level τ")
        ax.legend(fontsize=8, loc="lower right")
    axes[0, 0].set_ylabel("discounted return from s0")
    fig.tight_layout()
    return _save(fig, path)


def policy_trace(traces: dict, v, x: float = 1.0, speed_limit: float = 1.0, path=None):
    """``traces`` = {algo: {seed: [{"env_step", "policy" (n_v,), "total_steps", "risky_steps"}, ...]}}: per
    algorithm (row) and seed (column), the policy a(x, v) against training time (colour: −1 brake, +1 throttle),
    the speed limit dashed; the title gives the greedy episode's final total / risky steps."""
    names = list(traces)
    n_seeds = max(len(t) for t in traces.values())
    fig, axes = plt.subplots(len(names), n_seeds, figsize=(2.6 * n_seeds + 1, 2.3 * len(names)), squeeze=False,
                             sharex=True, sharey=True)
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
            ax.set_title(f"{name} seed {seed}: {last['total_steps']} / {last['risky_steps']}", fontsize=8)
            if i == len(names) - 1:
                ax.set_xlabel("environment step")
        axes[i, 0].set_ylabel(f"v  (a at x = {x:g})")
    fig.colorbar(im, ax=axes, shrink=0.8, label="action a")
    return _save(fig, path)
