"""Risk metrics of a sample of episode returns: the numbers every table in the project reports.

``cvar(returns, alpha)`` is Acerbi's formula (paper eq. 7, Section 3.2) applied to the *empirical* distribution
of the returns: CVaR_α = (1/α) ∫_0^α F⁻¹(u) du, where F⁻¹ is the empirical quantile function (a step function).
When α·n is a whole number this is exactly "the mean of the worst α·n returns"; otherwise the return on the
boundary enters with a fractional weight. It is defined for any n ≥ 1 (with n < 1/α it is the worst return
itself) and is never empty and never NaN.
"""
from __future__ import annotations

import numpy as np

from .utils import TinyOraacError


def _returns_array(returns) -> np.ndarray:
    x = np.asarray(returns, dtype=np.float64).ravel()
    if x.size == 0:
        raise TinyOraacError("cannot compute a risk metric of zero returns: evaluate at least one episode")
    if not np.all(np.isfinite(x)):
        raise TinyOraacError(f"returns contain {np.sum(~np.isfinite(x))} non-finite values (NaN or inf): "
                             f"the rollout that produced them diverged")
    return x


def cvar(returns, alpha: float = 0.1) -> float:
    """Empirical CVaR_α of a sample (lower tail): (1/α) ∫_0^α F⁻¹(u) du with F the empirical CDF."""
    if not 0.0 < alpha <= 1.0:
        raise TinyOraacError(f"CVaR level alpha must be in (0, 1], got {alpha}")
    x = np.sort(_returns_array(returns))  # (n,) ascending: x[i] is F⁻¹ on ((i)/n, (i+1)/n]
    n = x.size
    # weight of sample i inside [0, α]: the length of (i/n, (i+1)/n] ∩ [0, α], divided by α
    lo = np.arange(n) / n
    w = np.clip(alpha - lo, 0.0, 1.0 / n) / alpha  # (n,), sums to 1
    return float(np.dot(w, x))


def distribution_cvar(values, probs, alpha: float = 0.1) -> float:
    """Acerbi's CVaR_α = (1/α) ∫_0^α F⁻¹(u) du of a finite distribution: atoms ``values`` (ascending) with
    probabilities ``probs``; each atom weighs the part of its probability mass that lies inside [0, α]."""
    cum = np.concatenate([[0.0], np.cumsum(probs)])                 # (n+1,) F at the atoms' left edges
    w = np.clip(np.minimum(cum[1:], alpha) - cum[:-1], 0.0, None)   # (n,) mass of each atom inside [0, α]
    return float(np.dot(w, values) / alpha)


def summarize(returns, alpha: float = 0.1) -> dict:
    """``{"cvar_0.1": ..., "mean": ..., "n": ...}`` for one sample of episode returns (key uses ``alpha``)."""
    x = _returns_array(returns)
    return {f"cvar_{alpha:g}": cvar(x, alpha), "mean": float(np.mean(x)), "n": int(x.size)}


def mean_std(values) -> dict:
    """``{"mean": m, "std": s}`` over seeds (population std, as the paper's tables report spread)."""
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(np.mean(v)), "std": float(np.std(v))}
