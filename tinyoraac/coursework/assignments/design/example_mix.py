"""A worked example for the design assignment (notebook 04): p·mean + (1 − p)·CVaR_α as a distortion.

Both terms are expectations of the quantile function over a distribution of levels τ: τ ~ U(0, 1) for the
mean, τ ~ U(0, α) for CVaR_α (Acerbi, paper eq. 7). The mixture draws τ from the mixture of the two, whose CDF
is G(t) = p·t + (1 − p)·min(t/α, 1); since the actor draws τ = β(u) with u ~ U(0, 1) (eq. 6), β is the inverse
of G: piecewise linear, with a knee at u = G(α) = pα + 1 − p. (β(u) = p·u + (1 − p)·α·u is *not* the mixture:
it is CVaR at level p + (1 − p)α.)

Grade:   python -m tinyoraac.coursework grade design example_mix.py
Use it:  python -m tinyoraac.car --distortion example_mix.py:my_risk --algos raac --seeds 0
This is an example to learn from, not your design: the assignment asks for a measure of your own.
"""
import numpy as np


def my_risk(u, p=0.3, alpha=0.1):
    """p·mean + (1 − p)·CVaR_alpha: the inverse of the mixture CDF G(t) = p·t + (1 − p)·min(t/alpha, 1)."""
    u = np.asarray(u, dtype=np.float64)
    knee = p * alpha + 1 - p                                  # G(alpha): below it, tau < alpha
    return np.where(u <= knee, u / (p + (1 - p) / alpha), alpha + (u - knee) / max(p, 1e-12))
