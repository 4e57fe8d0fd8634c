"""The actors: O-RAAC's perturbation model and RAAC's plain deterministic policy.

O-RAAC (paper eq. 8 and Appendix "Actor architecture"):

    π_θ(s) = b + λ ξ_θ(s, b),   b ~ VAE(s)

ξ_θ is an MLP on [s, b] (400-300-300 hidden ReLU units for MuJoCo, 64-64 for the car) whose output is
saturated by tanh; we scale it by λ and by the half-range of the action space, so the perturbation moves b
by at most λ·(high − low)/2 per dimension, then clip π(s) to the action bounds (as BCQ does).

RAAC (Section 3.4, "we remove b and set λ = 1"): π_θ(s) = centre + half·tanh(MLP(s)), an ordinary
deterministic actor covering the whole action box.
"""
from __future__ import annotations

import autograd.numpy as anp
import numpy as np

from .nn import F32, init_mlp, mlp, tanh
from .vae import behaviour


def init_actor(rng: np.random.Generator, S: int, A: int, hidden=(400, 300, 300), perturbation: bool = True):
    """ξ_θ(s, b) (inputs S + A) if ``perturbation``, else RAAC's π_θ(s) (inputs S); output A."""
    return init_mlp(rng, [S + A if perturbation else S, *hidden, A])


def perturb(params, s, b, lam: float, low, high):
    """π(s) = clip(b + λ·half·tanh(ξ_θ(s, b)), low, high): s (B, S), b (B, A) -> (B, A)."""
    half = (high - low) * F32(0.5)                                          # (A,)
    xi = tanh(mlp(params, anp.concatenate([s, b], axis=-1)))            # (B, A) in (−1, 1)
    return anp.clip(b + F32(lam) * half * xi, low, high)


def raac(params, s, low, high):
    """RAAC's actor: centre + half·tanh(MLP(s)): s (B, S) -> (B, A) inside [low, high]."""
    centre, half = (high + low) * F32(0.5), (high - low) * F32(0.5)
    return centre + half * tanh(mlp(params, s))


def policy(params, s, b, lam: float, low, high):
    """The actor's action: the perturbation model if ``b`` is given, RAAC's actor if ``b`` is None."""
    return raac(params, s, low, high) if b is None else perturb(params, s, b, lam, low, high)


def act(actor_params, vae_params, s, lam: float, low, high, rng: np.random.Generator | None = None):
    """The action of acting on normalised states s (n, S): π(s) with b the VAE's most typical action (b ~ VAE(s)
    given ``rng``), or RAAC's actor when ``vae_params`` is empty (no VAE)."""
    b = behaviour(vae_params, s, low, high, rng) if vae_params else None
    return policy(actor_params, s, b, lam, low, high)
