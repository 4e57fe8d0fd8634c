"""The conditional VAE that learns the behaviour policy π^IL (paper Section 3.3, eq. 9-10).

    μ, Σ = E_φ1(s, a);   z ~ N(μ, Σ);   b = D_φ2(s, z)                                        (eq. 9)
    L_VAE(φ) = E[(a − D(s, z))² + ½ KL(N(μ, Σ) ‖ N(0, I))]                                  (eq. 10)

Details follow BCQ (Fujimoto et al. 2019, their Appendix D and public code), which the paper builds on:
* encoder and decoder are MLPs with two hidden ReLU layers (750 units in the paper, configurable);
* the latent dimension is 2·|A|; the encoder outputs μ and log σ, with log σ clamped to [−4, 15];
* the decoder squashes with tanh into the action bounds;
* to generate from the prior (a new state, Section 3.3 last line), z ~ N(0, I) is clipped to [−0.5, 0.5],
  which keeps b near the modes the decoder saw in training. With ``z=0`` the decoder gives its most
  typical action, used by the deterministic policy ``act``.
"""
from __future__ import annotations

import autograd.numpy as anp
import numpy as np

from .nn import F32, init_mlp, mean, mlp, tanh

LOG_STD_MIN, LOG_STD_MAX = -4.0, 15.0  # BCQ's clamp of log σ
PRIOR_CLIP = 0.5                       # BCQ's clip of z ~ N(0, I) when decoding from the prior


def init_vae(rng: np.random.Generator, S: int, A: int, hidden=(750, 750), latent: int | None = None) -> dict:
    """Encoder (S+A -> 2L) and decoder (S+L -> A) for latent dimension L = 2·A by default."""
    L = 2 * A if latent is None else latent
    return {"enc": init_mlp(rng, [S + A, *hidden, 2 * L]), "dec": init_mlp(rng, [S + L, *hidden, A])}


def latent_dim(params: dict) -> int:
    return params["enc"][-1]["W"].shape[-1] // 2


def encode(params: dict, s, a):
    """E_φ1(s, a): s (B, S), a (B, A) -> μ (B, L), log σ (B, L) clamped to [−4, 15]."""
    out = mlp(params["enc"], anp.concatenate([s, a], axis=-1))     # (B, 2L)
    L = out.shape[-1] // 2
    return out[..., :L], anp.clip(out[..., L:], LOG_STD_MIN, LOG_STD_MAX)


def decode(params: dict, s, z, low, high):
    """D_φ2(s, z) -> b (B, A) inside [low, high] by a scaled tanh."""
    centre, half = (high + low) * F32(0.5), (high - low) * F32(0.5)  # (A,)
    return centre + half * tanh(mlp(params["dec"], anp.concatenate([s, z], axis=-1)))


def vae_loss(params: dict, s, a, eps, low, high):
    """L_VAE (eq. 10) with the re-parameterisation z = μ + σ·ε; ``eps`` (B, L) ~ N(0, I) is passed in.

    Returns the scalar loss. KL(N(μ, σ²) ‖ N(0, 1)) = ½ Σ (μ² + σ² − 1 − log σ²) per sample.
    """
    mu, log_std = encode(params, s, a)
    std = anp.exp(log_std)
    b = decode(params, s, mu + std * eps, low, high)                    # (B, A)
    recon = mean((a - b) ** 2)                                          # mean over batch and action dims
    kl = mean(mu * mu + std * std - 1.0 - 2.0 * log_std) * 0.5          # mean over batch and latent dims
    return recon + 0.5 * kl


def sample(params: dict, s, rng: np.random.Generator, low, high):
    """b ~ VAE(s): decode z ~ N(0, I) clipped to ±0.5 (not differentiated; used for the actor's b)."""
    B = s.shape[-2]                                                  # the rows of s (B, S)
    z = np.clip(rng.standard_normal((B, latent_dim(params))), -PRIOR_CLIP, PRIOR_CLIP).astype(F32)   # (B, L)
    return decode(params, s, z, low, high)


def mode(params: dict, s, low, high):
    """The decoder at z = 0: the deterministic behaviour action used by ``act``."""
    return decode(params, s, np.zeros((s.shape[0], latent_dim(params)), F32), low, high)


def behaviour(params: dict, s, low, high, rng: np.random.Generator | None = None):
    """The behaviour action b of acting: the decoder's most typical action (z = 0), or b ~ VAE(s) given ``rng``."""
    return mode(params, s, low, high) if rng is None else sample(params, s, rng, low, high)
