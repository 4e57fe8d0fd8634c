"""What a dataset says about risk: risky fraction, threshold calibration, trade-off check, behaviour estimate.

- ``behavior_estimate`` is the appendix's estimate of the behaviour policy ("Behavior policies"): split the data
  into chunks of 200 (HalfCheetah) / 500 (Hopper, Walker2d) steps, sample the stochastic reward once, bootstrap
  the chunk returns into 10 data sets, report mean and CVaR_0.1 with their std over the bootstrap.
- ``calibrate_threshold`` is the rule behind the thresholds in ``envs.mujoco.DATASETS``: keep the paper's
  threshold when it puts 25–90 % ("roughly 30–90 %") of the transitions in the risky region (the paper's premise, Section 4.2:
  "most of the support of the data set lies in the risky region"); otherwise use the median of the risk
  variable over ``next_observations`` (half of the data risky), rounded (0.01 rad / 0.1 m/s).
- the trade-off checks (does a risky step pay on average and cost in the tail? does the riskier behaviour have
  the higher mean and the lower CVaR_0.1?) are in ``tradeoff.py``; ``describe`` records the first.
"""
from __future__ import annotations

import numpy as np

from ..envs.mujoco import RiskSpec, dataset_spec, paper_risk, risk_variable
from ..metrics import cvar, mean_std
from .tradeoff import markdown as tradeoff_markdown, per_step, reference_check
from ..utils import TinyOraacError, as_generator
from .schema import relabel


def episode_ends(ds: dict) -> np.ndarray:
    """Index one past the last transition of each episode (the last row closes the last episode)."""
    ends = np.flatnonzero(ds["terminals"] | ds["timeouts"]) + 1
    T = len(ds["terminals"])
    return ends if ends.size and ends[-1] == T else np.append(ends, T)


def episode_returns(ds: dict, key: str = "rewards") -> np.ndarray:
    """Sum of ``ds[key]`` over each episode."""
    return np.add.reduceat(ds[key].astype(np.float64), np.r_[0, episode_ends(ds)[:-1]])


def describe(ds: dict) -> dict:
    """Risky fraction, risk-variable quantiles, episode returns (r̄ and stochastic) and the trade-off check."""
    risk = RiskSpec.from_dict(ds["metadata"]["risk"])
    x = risk_variable(risk, ds["next_observations"])
    ret = episode_returns(ds, "rewards")
    paper = paper_risk(ds["metadata"]["env"], ds["metadata"]["level"])
    return {"transitions": int(len(x)), "episodes": int(len(ret)), "terminals": int(ds["terminals"].sum()),
            "risky_fraction": float(ds["risky"].mean()),
            "risky_fraction_paper_threshold": float(np.mean(risk_variable(paper, ds["next_observations"])
                                                            > paper.threshold)),
            "risk_variable_quantiles": {f"q{q:g}": float(np.quantile(x, q)) for q in (0.1, 0.5, 0.9)},
            "return_bar_mean": float(episode_returns(ds, "rewards_bar").mean()),
            "return_mean": float(ret.mean()), "return_cvar_0.1": cvar(ret, 0.1),
            "episode_length_mean": float(len(x) / len(ret)),
            "episodes_full": float(np.mean(np.diff(np.r_[0, episode_ends(ds)]) == ds["metadata"]["horizon"])),
            "tradeoff": per_step(ds) if 0 < ds["risky"].mean() < 1 else None}


def calibrate_threshold(ds: dict, lo: float = 0.25, hi: float = 0.9) -> tuple[float, str]:
    """(threshold, rule): the paper's if its risky fraction is in [lo, hi], else the median of the risk variable."""
    m = ds["metadata"]
    paper = paper_risk(m["env"], m["level"])
    x = risk_variable(paper, ds["next_observations"])
    frac = float(np.mean(x > paper.threshold))
    if lo <= frac <= hi:
        return paper.threshold, "paper"
    step = 0.01 if paper.two_sided else 0.1
    thr = float(np.round(np.median(x) / step) * step)
    return thr, f"median of the risk variable (paper's {paper.threshold:g} gives {frac:.0%} risky)"


def behavior_estimate(ds: dict, rng, n_boot: int = 10, chunk: int | None = None, alpha: float = 0.1) -> dict:
    """Appendix estimate: ``chunk``-step chunks (horizon by default), one reward realization, ``n_boot`` resamples.

    Returns ``{"mean": {"mean", "std"}, "cvar_0.1": {"mean", "std"}, "n_chunks", "chunk", "n_boot"}``.
    """
    rng = as_generator(rng)
    chunk = chunk or ds["metadata"]["horizon"]
    r = relabel(ds, rng)["rewards"].astype(np.float64)
    n = len(r) // chunk
    if n == 0:
        raise TinyOraacError(f"dataset has {len(r)} transitions, fewer than one chunk of {chunk}")
    returns = r[:n * chunk].reshape(n, chunk).sum(axis=1)  # (n,) one return per chunk
    boots = [returns[rng.integers(n, size=n)] for _ in range(n_boot)]
    return {"mean": mean_std([b.mean() for b in boots]),
            f"cvar_{alpha:g}": mean_std([cvar(b, alpha) for b in boots]),
            "n_chunks": n, "chunk": chunk, "n_boot": n_boot}


def markdown_table(datasets: dict, seed: int = 0, episodes: int = 500) -> str:
    """The docs/datasets.md tables for ``{name: dataset}``: risk set-up and behaviour returns; the per-step
    trade-off; the reference check of the two-gait datasets (``episodes`` each)."""
    rows = ["| dataset | risk event (threshold rule) | penalty | risky fraction (at paper threshold) | "
            "behaviour episodes: mean / CVaR_0.1, full length | appendix estimate (chunks, 10 bootstraps): mean / "
            "CVaR_0.1 | size (episodes) |", "|---|---|---|---|---|---|---|"]
    steps = {}
    for name, ds in datasets.items():
        st, risk = describe(ds), RiskSpec.from_dict(ds["metadata"]["risk"])
        if st["tradeoff"] is not None:
            steps[name] = st["tradeoff"]
        est = behavior_estimate(ds, np.random.default_rng(seed))
        var = f"\\|{risk.name}\\|" if risk.two_sided else risk.name
        rule = ds["metadata"].get("threshold_rule", "paper")
        rows.append(f"| {name} | {var} > {risk.threshold:g} ({rule}) | {risk.penalty:g}·B_{risk.prob:g} | "
                    f"{st['risky_fraction']:.2f} ({st['risky_fraction_paper_threshold']:.2f}) | "
                    f"{st['return_mean']:.0f} / {st['return_cvar_0.1']:.0f}, {st['episodes_full']:.0%} | "
                    f"{est['mean']['mean']:.0f} ± {est['mean']['std']:.0f} / "
                    f"{est['cvar_0.1']['mean']:.0f} ± {est['cvar_0.1']['std']:.0f} | "
                    f"{st['transitions']} ({st['episodes']}) |")
    checks = {n: reference_check(n, episodes) for n in datasets if dataset_spec(n).reference}
    return "\n".join(rows) + "\n\n" + tradeoff_markdown(steps, checks)
