"""The distributional critic: an implicit quantile network (IQN) for continuous actions, and its loss.

Paper Section 3.1 and Appendix "Critic architecture":

    Z(s, a; τ) = f( m_saτ( m_sa([ψ_s(s), ψ_a(a)]), ψ_τ(τ) ) ),      m_saτ(u₁, u₂) = u₁ ⊙ u₂

* ψ_s, ψ_a: one ReLU layer of width d each (d = 64 for the car, 256 for MuJoCo);
* m_sa: one ReLU layer on the concatenation [ψ_s(s), ψ_a(a)] (2d -> n);
* ψ_τ: a ReLU layer on 16 cosine features cos(π i τ), i = 1..16 (Dabney et al. 2018, eq. 4), to width n;
* f: an MLP with one hidden ReLU layer of 32 units and a scalar output.
The appendix gives m_sa "a single hidden layer with n = 16 units" and ψ_τ: R → R^n, so the product lives in
R^16 (``merge=16``, the ``paper`` preset). ``merge=None`` makes it d wide instead, as tinyoraac's CPU preset
does (the setting its published results were made with); the per-τ arrays are then (B, N, d), 4× larger at
d = 64 (docs/speed.md measures what n = 16 would save, and what it changes).

Speed: the (s, a) embedding u₁ is computed **once per sample** (B, d) and broadcast over the N quantile
levels, never tiled to B·N rows as in the authors' code. That alone halves the cost of an update. Differentiated
arrays get new axes with ``expand_dims`` / ``squeeze`` rather than by indexing (``u1[:, None]``): the gradient
of an index scatters into a fresh array of zeros with ``np.add.at``, that of ``expand_dims`` is a reshape
(same numbers, an actor update 20% faster on the car).
"""
from __future__ import annotations

import autograd.numpy as anp
import numpy as np

from .nn import F32, init_linear, init_mlp, linear, mean, mlp

N_COS = 16  # number of cosine basis functions of ψ_τ (Appendix, following Dabney et al. 2018)


def init_critic(rng: np.random.Generator, S: int, A: int, d: int = 256, f_hidden: int = 32,
                n_cos: int = N_COS, merge: int | None = None) -> dict:
    """Parameters of Z(s, a; τ) for state dim S and action dim A; the product u₁ ⊙ u₂ is ``merge`` wide (None: d)."""
    n = d if merge is None else merge
    return {"psi_s": init_linear(rng, S, d), "psi_a": init_linear(rng, A, d),
            "m_sa": init_linear(rng, 2 * d, n), "psi_tau": init_linear(rng, n_cos, n),
            "f": init_mlp(rng, [n, f_hidden, 1])}


def cosine_features(tau, n_cos: int = N_COS):
    """cos(π i τ) for i = 1..n: tau (B, N) -> (B, N, n)."""
    i = np.arange(1, n_cos + 1, dtype=F32)           # (n,)
    return anp.cos(F32(np.pi) * tau[..., None] * i)  # (B, N, 1) * (n,) -> (B, N, n)


def embed_sa(params: dict, s, a):
    """u₁ = m_sa([ψ_s(s), ψ_a(a)]): s (B, S), a (B, A) -> (B, n). Once per sample."""
    h = anp.concatenate([linear(params["psi_s"], s, True), linear(params["psi_a"], a, True)], axis=-1)
    return linear(params["m_sa"], h, True)           # (B, 2d) -> (B, n)


def quantiles_from_embedding(params: dict, u1, tau):
    """Z for a precomputed u₁ (B, n) at levels tau (B, N) -> (B, N)."""
    n_cos = params["psi_tau"]["W"].shape[-2]                           # W (n_cos, n)
    u2 = linear(params["psi_tau"], cosine_features(tau, n_cos), True)  # (B, N, n)
    h = anp.expand_dims(u1, -2) * u2                                   # (B, 1, n) * (B, N, n) -> (B, N, n)
    return anp.squeeze(mlp(params["f"], h), -1)                        # (B, N, 1) -> (B, N)


def critic(params: dict, s, a, tau):
    """Z(s, a; τ): s (B, S), a (B, A), tau (B, N) -> quantile values (B, N)."""
    return quantiles_from_embedding(params, embed_sa(params, s, a), tau)


# ---------------------------------------------------------------------------------------------------------------
# The loss (paper eq. 2-4)
# ---------------------------------------------------------------------------------------------------------------
def td_errors(target, z):
    """δ_{τ_i, τ'_j} = [r + γ Z'(s', a'; τ'_j)] − Z(s, a; τ_i) (eq. 2): target (B, N'), z (B, N) -> (B, N, N')."""
    return target[..., None, :] - anp.expand_dims(z, -1)  # (B, 1, N') − (B, N, 1) -> (B, N, N')


def quantile_huber(delta, tau, kappa: float = 1.0):
    """L_κ(δ; τ) = |τ − 1{δ<0}| · H_κ(δ) (eq. 3), elementwise: delta (B, N, N'), tau (B, N) -> (B, N, N').

    H_κ(δ) = δ²/(2κ) if |δ| ≤ κ, |δ| − κ/2 otherwise. The indicator 1{δ<0} is a constant: a comparison
    has no gradient, so only the Huber factor is differentiated (as in Dabney et al. 2018). Branches are
    combined with boolean masks, which keeps the gradient in float32.
    """
    abs_delta = anp.abs(delta)
    small = abs_delta <= kappa                                         # (B, N, N') bool, constant
    huber = small * (delta * delta * (0.5 / kappa)) + (~small) * (abs_delta - 0.5 * kappa)
    weight = anp.abs(tau[..., None] - (delta < 0))                     # (B, N, 1) − (B, N, N') -> (B, N, N')
    return weight * huber


def critic_loss(params: dict, s, a, tau, target, kappa: float = 1.0):
    """L_critic(w) (eq. 4): mean over the batch of (1/(N·N')) Σ_i Σ_j L_κ(δ_ij; τ_i).

    ``target`` (B, N') is r + γ(1 − d) Z_{w'}(s', a'; τ') computed *outside* this function by the caller:
    being a constant here is the stop-gradient through the target network.
    """
    delta = td_errors(target, critic(params, s, a, tau))              # (B, N, N')
    per_pair = quantile_huber(delta, tau, kappa)                      # (B, N, N')
    return mean(per_pair)                                             # mean over b, i, j (eq. 4)
