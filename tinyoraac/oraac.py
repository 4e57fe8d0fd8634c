"""O-RAAC, Algorithm 1 of the paper: the agent's config, its update and its policy.

One update (Algorithm 1, one iteration of the loop) on a batch of B transitions (s, a, r, s', d):
  1. VAE step on L_VAE (eq. 10);
  2. critic step on L_critic (eq. 4), the target r + γ(1 − d) Z_{w'}(s', a'; τ') of the TD error (eq. 2) computed
     outside the differentiated function (the stop-gradient), with a' = π_{θ'}(s', b') and b' ~ VAE(s') for the
     target actor (or, with ``n_action_samples`` = n > 1, BCQ's best of n perturbed samples by the distorted target
     critic, ``choose``): ``next_action``;
  3. actor step on L_actor (eq. 5) ≈ −(1/K) Σ_k Z_w(s, π_θ(s); β(u_k)) (eq. 6), b ~ VAE(s);
  4. soft updates w' ← μw + (1 − μ)w', θ' ← μθ + (1 − μ)θ'.
With ``actor_every`` = k > 1, steps 3 and θ' run on every k-th update only (TD3's delayed policy updates).

The family, by configuration (Section 3.4 and 4):
  * O-RAAC  = the above with a risk distortion, e.g. ``cvar:0.1``;
  * O-D4PG  = O-RAAC with the neutral distortion (BCQ with a distributional critic);
  * RAAC    = no VAE, the actor is a plain deterministic policy, λ = 1 (``use_vae=False``);
  * VAE     = the imitation policy alone (``imitation_only=True``): only step 1 runs.

The agent is ``AGENT`` (``tinyoraac.agent``); ``training.loop.train(AGENT, config, dataset)`` is Algorithm 1
over a fixed dataset.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import distortions
from .actor import act as actor_act, init_actor, policy
from .agent import Agent, PerturbationConfig, TrainState, actor_turn, new_state, observe, step
from .critic import critic, critic_loss, init_critic
from .lib.fields import setting
from .nn import F32, mean, polyak
from .utils import as_generator, uniform
from .vae import PRIOR_CLIP, behaviour, decode, init_vae, latent_dim, sample, vae_loss


@dataclass
class Config(PerturbationConfig):
    """O-RAAC's hyperparameters (``tinyoraac.agent`` has the shared ones: γ, μ, learning rates, B, steps, λ, ...).

    ``Config.preset("cpu", dataset="hopper-medium")`` is Table 1's CPU recipe (docs/critic.md, "Which recipe"):
    12,000 updates at γ = 0.9 and μ = 0.05, the first half critic-first at a critic rate of 3e-3, evaluations from
    the half on, λ = 0.1 (0.05 and an actor rate of 3e-5 on Hopper): ``AgentConfig.PRESETS`` and
    ``PerturbationConfig.PRESETS``, at the sizes below. ``"cpu-6k"`` is the previous recipe (6,000 updates, no
    critic-first phase, λ = 0.25); ``"paper"`` the paper's Appendix; ``"car"`` RAAC's and D4PG's on the car
    (Section 4.1, docs/car.md). ``print(Config.preset("cpu"))`` shows every value."""
    distortion: object = setting("cvar:0.1", "risk distortion D: spec string or callable β(u)")
    imitation_only: bool = setting(False, "True: train the VAE only and act with it (\"VAE\")")
    n_quantiles: int = setting(32, "N, quantile levels τ of the critic loss", at_least=1)
    n_target_quantiles: int = setting(32, "N', target quantile levels τ'", at_least=1)
    n_actor_quantiles: int = setting(8, "K, distorted levels of the actor loss (eq. 6)", at_least=1)
    n_action_samples: int = setting(1, "1: one b ~ VAE(s) (the paper); n > 1: BCQ's best of n (choose)", at_least=1)
    kappa: float = setting(1.0, "κ of the quantile Huber loss (eq. 3)", above=0)
    critic_width: int = setting(64, "d, embedding width of ψ_s, ψ_a, m_sa, ψ_τ", at_least=1)
    critic_f_hidden: int = setting(32, "hidden units of the critic's head f", at_least=1)
    critic_merge: int | None = setting(None, "n, width of m_sa, ψ_τ and their product (paper: 16; None: d)",
                                       at_least=1)

    PRESETS = {  # by name, merged onto AgentConfig.PRESETS of the same name (γ, μ, steps)
        "cpu": {},   # Table 1's CPU recipe (AgentConfig's and PerturbationConfig's) at the sizes above
        "paper": dict(critic_width=256, critic_merge=16, actor_hidden=(400, 300, 300), vae_hidden=(750, 750)),
        "authors-hopper": dict(critic_width=128, critic_merge=16, actor_hidden=(400, 300, 300),
                               vae_hidden=(750, 750), batch_size=128),
        # the car (Section 4.1; experiments/car.py trains with it, docs/car.md "The training recipe" says why):
        # rewards scaled by 0.01, κ = 0.01 in scaled units (one reward unit), 16 quantile levels, B = 64, the
        # paper's actor rate, fast targets, raw states (the experiment scales them itself)
        "car": dict(gamma=0.99, mu=0.05, reward_scale=0.01, kappa=0.01, n_quantiles=16, n_target_quantiles=16,
                    batch_size=64, lr_actor=1e-4, lr_critic=1e-3, normalize_states=False),
    }
    ALGOS = {  # the family of Section 4.2
        "oraac": {}, "o-d4pg": dict(distortion="neutral"),
        "raac": dict(use_vae=False, lam=1.0), "vae": dict(imitation_only=True),
    }

    def __post_init__(self):
        super().__post_init__()
        self.distortion = distortions.get(self.distortion)  # parsed and checked once, here

    def trains_alone(self) -> str | None:
        """O-RAAC's update serves a stack of agents (``agent.AgentConfig.trains_alone``), but for BCQ's best of n."""
        return "BCQ's best of n (n_action_samples > 1) trains alone" if self.n_action_samples > 1 else None


def init(config: Config, S: int, A: int, low, high, rng, s_mean=None, s_std=None) -> TrainState:
    """Fresh networks for state dim S, action dim A and bounds [low, high]."""
    rng = as_generator(rng)
    params = {"critic": init_critic(rng, S, A, config.critic_width, config.critic_f_hidden,
                                    merge=config.critic_merge),
              "actor": init_actor(rng, S, A, config.actor_hidden, perturbation=config.use_vae),
              "vae": init_vae(rng, S, A, config.vae_hidden, config.vae_latent) if config.use_vae else {}}
    lrs = {"critic": config.lr_critic, "actor": config.lr_actor, "vae": config.lr_vae}
    return new_state(config, params, lrs, S, A, low, high, s_mean, s_std)


def _behaviour(state: TrainState, params_vae, s, rng):
    """b ~ VAE(s) for the perturbation actor; None for RAAC."""
    return sample(params_vae, s, rng, state.low, state.high) if state.config.use_vae else None


def choose(state: TrainState, actor, critic_params, s, z_latent):
    """BCQ's rule (Fujimoto et al. 2019), with the distorted critic: of n candidate actions per state,
    a_i = π(s, b_i) with b_i = D(s, z_i) for the latents z_latent (n, L), the one of highest D(Z(s, a_i)) (eq. 6),
    the distortion's expectation taken on K midpoints u_k = (k + ½)/K. s (B, S) -> (B, A). Not in the paper, whose
    actor perturbs one b; ``n_action_samples`` = 1 leaves it out."""
    cfg = state.config
    n, B = len(z_latent), len(s)
    s_n = np.repeat(s, n, axis=0)                                                  # (B·n, S)
    b = decode(state.params["vae"], s_n, np.tile(z_latent, (B, 1)), state.low, state.high)  # (B·n, A)
    a = policy(actor, s_n, b, cfg.lam, state.low, state.high)                     # (B·n, A)
    K = cfg.n_actor_quantiles
    tau = cfg.distortion(((np.arange(K) + 0.5) / K).astype(F32)).astype(F32)       # (K,)
    risk = critic(critic_params, s_n, a, np.broadcast_to(tau, (B * n, K))).mean(-1)  # (B·n,) ≈ D(Z(s, a_i))
    best = np.argmax(risk.reshape(B, n), axis=1)                                   # (B,)
    return a.reshape(B, n, -1)[np.arange(B), best]


def act_latents(state: TrainState) -> np.ndarray:
    """The n latents ``act`` decodes: z = 0 (the decoder's most typical b) and n − 1 fixed draws of the
    clipped prior (seed 0), so that acting is deterministic."""
    n, L = state.config.n_action_samples, latent_dim(state.params["vae"])
    z_latent = np.clip(np.random.default_rng(0).standard_normal((n, L)), -PRIOR_CLIP, PRIOR_CLIP).astype(F32)
    z_latent[0] = 0.0
    return z_latent


def next_action(state: TrainState, s_next, rng: np.random.Generator) -> np.ndarray:
    """a' ~ π_{θ'}(s') of the Bellman target (eq. 2), s_next (B, S) -> (B, A): the target actor on one
    b' ~ VAE(s') (eq. 8, 9; no b' for RAAC), or, with ``n_action_samples`` = n > 1, BCQ's best of n perturbed
    samples by the distorted target critic (``choose``)."""
    cfg, p = state.config, state.params
    if cfg.use_vae and cfg.n_action_samples > 1:
        z_latent = np.clip(rng.standard_normal((cfg.n_action_samples, latent_dim(p["vae"]))), -PRIOR_CLIP,
                           PRIOR_CLIP).astype(F32)                                                # (n, L)
        return choose(state, state.targets["actor"], state.targets["critic"], s_next, z_latent)   # (B, A)
    b_next = _behaviour(state, p.get("vae"), s_next, rng)                                         # (B, A) or None
    return policy(state.targets["actor"], s_next, b_next, cfg.lam, state.low, state.high)         # (B, A)


def actor_loss(actor_params, critic_params, s, b, tau_k, lam, low, high):
    """L_actor(θ) = −E_s[D(Z_w(s, π_θ(s); ·))] ≈ −mean over s and k of Z_w(s, π_θ(s); β(u_k)) (eq. 5, 6)."""
    a = policy(actor_params, s, b, lam, low, high)      # (B, A)
    return -mean(critic(critic_params, s, a, tau_k))    # (B, K) -> scalar


def update(state: TrainState, batch: dict, rng: np.random.Generator) -> tuple[TrainState, dict]:
    """One iteration of Algorithm 1 on ``batch`` = {s (B,S), a (B,A), r (B,), s2 (B,S), d (B,)} (normalised s;
    ``s2`` is s').

    An optional ``g`` (B,) is the discount of each sample's bootstrap (default γ(1 − d)); n-step returns
    (``training.replay.ReplayBuffer``) set it to γ^m (1 − d) and ``r`` to the m rewards' discounted sum.

    Updates ``state`` in place (and returns it) with the metrics of this step.
    """
    cfg, p = state.config, state.params
    s, a, r, s_next, d = batch["s"], batch["a"], batch["r"], batch["s2"], batch["d"]
    B = cfg.batch_size                        # B, transitions per update (Algorithm 1's minibatch)
    metrics = {}

    # 1. VAE step: φ ← φ − η∇L_VAE(φ) (eq. 10), the imitation learner of the behaviour policy
    if cfg.use_vae:
        eps = rng.standard_normal((B, latent_dim(p["vae"]))).astype(F32)                      # (B, L)
        metrics["vae_loss"] = step(state, "vae", vae_loss, s, a, eps, state.low, state.high)
    if cfg.imitation_only:                    # "VAE": step 1 is the whole algorithm
        state.step += 1
        return state, metrics

    # 2. critic step: w ← w − η∇L_critic(w) (eq. 4), towards the Bellman target r + γ(1 − d) Z_{w'}(s', a'; τ')
    #    of the TD error (eq. 2), computed here, outside the differentiated loss (the stop-gradient)
    a_next = next_action(state, s_next, rng)                                                  # (B, A)
    tau_prime = uniform(rng, (B, cfg.n_target_quantiles))                                     # (B, N')
    z_next = critic(state.targets["critic"], s_next, a_next, tau_prime)                       # (B, N')
    g = batch["g"] if "g" in batch else cfg.gamma * (1.0 - d)   # (B,) bootstrap discount (n-step: γ^m (1 − d))
    target = (cfg.reward_scale * r)[..., None] + g[..., None] * z_next                        # (B, 1) + (B, N')
    tau = uniform(rng, (B, cfg.n_quantiles))                                                  # (B, N)
    metrics["critic_loss"] = step(state, "critic", critic_loss, s, a, tau, target, cfg.kappa)

    # 3. actor step: θ ← θ − η∇L_actor(θ) (eq. 5, 6) on the distorted quantiles of the updated critic, b ~ VAE(s)
    #    (every actor_every-th update, after the critic_first ones)
    actor_steps = actor_turn(state)
    if actor_steps:
        b = _behaviour(state, p.get("vae"), s, rng)
        tau_k = distortions.sample_tau(cfg.distortion, rng, (B, cfg.n_actor_quantiles))         # (B, K)
        metrics["actor_loss"] = step(state, "actor", actor_loss, p["critic"], s, b, tau_k, cfg.lam,
                                     state.low, state.high)
    metrics["z_target_mean"] = np.float64(mean(target)) / cfg.reward_scale   # step 2's target, reward units

    # 4. soft updates: w' ← μw + (1 − μ)w', and θ' ← μθ + (1 − μ)θ' when θ stepped
    polyak(state.targets["critic"], p["critic"], cfg.mu)
    if actor_steps:
        polyak(state.targets["actor"], p["actor"], cfg.mu)
    state.step += 1
    return state, metrics


def act(state: TrainState, s, rng: np.random.Generator | None = None) -> np.ndarray:
    """The policy on raw states s (B, S) or (S,). Deterministic (b at z = 0) unless ``rng`` is given; the VAE's b
    itself for the imitation variant ("VAE"); with ``n_action_samples`` > 1 and no ``rng``, ``choose`` of the
    latents ``act_latents``."""
    s, single = observe(state, s)                                                              # (n, S)
    cfg, p, lo, hi = state.config, state.params, state.low, state.high
    if cfg.imitation_only:
        a = behaviour(p["vae"], s, lo, hi, rng)
    elif cfg.use_vae and cfg.n_action_samples > 1 and rng is None:
        a = choose(state, p["actor"], p["critic"], s, act_latents(state))
    else:
        a = actor_act(p["actor"], p["vae"], s, cfg.lam, lo, hi, rng)
    return a[0] if single else a


def quantiles(state: TrainState, s, a, tau) -> np.ndarray:
    """The learned Z(s, a; τ) on raw states: s (B, S), a (B, A), tau (B, N) -> (B, N), in reward units."""
    s = (np.asarray(s, F32) - state.s_mean) / state.s_std
    return critic(state.params["critic"], s, np.asarray(a, F32), np.asarray(tau, F32)) / state.config.reward_scale


AGENT = Agent("O-RAAC", Config, init, update, act, quantiles)
