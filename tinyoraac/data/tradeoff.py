"""Is there a choice between risk and return? The two checks every dataset of Table 1 passes before any learning.

The paper's effect (O-RAAC above O-D4PG in CVaR_0.1, Section 4.2) needs data in which a risk-neutral and a
risk-averse agent would choose differently: risky behaviour that pays **on average** but costs **in the tail**.
Otherwise avoiding the risk is also the mean's optimum, and the comparison is a tie.

1. ``per_step(ds)``: what a risky step earns over a safe one in the data (gain = r̄ on risky transitions −
   r̄ on safe ones), what it costs in expectation (c·p), their ratio ρ = c·p / gain (< 1: risky steps pay on
   average; the design aims at 0.5–0.9), and the tail at the critic's horizon: over H = 1/(1 − γ) risky steps
   (γ = 0.9: 10), the discounted CVaR_0.1 of the penalties against the discounted gain. The tail is "heavy"
   when that CVaR exceeds the gain: a CVaR_0.1 agent then prefers the safe step, a mean agent the risky one.
2. ``reference_check(name)``: the data's two behaviours, a *safer* and a *riskier* gait
   (``DatasetSpec.reference``), each run with the data's action noise for ``episodes`` (500 by default) episodes of
   the stochastic environment on the evaluation protocol's final seeds. The trade-off is real when the riskier
   one has the higher mean **and** the lower CVaR_0.1, each difference larger than twice its standard error
   (bootstrap over episodes; the two samples are independent, so the errors add in quadrature).

``python -m tinyoraac.data table`` prints both beside the dataset table (docs/datasets.md shows its output).
"""
from __future__ import annotations

import itertools

import numpy as np

from ..training import evaluate
from ..envs.mujoco import MAIN_DATASETS, RiskSpec, dataset_spec, make_env
from ..metrics import cvar
from .policies import load_policy
from ..utils import TinyOraacError

N_BOOT = 1000   # bootstrap resamples for the standard errors


def tail_penalty(risk: RiskSpec, gamma: float = 0.9, alpha: float = 0.1) -> float:
    """Upper-tail CVaR_α of the discounted penalty Σ_t γ^t c·B_t over H = round(1/(1 − γ)) risky steps, exact.

    Every one of the 2^H firing patterns of the Bernoulli draws B_t ~ B_p is enumerated with its probability."""
    H = int(round(1.0 / (1.0 - gamma)))
    if H > 16:
        raise TinyOraacError(f"gamma={gamma} gives a horizon of {H} steps; the exact enumeration stops at 16")
    pats = np.array(list(itertools.product((0, 1), repeat=H)), np.float64)        # (2^H, H)
    pen = risk.penalty * pats @ gamma ** np.arange(H)                            # (2^H,) discounted penalty
    prob = np.prod(np.where(pats == 1, risk.prob, 1 - risk.prob), axis=1)        # (2^H,)
    order = np.argsort(-pen)                                                     # worst (largest) first
    pen, prob = pen[order], prob[order]
    inside = np.clip(alpha - (np.cumsum(prob) - prob), 0.0, prob)                # mass of each in the top α
    return float(np.dot(inside, pen) / alpha)


def per_step(ds: dict, gamma: float = 0.9) -> dict:
    """Gain and cost of a risky step in ``ds`` (module docstring, check 1)."""
    risk = RiskSpec.from_dict(ds["metadata"]["risk"])
    r, risky = ds["rewards_bar"].astype(np.float64), ds["risky"]
    if risky.all() or not risky.any():
        raise TinyOraacError(f"{ds['metadata'].get('name')}: {risky.mean():.0%} of the transitions are risky; "
                             f"a trade-off needs both kinds")
    gain = float(r[risky].mean() - r[~risky].mean())
    cost = risk.penalty * risk.prob
    H = int(round(1.0 / (1.0 - gamma)))
    horizon_gain = gain * float(np.sum(gamma ** np.arange(H)))                   # discounted gain of H steps
    tail = tail_penalty(risk, gamma)
    return {"risky_fraction": float(risky.mean()), "gain": gain, "expected_penalty": cost,
            "ratio": cost / gain if gain > 0 else float("inf"), "pays_on_average": bool(cost < gain),
            "horizon": H, "horizon_gain": horizon_gain, "horizon_tail_penalty": tail,
            "heavy_tail": bool(tail > horizon_gain)}


def noisy(policy, noise: float, rng: np.random.Generator, speed=None):
    """The behaviour as the data contain it: the policy's action (at target speed ``speed`` for a speed-knob
    policy) plus N(0, noise²), clipped to [−1, 1]."""
    def act(obs):
        a = policy.act(obs, speed=speed)                                        # (n, A)
        return np.clip(a + noise * rng.standard_normal(a.shape), -1.0, 1.0)
    return act


def _bootstrap_se(x: np.ndarray, rng: np.random.Generator) -> tuple[float, float]:
    """Standard errors of the mean and of CVaR_0.1 of ``x`` (n,), by ``N_BOOT`` resamples of the episodes."""
    idx = rng.integers(len(x), size=(N_BOOT, len(x)))                            # (N_BOOT, n)
    boots = x[idx]
    return float(boots.mean(axis=1).std()), float(np.std([cvar(b, 0.1) for b in boots]))


def reference_check(name: str, episodes: int = 500, noise: float = 0.1, seed: int = evaluate.FINAL_SEED) -> dict:
    """The riskier vs the safer behaviour of dataset ``name`` (module docstring, check 2)."""
    spec = dataset_spec(name)
    if not spec.reference:
        raise TinyOraacError(f"{name} has one behaviour policy; the reference check needs a safer and a riskier "
                             f"one (the datasets of {sorted(MAIN_DATASETS)})")
    if episodes < 2:
        raise TinyOraacError(f"episodes must be at least 2, got {episodes}")
    out = {"dataset": name, "episodes": episodes, "noise": noise, "seed": seed}
    rng = np.random.default_rng([seed, 7])
    for role, (policy, speed) in zip(("safer", "riskier"), spec.reference):
        res = evaluate.evaluate(lambda: make_env(name), noisy(load_policy(policy), noise, rng, speed),
                                episodes=episodes, seed=seed)
        x = res["returns"]
        se_mean, se_cvar = _bootstrap_se(x, rng)
        label = policy if speed is None else f"{policy} at v* = {speed:g}"
        out[role] = {"policy": label, "mean": float(x.mean()), "cvar_0.1": cvar(x, 0.1), "se_mean": se_mean,
                     "se_cvar": se_cvar, "duration": float(res["lengths"].mean()),
                     "full_episodes": float(np.mean(res["lengths"] == spec.horizon)),
                     "risky_steps": float(res["risky"].mean())}
    s, r = out["safer"], out["riskier"]
    for m, se in (("mean", "se_mean"), ("cvar_0.1", "se_cvar")):
        out[f"d_{m}"] = r[m] - s[m]
        out[f"se_d_{m}"] = float(np.hypot(r[se], s[se]))
    out["passes"] = bool(out["d_mean"] > 2 * out["se_d_mean"] and -out["d_cvar_0.1"] > 2 * out["se_d_cvar_0.1"])
    return out


def markdown(per_steps: dict, checks: dict) -> str:
    """The two tables of docs/datasets.md: ``{name: per_step(...)}`` and ``{name: reference_check(...)}``."""
    rows = ["| dataset | risky fraction | gain of a risky step (r̄ risky − safe) | expected penalty c·p | ρ = c·p / gain "
            "| pays on average? | 10-step discounted gain | 10-step CVaR_0.1 of the penalty | heavy tail? |",
            "|---|---|---|---|---|---|---|---|---|"]
    for n, t in per_steps.items():
        rows.append(f"| {n} | {t['risky_fraction']:.2f} | {t['gain']:.2f} | {t['expected_penalty']:.2f} | "
                    f"{t['ratio']:.2f} | {'yes' if t['pays_on_average'] else 'no'} | {t['horizon_gain']:.1f} | "
                    f"{t['horizon_tail_penalty']:.1f} | {'yes' if t['heavy_tail'] else 'no'} |")
    if not checks:
        return "\n".join(rows) + "\n"
    ref = ["| dataset | policy (safer / riskier) | mean | CVaR_0.1 | riskier − safer: mean | riskier − safer: CVaR_0.1 "
           "| duration | full episodes | risky steps | passes? |", "|---|---|---|---|---|---|---|---|---|---|"]
    for n, c in checks.items():
        s, r = c["safer"], c["riskier"]
        ref.append(f"| {n} ({c['episodes']} episodes) | {s['policy']} / {r['policy']} | {s['mean']:.0f} / "
                   f"{r['mean']:.0f} | {s['cvar_0.1']:.0f} / {r['cvar_0.1']:.0f} | "
                   f"{c['d_mean']:+.0f} ± {c['se_d_mean']:.0f} | {c['d_cvar_0.1']:+.0f} ± {c['se_d_cvar_0.1']:.0f} | "
                   f"{s['duration']:.0f} / {r['duration']:.0f} | {s['full_episodes']:.0%} / "
                   f"{r['full_episodes']:.0%} | {s['risky_steps']:.0f} / {r['risky_steps']:.0f} | "
                   f"{'yes' if c['passes'] else 'no'} |")
    return "\n".join(rows) + "\n\n" + "\n".join(ref) + "\n"
