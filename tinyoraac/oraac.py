"""O-RAAC, Algorithm 1 of the paper: the update, the policy, and an offline training loop.

One update (Algorithm 1, one iteration of the loop) on a batch of B transitions (s, a, r, s', d):
  1. VAE step on L_VAE (eq. 8);
  2. critic step on L_critic (eq. 3), the target r + γ(1 − d) Z_{w'}(s', π_{θ'}(s'); τ') computed outside the
     differentiated function (the stop-gradient), with b' ~ VAE(s') for the target actor;
  3. actor step on L_actor (eq. 3.2) = −(1/K) Σ_k Z_w(s, π_θ(s); β(u_k)) (eq. 4), b ~ VAE(s);
  4. soft updates w' ← μw + (1 − μ)w', θ' ← μθ + (1 − μ)θ'.
With ``actor_every`` = k > 1, steps 3 and θ' run on every k-th update only (TD3's delayed policy updates).

The family, by configuration (Section 3.4 and 5):
  * O-RAAC  = the above with a risk distortion, e.g. ``cvar:0.1``;
  * O-D4PG  = O-RAAC with the neutral distortion (BCQ with a distributional critic);
  * RAAC    = no VAE, the actor is a plain deterministic policy, λ = 1 (``use_vae=False``);
  * VAE     = the imitation policy alone (``imitation_only=True``): only step 1 runs.
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field

import autograd
import numpy as np

from . import distortions, loop
from .actor import init_actor, policy
from .critic import critic, critic_loss, init_critic
from .nn import F32, Adam, agent_mean, polyak, tree_copy
from .utils import TinyOraacError, as_generator, uniform
from .vae import PRIOR_CLIP, decode, init_vae, latent_dim, mode, sample, vae_loss


@dataclass
class Config:
    """O-RAAC hyperparameters. Defaults are CPU-sized; ``Config.preset("paper")`` gives the paper's."""
    seed: int = 0                                  # seed of the one random generator of a run
    distortion: object = "cvar:0.1"                # risk distortion D: spec string or callable β(u)
    use_vae: bool = True                           # False: RAAC (no imitation learner, λ = 1)
    imitation_only: bool = False                   # True: train the VAE only and act with it ("VAE")
    lam: float = 0.25                              # λ, the perturbation scale of π = b + λξ (eq. 6)
    gamma: float = 0.99                            # discount factor γ
    mu: float = 0.005                              # soft-update rate μ of the target networks
    lr_actor: float = 1e-4                         # Adam learning rate of the actor ξ_θ
    lr_critic: float = 1e-3                        # Adam learning rate of the critic Z_w
    lr_vae: float = 1e-3                           # Adam learning rate of the VAE
    batch_size: int = 256                          # B, transitions per update
    n_quantiles: int = 32                          # N, quantile levels τ of the critic loss
    n_target_quantiles: int = 32                   # N', target quantile levels τ'
    n_actor_quantiles: int = 8                     # K, distorted levels of the actor loss (eq. 4)
    actor_every: int = 1                           # the actor (and its target) steps on every this-many-th update
    n_action_samples: int = 1                      # 1: one b ~ VAE(s) (the paper); n > 1: BCQ's best of n (``choose``)
    kappa: float = 1.0                             # κ of the quantile Huber loss (eq. 2)
    critic_width: int = 64                         # d, embedding width of ψ_s, ψ_a, m_sa, ψ_τ
    critic_f_hidden: int = 32                      # hidden units of the critic's head f
    critic_merge: int | None = None                # n, width of m_sa, ψ_τ and their product (paper: 16; None: d)
    actor_hidden: tuple = (64, 64)                 # hidden layers of ξ_θ (paper: 400, 300, 300)
    vae_hidden: tuple = (256, 256)                 # hidden layers of encoder and decoder (paper: 750, 750)
    vae_latent: int | None = None                  # latent dimension (None: 2·|A|, as in BCQ)
    steps: int = 20_000                            # gradient steps of ``train``
    eval_every: int = 2_500                        # evaluate every this many steps (0: never)
    log_every: int = 250                           # record training metrics every this many steps
    normalize_states: bool = True                  # standardise states with the dataset's mean and std
    reward_scale: float = 1.0                      # rewards are multiplied by this inside the critic

    PRESETS = {  # overrides by name; "paper" is the paper's Appendix "Hyperparameters"
        "cpu": {},
        "paper": dict(critic_width=256, critic_merge=16, actor_hidden=(400, 300, 300), vae_hidden=(750, 750),
                      batch_size=256, gamma=0.99, mu=0.005, steps=200_000),
        "authors-hopper": dict(critic_width=128, critic_merge=16, actor_hidden=(400, 300, 300),
                               vae_hidden=(750, 750), batch_size=128),
    }
    ALGOS = {  # the family of Section 5.2
        "oraac": {}, "o-d4pg": dict(distortion="neutral"),
        "raac": dict(use_vae=False, lam=1.0), "vae": dict(imitation_only=True),
    }

    @classmethod
    def preset(cls, name: str = "cpu", algo: str = "oraac", **overrides) -> "Config":
        """A config from a size preset, an algorithm of the family and explicit overrides."""
        if name not in cls.PRESETS:
            raise TinyOraacError(f"unknown preset {name!r}; choose one of {sorted(cls.PRESETS)}")
        if algo not in cls.ALGOS:
            raise TinyOraacError(f"unknown algorithm {algo!r}; choose one of {sorted(cls.ALGOS)}")
        return cls(**{**cls.PRESETS[name], **cls.ALGOS[algo], **overrides})

    def __post_init__(self):
        for name in ("lr_actor", "lr_critic", "lr_vae", "kappa"):
            if not getattr(self, name) > 0:
                raise TinyOraacError(f"{name} must be positive, got {getattr(self, name)}")
        if self.lam < 0:
            raise TinyOraacError(f"lam (λ) must be ≥ 0, got {self.lam}")
        if not 0 <= self.gamma <= 1 or not 0 < self.mu <= 1:
            raise TinyOraacError(f"need 0 ≤ gamma ≤ 1 and 0 < mu ≤ 1, got gamma={self.gamma}, mu={self.mu}")
        for name in ("batch_size", "n_quantiles", "n_target_quantiles", "n_actor_quantiles", "critic_width",
                     "actor_every", "n_action_samples"):
            if int(getattr(self, name)) < 1:
                raise TinyOraacError(f"{name} must be at least 1, got {getattr(self, name)}")
        self.distortion = distortions.get(self.distortion)  # checked once, here

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["distortion"] = self.distortion.spec
        return d


@dataclass
class TrainState:
    """Everything an update changes: parameters, targets, optimiser moments, the step count."""
    config: Config
    params: dict                 # {"critic", "actor", "vae"}: pytrees
    targets: dict                # {"critic", "actor"}: Polyak copies
    opts: dict                   # {"critic", "actor", "vae"}: one Adam each
    low: np.ndarray              # (A,) action bounds
    high: np.ndarray
    s_mean: np.ndarray           # (S,) state normaliser (identity when normalize_states is False)
    s_std: np.ndarray
    step: int = 0
    extras: dict = field(default_factory=dict)


def init(config: Config, S: int, A: int, low, high, rng, s_mean=None, s_std=None) -> TrainState:
    """Fresh networks for state dim S, action dim A and bounds [low, high]."""
    rng = as_generator(rng)
    low, high = np.broadcast_to(np.asarray(low, F32), (A,)).copy(), np.broadcast_to(np.asarray(high, F32), (A,)).copy()
    params = {"critic": init_critic(rng, S, A, config.critic_width, config.critic_f_hidden,
                                    merge=config.critic_merge),
              "actor": init_actor(rng, S, A, config.actor_hidden, perturbation=config.use_vae),
              "vae": init_vae(rng, S, A, config.vae_hidden, config.vae_latent) if config.use_vae else {}}
    lrs = {"critic": config.lr_critic, "actor": config.lr_actor, "vae": config.lr_vae}
    opts = {k: Adam(params[k], lrs[k]) for k in params if params[k]}
    return TrainState(config, params, {k: tree_copy(params[k]) for k in ("critic", "actor")}, opts, low, high,
                      np.zeros(S, F32) if s_mean is None else np.asarray(s_mean, F32),
                      np.ones(S, F32) if s_std is None else np.asarray(s_std, F32))


def _behaviour(state: TrainState, params_vae, s, rng):
    """b ~ VAE(s) for the perturbation actor; None for RAAC."""
    return sample(params_vae, s, rng, state.low, state.high) if state.config.use_vae else None


def choose(state: TrainState, actor, critic_params, s, z):
    """BCQ's rule (Fujimoto et al. 2019), with the distorted critic: of n candidate actions per state,
    a_i = π(s, b_i) with b_i = D(s, z_i) for the latents z (n, L), the one of highest D(Z(s, a_i)) (eq. 5), the
    distortion's expectation taken on K midpoints u_k = (k + ½)/K. s (B, S) -> (B, A). Not in the paper, whose
    actor perturbs one b; ``n_action_samples`` = 1 leaves it out."""
    cfg = state.config
    n, B = len(z), len(s)
    s_n = np.repeat(s, n, axis=0)                                                  # (B·n, S)
    b = decode(state.params["vae"], s_n, np.tile(z, (B, 1)), state.low, state.high)  # (B·n, A)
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
    z = np.clip(np.random.default_rng(0).standard_normal((n, L)), -PRIOR_CLIP, PRIOR_CLIP).astype(F32)
    z[0] = 0.0
    return z


def _value(x):
    """A metric: a float for one agent, a (P,) array for a population."""
    return float(x) if np.ndim(x) == 0 else np.asarray(x, np.float64)


def _step(state: TrainState, name: str, loss_fn, *args):
    """One Adam step of network ``name`` on ``loss_fn(params, *args)``; raises on a non-finite loss or gradient.

    Returns the loss: a float, or for a population (``tinyoraac.population``) each agent's, (P,). The gradient
    is that of their sum, which is each agent's own gradient in its slice (``make_vjp``, then the pull-back of
    ones: what ``value_and_grad`` does for one agent)."""
    vjp, loss = autograd.make_vjp(loss_fn)(state.params[name], *args)
    if not np.all(np.isfinite(loss)):
        raise FloatingPointError(f"the {name} loss is {loss} at step {state.step + 1}")
    grads = vjp(np.ones_like(loss))
    try:
        state.opts[name].step(state.params[name], grads)   # checks the gradient first
    except FloatingPointError:
        raise FloatingPointError(f"the {name} gradient has NaN or inf values at step {state.step + 1}") from None
    return _value(loss)


def actor_loss(actor_params, critic_params, s, b, tau_k, lam, low, high):
    """L_actor(θ) = −E_s[D(Z_w(s, π_θ(s); ·))] ≈ −mean over s and k of Z_w(s, π_θ(s); β(u_k)) (eq. 3.2, 4)."""
    a = policy(actor_params, s, b, lam, low, high)      # (B, A)
    return -agent_mean(critic(critic_params, s, a, tau_k), 2)    # (B, K) -> scalar


def actor_turn(state: TrainState) -> bool:
    """Does this update step the actor? Every ``actor_every``-th one (TD3's delayed policy updates; 1: all)."""
    return (state.step + 1) % state.config.actor_every == 0


def update(state: TrainState, batch: dict, rng: np.random.Generator) -> tuple[TrainState, dict]:
    """One iteration of Algorithm 1 on ``batch`` = {s (B,S), a (B,A), r (B,), s2 (B,S), d (B,)} (normalised s).

    An optional ``g`` (B,) is the discount of each sample's bootstrap (default γ(1 − d)); n-step returns
    (``online.ReplayBuffer``) set it to γ^m (1 − d) and ``r`` to the m rewards' discounted sum.

    Updates ``state`` in place (and returns it) with the metrics of this step. For a population
    (``tinyoraac.population``) every array has a first axis P, ``rng`` is a list of P generators and the
    metrics are (P,) arrays.
    """
    cfg, p = state.config, state.params
    s, a, r, s2, d = batch["s"], batch["a"], batch["r"], batch["s2"], batch["d"]
    B = s.shape[-2]
    metrics = {}
    if cfg.use_vae:  # 1. the imitation learner
        eps = rng.standard_normal((B, p["vae"]["enc"][-1]["W"].shape[1] // 2)).astype(F32)
        metrics["vae_loss"] = _step(state, "vae", vae_loss, s, a, eps, state.low, state.high)
    if not cfg.imitation_only:
        # 2. the critic, with the Bellman target computed here, outside the differentiated loss
        if cfg.use_vae and cfg.n_action_samples > 1:   # BCQ: the best of n perturbed VAE samples
            z2 = np.clip(rng.standard_normal((cfg.n_action_samples, latent_dim(p["vae"]))), -PRIOR_CLIP,
                         PRIOR_CLIP).astype(F32)                                                # (n, L)
            a2 = choose(state, state.targets["actor"], state.targets["critic"], s2, z2)        # (B, A)
        else:
            b2 = _behaviour(state, p.get("vae"), s2, rng)
            a2 = policy(state.targets["actor"], s2, b2, cfg.lam, state.low, state.high)         # (B, A)
        tau2 = uniform(rng, (B, cfg.n_target_quantiles))                                       # (B, N')
        z2 = critic(state.targets["critic"], s2, a2, tau2)                                     # (B, N')
        g = batch["g"] if "g" in batch else cfg.gamma * (1.0 - d)   # (B,) bootstrap discount (n-step: γ^m (1 − d))
        target = (cfg.reward_scale * r)[..., None] + g[..., None] * z2                        # (B, 1) + (B, N')
        tau = uniform(rng, (B, cfg.n_quantiles))                                               # (B, N)
        metrics["critic_loss"] = _step(state, "critic", critic_loss, s, a, tau, target, cfg.kappa)
        # 3. the actor, on the distorted quantiles of the updated critic (every actor_every-th update)
        if actor_turn(state):
            b = _behaviour(state, p.get("vae"), s, rng)
            tau_k = distortions.sample_tau(cfg.distortion, rng, (B, cfg.n_actor_quantiles))  # (B, K)
            metrics["actor_loss"] = _step(state, "actor", actor_loss, p["critic"], s, b, tau_k, cfg.lam,
                                          state.low, state.high)
            polyak(state.targets["actor"], p["actor"], cfg.mu)
        metrics["z_target_mean"] = _value(np.mean(target, axis=(-2, -1))) / cfg.reward_scale
        # 4. soft update of the critic's target network (the actor's is in step 3)
        polyak(state.targets["critic"], p["critic"], cfg.mu)
    state.step += 1
    return state, metrics


def act(state: TrainState, s, rng: np.random.Generator | None = None) -> np.ndarray:
    """The policy on raw states s (B, S) or (S,). Deterministic (b at z = 0) unless ``rng`` is given."""
    s = np.asarray(s, F32)
    single = s.ndim == 1
    s = ((s[None] if single else s) - state.s_mean) / state.s_std
    cfg, p = state.config, state.params
    b = None
    if cfg.use_vae and cfg.n_action_samples > 1 and not cfg.imitation_only and rng is None:
        a = choose(state, p["actor"], p["critic"], s, act_latents(state))
        return a[0] if single else a
    if cfg.use_vae:
        b = mode(p["vae"], s, state.low, state.high) if rng is None else sample(p["vae"], s, rng, state.low,
                                                                                  state.high)
        if cfg.imitation_only:
            return b[0] if single else b
    a = policy(p["actor"], s, b, cfg.lam, state.low, state.high)
    return a[0] if single else a


def quantiles(state: TrainState, s, a, tau) -> np.ndarray:
    """The learned Z(s, a; τ) on raw states: s (B, S), a (B, A), tau (B, N) -> (B, N), in reward units."""
    s = (np.asarray(s, F32) - state.s_mean) / state.s_std
    return critic(state.params["critic"], s, np.asarray(a, F32), np.asarray(tau, F32)) / state.config.reward_scale


# ---------------------------------------------------------------------------------------------------------------
# Offline training (Algorithm 1's loop over a fixed data set): the shared loop of loop.py with this agent
# ---------------------------------------------------------------------------------------------------------------
def train(config: Config, dataset: dict, low=-1.0, high=1.0, evaluate=None, progress: bool = True,
          checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False) -> dict:
    """Train on ``dataset`` (D4RL keys) for ``config.steps`` updates; returns the history.

    ``evaluate(act_fn) -> {metric: value}`` (optional) is called every ``config.eval_every`` steps with a
    deterministic policy on raw states; the checkpoint with the best ``cvar_0.1`` is kept (Appendix "MuJoCo").
    With ``checkpoint_dir``, the whole run is saved there every ``checkpoint_every`` steps, at the end and on
    Ctrl-C; ``resume=True`` continues from it, ending with exactly the parameters of an uninterrupted run.
    History: ``{"config", "log": [{step, losses}], "evals": [{step, metrics}], "state", "best"}``.
    """
    return loop.train(sys.modules[__name__], config, dataset, low, high, evaluate, progress, checkpoint_dir,
                      checkpoint_every, resume, name="O-RAAC")
