"""WCPG (Tang, Zhang & Salakhutdinov 2020, "Worst cases policy gradients"): a Gaussian-return baseline.

The paper's competitor in Section 4.1. Instead of the whole return distribution Z, the critic learns its first
two moments by their Bellman equations (Tang et al. 2020, eq. 4-5; Sobel 1982):

    Q(s, a) = E[r + γ Q(s', a')],     M(s, a) = E[r² + 2γ r Q(s', a') + γ² M(s', a')]      (a' = π'(s'))

with M the second moment, σ²(s, a) = M − Q² (``variance="moments"``). The difference of two
separately learned numbers of the size of Q² can be far off σ², or negative (then σ² is floored): on the car it
sits at the floor almost everywhere. ``variance="critic"``, the default, learns σ² itself, by the variance's own Bellman
equation (Sobel 1982; Tamar, Di Castro & Mannor 2016), with a non-negative output V = softplus(·):

    V(s, a) = E[δ² + γ² V(s', a')],     δ = r + γ Q'(s', a') − Q'(s, a)                    (variance critic)

Assuming the return is Gaussian N(Q, σ²), its CVaR is closed-form,

    CVaR_α = Q − σ · φ(Φ⁻¹(α)) / α                                                       (Gaussian CVaR)

and the actor maximises it. On the car this is the assumption that fails: the return of full throttle is
−230 + 370 − 25·Bin(12, 0.2), a binomial with a long discrete left tail, and the Gaussian with the same mean and
variance puts too little mass there (notebook 01 shows it numerically).

The agent is ``AGENT`` (``tinyoraac.agent``, as O-RAAC's): ``Config``, ``init``, ``update``, ``act``, and
``quantiles`` (the Gaussian's); ``training.loop.train(AGENT, config, dataset)`` trains it offline. Tang et al. also feed α to the networks to
learn all levels at once; we fix α. With ``use_vae=True`` this is **O-WCPG**: the same VAE and perturbation actor
as O-RAAC (``tinyoraac.vae``, ``tinyoraac.actor``), only the critic and the actor's objective change.
Network: Q and M (or V) are two MLPs on [s, a] with two hidden ReLU layers of ``critic_width`` units.
"""
from __future__ import annotations

from dataclasses import dataclass

import autograd.numpy as anp
import numpy as np

from ..actor import act as actor_act, init_actor, policy
from ..agent import Agent, PerturbationConfig, TrainState, actor_turn, new_state, observe, step
from ..lib.fields import setting
from ..lib.normal import normal_pdf, normal_ppf
from ..nn import F32, init_mlp, mean, mlp, polyak, softplus
from ..utils import TinyOraacError, as_generator
from ..vae import init_vae, latent_dim, sample, vae_loss

VAR_FLOOR = 1e-6  # σ² is clipped below at this value (scaled reward units) before the square root


@dataclass
class Config(PerturbationConfig):
    """WCPG's hyperparameters (``tinyoraac.agent`` has the shared ones): the Gaussian critic and its CVaR level.
    Presets as O-RAAC's (``oraac.Config``): ``"cpu"`` Table 1's, ``"paper"``, ``"car"``."""
    alpha: float = setting(0.1, "α of the Gaussian CVaR the actor maximises", within=(0, 1), open_low=True)
    variance: str = setting("critic", "how the critic learns σ²: \"critic\", a variance critic V ≥ 0 with its own "
                                      "Bellman target (the WCPG paper's); \"moments\", as M − Q² (M = E[G²])",
                            choices=("critic", "moments"))
    critic_width: int = setting(64, "hidden width of the two moment critics Q and M", at_least=1)

    PRESETS = {  # by name, merged onto AgentConfig.PRESETS of the same name (γ, μ, steps)
        "cpu": {},
        "paper": dict(critic_width=256, actor_hidden=(400, 300, 300), vae_hidden=(750, 750)),
        # the car, as RAAC's (oraac.Config.PRESETS["car"]): scaled rewards, B = 64, fast targets, raw states
        "car": dict(gamma=0.99, mu=0.05, reward_scale=0.01, batch_size=64, lr_actor=1e-4, lr_critic=1e-3,
                    normalize_states=False),
    }
    ALGOS = {"o-wcpg": {}, "wcpg": dict(use_vae=False, lam=1.0)}

    def trains_alone(self) -> None:
        """WCPG's update serves a stack of agents (``agent.AgentConfig.trains_alone``)."""
        return None


def cvar_factor(alpha: float) -> float:
    """φ(Φ⁻¹(α))/α: CVaR_α of N(μ, σ²) is μ − σ·cvar_factor(α) (1.755 for α = 0.1)."""
    return float(normal_pdf(normal_ppf(np.array([alpha])))[0] / alpha)


def init_moments(rng: np.random.Generator, S: int, A: int, width: int = 64, variance: str = "critic") -> dict:
    """The two critics, each an MLP [S+A, width, width, 1]: Q (first moment) and M (second moment), or Q and the
    variance critic V (``variance="critic"``, key ``"v"``, its output through ``nn.softplus``: V ≥ 0)."""
    return {"q": init_mlp(rng, [S + A, width, width, 1]),
            "v" if variance == "critic" else "m": init_mlp(rng, [S + A, width, width, 1])}


def moments(params: dict, s, a):
    """Q(s, a) and M(s, a), or Q(s, a) and V(s, a) for a variance critic: s (B, S), a (B, A) -> two (B,) arrays."""
    sa = anp.concatenate([s, a], axis=-1)                              # (B, S+A)
    q = anp.squeeze(mlp(params["q"], sa), -1)
    if "v" in params:
        return q, softplus(anp.squeeze(mlp(params["v"], sa), -1))
    return q, anp.squeeze(mlp(params["m"], sa), -1)


def variance_of(params: dict, q, second):
    """σ² from the critic's two outputs: M − Q² (moments) or V itself (a variance critic)."""
    return second if "v" in params else second - q * q


def normal_cvar(q, var, alpha: float):
    """Q − σ·φ(Φ⁻¹(α))/α with σ = √max(σ², floor): (B,) -> (B,). Differentiable (float32-safe)."""
    var = var * (var > VAR_FLOOR) + F32(VAR_FLOOR) * (var <= VAR_FLOOR)  # clip below, float32-safe masks
    return q - anp.sqrt(var) * F32(cvar_factor(alpha))


def gaussian_cvar(q, m, alpha: float):
    """The Gaussian CVaR_α of the moments Q, M: ``normal_cvar`` of σ² = M − Q²."""
    return normal_cvar(q, m - q * q, alpha)


def bellman_targets(r, d, q2, m2, gamma: float, g=None):
    """y_Q = r + γ(1−d)Q',  y_M = r² + (1−d)(2γ r Q' + γ² M'): all (B,). Computed outside the loss (stop-gradient).

    ``g`` (B,) replaces γ(1−d) by each sample's own bootstrap discount (n-step returns: γ^m (1−d), r the m
    rewards' discounted sum); as (1−d)² = 1−d, g = γ(1−d) gives the same targets."""
    if g is None:
        live = 1.0 - d
        return r + gamma * live * q2, r * r + live * (2.0 * gamma * r * q2 + gamma * gamma * m2)
    return r + g * q2, r * r + 2.0 * g * r * q2 + g * g * m2


def variance_targets(r, d, q_sa, q2, v2, gamma: float, g=None):
    """y_V = δ² + γ²(1−d) V' with δ = r + γ(1−d)Q' − Q(s, a) (the variance critic's target): all (B,), computed
    outside the loss from the target networks. ``g`` (B,): each sample's bootstrap discount, as in
    ``bellman_targets``."""
    g = gamma * (1.0 - d) if g is None else g
    delta = r + g * q2 - q_sa
    return delta * delta + g * g * v2


def critic_loss(params: dict, s, a, y_q, y_m):
    """Mean squared Bellman errors of Q and M, or of Q and V (their sum): scalar."""
    q, m = moments(params, s, a)
    return mean((q - y_q) ** 2) + mean((m - y_m) ** 2)


def actor_loss(actor_params, critic_params, s, b, alpha, lam, low, high):
    """−E_s[Gaussian CVaR_α(s, π_θ(s))]."""
    a = policy(actor_params, s, b, lam, low, high)                     # (B, A)
    q, second = moments(critic_params, s, a)
    return -mean(normal_cvar(q, variance_of(critic_params, q, second), alpha))


# ---------------------------------------------------------------------------------------------------------------
# The agent: init, update, act
# ---------------------------------------------------------------------------------------------------------------
def init(config: Config, S: int, A: int, low, high, rng, s_mean=None, s_std=None) -> TrainState:
    """Fresh networks: params {"critic": {q, m}, "actor", "vae"} (the VAE empty for WCPG)."""
    if not isinstance(config, Config):
        raise TinyOraacError(f"wcpg.init needs a wcpg.Config, got {type(config).__name__}")
    rng = as_generator(rng)
    params = {"critic": init_moments(rng, S, A, config.critic_width, config.variance),
              "actor": init_actor(rng, S, A, config.actor_hidden, perturbation=config.use_vae),
              "vae": init_vae(rng, S, A, config.vae_hidden, config.vae_latent) if config.use_vae else {}}
    lrs = {"critic": config.lr_critic, "actor": config.lr_actor, "vae": config.lr_vae}
    return new_state(config, params, lrs, S, A, low, high, s_mean, s_std)


def update(state: TrainState, batch: dict, rng: np.random.Generator) -> tuple[TrainState, dict]:
    """One iteration on ``batch`` = {s (B,S), a (B,A), r (B,), s2 (B,S), d (B,)} (normalised states), in place."""
    cfg, p = state.config, state.params
    s, a, s2, d = batch["s"], batch["a"], batch["s2"], batch["d"]
    r = F32(cfg.reward_scale) * batch["r"]                             # (B,) scaled reward units
    metrics = {}
    if cfg.use_vae:  # 1. the imitation learner (O-WCPG)
        eps = rng.standard_normal((cfg.batch_size, latent_dim(p["vae"]))).astype(F32)      # (B, L)
        metrics["vae_loss"] = step(state, "vae", vae_loss, s, a, eps, state.low, state.high)
    # 2. the two moment critics, targets from the target networks
    b2 = sample(p["vae"], s2, rng, state.low, state.high) if cfg.use_vae else None
    a2 = policy(state.targets["actor"], s2, b2, cfg.lam, state.low, state.high)             # (B, A)
    q2, m2 = moments(state.targets["critic"], s2, a2)                                      # (B,), (B,)
    y_q, y_m = bellman_targets(r, d, q2, m2, cfg.gamma, batch.get("g"))
    if cfg.variance == "critic":                       # m2 is V': the variance's own target replaces M's
        q_sa, _ = moments(state.targets["critic"], s, a)                                   # (B,)
        y_m = variance_targets(r, d, q_sa, q2, m2, cfg.gamma, batch.get("g"))
    metrics["critic_loss"] = step(state, "critic", critic_loss, s, a, y_q, y_m)
    metrics["z_target_mean"] = np.float64(mean(y_q)) / cfg.reward_scale                   # reward units
    # 3. the actor, on the Gaussian CVaR of the updated critic (every actor_every-th update)
    if actor_turn(state):
        b = sample(p["vae"], s, rng, state.low, state.high) if cfg.use_vae else None
        metrics["actor_loss"] = step(state, "actor", actor_loss, p["critic"], s, b, cfg.alpha, cfg.lam,
                                     state.low, state.high)
        polyak(state.targets["actor"], p["actor"], cfg.mu)
    # 4. soft update of the critic's target network (the actor's is in step 3)
    polyak(state.targets["critic"], p["critic"], cfg.mu)
    state.step += 1
    return state, metrics


def act(state: TrainState, s, rng: np.random.Generator | None = None) -> np.ndarray:
    """The policy on raw states s (n, S) or (S,), O-RAAC's actor: b at z = 0 (b ~ VAE(s) given ``rng``) for O-WCPG."""
    s, single = observe(state, s)                                                          # (n, S)
    a = actor_act(state.params["actor"], state.params["vae"], s, state.config.lam, state.low, state.high, rng)
    return a[0] if single else a


def gaussian(state: TrainState, s, a) -> tuple[np.ndarray, np.ndarray]:
    """The learned mean μ(s, a) and std σ(s, a) of the return, on raw states, in reward units: (B,), (B,)."""
    s = (np.asarray(s, F32) - state.s_mean) / state.s_std
    q, second = moments(state.params["critic"], s, np.asarray(a, F32))
    sd = np.sqrt(np.maximum(variance_of(state.params["critic"], q, second), VAR_FLOOR))
    return q / state.config.reward_scale, sd / state.config.reward_scale


def quantiles(state: TrainState, s, a, tau) -> np.ndarray:
    """The Gaussian quantile function μ + σΦ⁻¹(τ): s (B, S), a (B, A), tau (B, N) -> (B, N), reward units."""
    mu, sd = gaussian(state, s, a)
    z = normal_ppf(np.clip(np.asarray(tau, np.float64), 1e-9, 1 - 1e-9))  # (B, N)
    return (mu[:, None] + sd[:, None] * z).astype(F32)                     # (B, 1) + (B, 1)·(B, N)


AGENT = Agent("WCPG", Config, init, update, act, quantiles)
