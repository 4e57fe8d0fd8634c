"""BEAR (Kumar, Fu, Soh, Tucker & Levine, NeurIPS 2019, "Stabilizing Off-Policy Q-Learning via Bootstrapping
Error Reduction"): the risk-neutral offline baseline of Table 1 (O-RAAC paper Section 4.2, "Benchmarks").

    python -m tinyoraac.offline --dataset hopper-medium --algo bear --seed 0

BEAR-QL, one iteration of their Algorithm 1 (Section 4) on a batch of B transitions (s, a, r, s', d):
  1. the behaviour model: one step of the conditional VAE (``tinyoraac.vae``, O-RAAC eq. 10; BCQ's, as the authors');
  2. an ensemble of K Q-functions regresses on the soft-clipped double-Q target (Algorithm 1, Q-update):
         y = r + γ(1 − d) max_{i ≤ p} [λ_clip min_j Q'_j(s', a'_i) + (1 − λ_clip) max_j Q'_j(s', a'_i)],
     a'_i ~ π'(s') (the target actor), p = 10;
  3. the actor, a tanh-squashed Gaussian, maximises the conservative value under the support constraint
     (Section 4, the constrained policy improvement, solved by dual gradient descent):
         max_π E_s E_{a~π(s)}[min_j Q_j(s, a)]  s.t.  E_s[MMD(π_β(s), π(s))] ≤ ε,
     i.e. it minimises  −E_s[(1/n) Σ_i min_j Q_j(s, a_i)] + α · E_s[MMD]  with α = exp(log α);
  4. the dual step on the Lagrange multiplier: gradient ascent of α·(E_s[MMD] − ε) in log α (α grows while the
     constraint is violated, shrinks while it holds), log α clamped to [−5, 10];
  5. soft updates of the target critics and target actor.
The MMD (Gretton et al. 2012; BEAR Section 4) is estimated per state between n actor samples and n VAE samples,
both *before* the tanh (as the authors do, so that saturation does not kill its gradient), with the biased
(V-statistic) estimator and, like the authors, its square root: √(MMD² + 10⁻⁶).
Sources of the settings (the paper, or the authors' code github.com/aviralkumar2907/BEAR): at each field below and
in docs/baselines.md. Differences: the actor's log σ is clamped (ours); ``act`` uses the mean action by default
(``eval_samples``); batch 256, CPU-sized networks; the dual rate is 1e-2, not 1e-3: with 1e-3 log α moves ~0.001
a step and cannot reach its working range (α ≈ 100-200 on hopper-medium, MMD ≈ ε) in a CPU budget, so the actor
leaves the support and Q diverges (hopper-medium, 800 steps: Q targets ≈ 1,200 with 1e-3, ≈ 30 with 1e-2).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import autograd.numpy as anp
import numpy as np

from ..agent import Agent, AgentConfig, TrainState, new_state, observe, step
from ..lib.fields import setting
from ..nn import F32, init_mlp, mean, mlp, polyak, tanh
from ..utils import TinyOraacError, as_generator
from ..vae import PRIOR_CLIP, init_vae, latent_dim, vae_loss

MMD_JITTER = 1e-6  # added to MMD² under the square root (authors' code)
SIGMA = {"laplacian": 10.0, "gaussian": 20.0}  # authors' readme: the two settings "that generally work well"


@dataclass
class Config(AgentConfig):
    """BEAR's hyperparameters (``tinyoraac.agent`` has the shared ones). ``Config.preset("paper")``: the authors'
    sizes. The shared ones against the authors': μ 0.005 as theirs, all three Adam rates 1e-3 (PyTorch's default),
    B 256 (theirs 100; 256 as the other rows of the table), actor and critics 64-64 (theirs 400-300), VAE 256-256
    (theirs, as BCQ's, 750-750), latent 2·|A| (as BCQ and the authors)."""
    lr_actor: float = setting(1e-3, "Adam rate of the Gaussian actor (authors: PyTorch's default)", above=0)
    n_critics: int = setting(2, "K, Q-functions of the ensemble (authors' public code: 2)", at_least=1)
    lam_clip: float = setting(0.75, "λ_clip of the soft-clipped target (Alg. 1; 0.75 in the authors' code)",
                              within=(0, 1))
    n_target_actions: int = setting(10, "p, actions a'_i ~ π'(s') in the target, max over them (authors: 10)",
                                    at_least=1)
    n_mmd: int = setting(5, "n, actor and VAE samples per state in the MMD (authors' readme: 5)", at_least=1)
    kernel: str = setting("laplacian", "MMD kernel: \"laplacian\" exp(−‖x−y‖₁/2σ) or \"gaussian\" exp(−‖x−y‖²/2σ)",
                          choices=tuple(sorted(SIGMA)))
    mmd_sigma: float | None = setting(None, "σ of the kernel (None: 10 laplacian, 20 gaussian, authors' readme)",
                                      above=0)
    epsilon: float = setting(0.05, "ε, threshold of the MMD constraint (authors' code: 0.05)", above=0)
    log_alpha_init: float = setting(0.0, "initial log α (authors: one N(0, 1) draw)")
    log_alpha_min: float = setting(-5.0, "log α is clamped to [min, max] after each dual step (authors' code)")
    log_alpha_max: float = setting(10.0, "(the authors' lagrange_thresh, 10)")
    lr_alpha: float = setting(1e-2, "Adam rate of the dual step on log α (authors 1e-3 over 1M steps; see doc)",
                              above=0)
    q_reduce: str = setting("min", "ensemble reduction in the actor loss: \"min\" (authors' version 0) or \"mean\"",
                            choices=("min", "mean"))
    warmstart_steps: int = setting(1000, "first steps: the actor minimises α·MMD only (authors: 20,000 of 1M)",
                                   at_least=0)
    eval_samples: int = setting(0, "act: 0 = tanh of the Gaussian mean; n = best of n samples by Q (BEAR's)",
                                at_least=0)
    log_std_min: float = setting(-5.0, "the actor's log σ is clamped to [min, max] (ours, for stability)")
    log_std_max: float = setting(2.0, "the upper clamp of the actor's log σ")
    critic_hidden: tuple = setting((64, 64), "hidden layers of each Q_j (authors: 400, 300)", at_least=1)

    PRESETS = {  # by name, merged onto AgentConfig.PRESETS of the same name (γ, μ, steps)
        "cpu": {},
        "paper": dict(critic_hidden=(400, 300), actor_hidden=(400, 300), vae_hidden=(750, 750), batch_size=100,
                      warmstart_steps=20_000, lr_alpha=1e-3),
    }

    def trains_alone(self) -> str:
        """Why BEAR cannot be stacked (``agent.AgentConfig.trains_alone``)."""
        return ("BEAR (tinyoraac.baselines.bear) trains alone: its Q-ensemble is a leading axis of its own "
                "(reductions over axis 0) and its update turns batch statistics into Python floats")

    def __post_init__(self):
        super().__post_init__()
        if self.mmd_sigma is None:
            self.mmd_sigma = SIGMA[self.kernel]


# ---------------------------------------------------------------------------------------------------------------
# The pieces: Q-ensemble, Gaussian actor, MMD, the soft-clipped target (all float32-safe where differentiated)
# ---------------------------------------------------------------------------------------------------------------
def q_values(critics: list, s, a):
    """Q_j(s, a) for the K critics: s (M, S), a (M, A) -> (K, M)."""
    sa = anp.concatenate([s, a], axis=-1)                              # (M, S+A)
    return anp.stack([mlp(q, sa)[:, 0] for q in critics])              # (K, M)


def ensemble_min(q):
    """min_j over axis 0 of q (K, ...), with masks multiplied in (np.min's gradient divides by an int64 count)."""
    m = q[0]
    for j in range(1, q.shape[0]):
        m = m + (q[j] - m) * (q[j] < m)                                # (...) keeps float32 forward and backward
    return m


def gaussian_actor(params, s, log_std_min: float, log_std_max: float):
    """The actor's Gaussian before the tanh: s (B, S) -> mean (B, A), log σ (B, A) clamped."""
    out = mlp(params, s)                                               # (B, 2A)
    A = out.shape[-1] // 2
    return out[:, :A], anp.clip(out[:, A:], log_std_min, log_std_max)


def squash(u, low, high):
    """a = centre + half·tanh(u): raw (pre-tanh) actions u (..., A) into [low, high] (as the VAE's decoder)."""
    return (high + low) * F32(0.5) + (high - low) * F32(0.5) * tanh(u)


def kernel_matrix(x, y, kind: str, sigma: float):
    """k(x_i, y_j) per state: x (B, n, A), y (B, m, A) -> (B, n, m); Laplacian or Gaussian as the authors (÷ 2σ)."""
    diff = x[:, :, None, :] - y[:, None, :, :]                          # (B, n, 1, A) − (B, 1, m, A) -> (B, n, m, A)
    dist = anp.sum(anp.abs(diff), axis=-1) if kind == "laplacian" else anp.sum(diff * diff, axis=-1)  # (B, n, m)
    return anp.exp(dist * F32(-0.5 / sigma))


def mmd(x, y, kind: str, sigma: float):
    """√(MMD²_b + 10⁻⁶) per state, MMD²_b the biased estimate (1/n²)Σk(x,x') − (2/nm)Σk(x,y) + (1/m²)Σk(y,y').

    x (B, n, A), y (B, m, A) -> (B,). Biased (V-statistic, diagonal included): it is ≥ 0, as BEAR's code uses.
    """
    n, m = x.shape[1], y.shape[1]
    kxx = anp.sum(kernel_matrix(x, x, kind, sigma), axis=(1, 2)) / (n * n)   # (B,)
    kxy = anp.sum(kernel_matrix(x, y, kind, sigma), axis=(1, 2)) / (n * m)
    kyy = anp.sum(kernel_matrix(y, y, kind, sigma), axis=(1, 2)) / (m * m)
    return anp.sqrt(kxx - 2.0 * kxy + kyy + F32(MMD_JITTER))


def soft_clipped_target(q2, r, d, gamma: float, lam_clip: float):
    """y = r + γ(1−d) max_i [λ min_j + (1−λ) max_j] Q'_j(s', a'_i): q2 (K, B, p), r, d (B,) -> (B,). No gradient."""
    v = lam_clip * q2.min(axis=0) + (1.0 - lam_clip) * q2.max(axis=0)         # (B, p)
    return (r + gamma * (1.0 - d) * v.max(axis=1)).astype(F32)                # (B,)


def critic_loss(critics: list, s, a, y):
    """Σ_j mean_b (Q_j(s, a) − y)²: each member regresses on the same target (Algorithm 1)."""
    return anp.sum(anp.sum((q_values(critics, s, a) - y[None, :]) ** 2, axis=1)) / y.shape[0]  # (K, B) − (1, B)


def actor_loss(actor, critics, s, eps, b_raw, alpha, cfg: Config, low, high, warm: bool):
    """−(1/B) Σ_s [reduce_j (1/n) Σ_i Q_j(s, a_i)] + α·mean_s MMD(b_raw, u), a_i = squash(u_i), u_i = μ + σ ε_i.

    eps (B, n, A) noise, b_raw (B, n, A) pre-tanh VAE samples; ``warm``: the MMD term alone (authors' warm start).
    """
    mu, log_std = gaussian_actor(actor, s, cfg.log_std_min, cfg.log_std_max)
    u = mu[:, None, :] + anp.exp(log_std)[:, None, :] * eps                    # (B, 1, A) + (B, 1, A)·(B, n, A)
    penalty = F32(alpha) * mean(mmd(b_raw, u, cfg.kernel, cfg.mmd_sigma))
    if warm:
        return penalty
    B, n, A = eps.shape
    s_rep = anp.repeat(s, n, axis=0)                                           # (B·n, S), state b repeated n times
    q = anp.reshape(q_values(critics, s_rep, anp.reshape(squash(u, low, high), (B * n, A))), (-1, B, n))
    q = anp.sum(q, axis=2) / n                                                 # (K, B): mean over the n samples
    q = ensemble_min(q) if cfg.q_reduce == "min" else anp.sum(q, axis=0) / q.shape[0]  # (B,)
    return penalty - mean(q)


def dual_loss(log_alpha, mmd_value: float, epsilon: float):
    """−α·(MMD − ε), α = exp(log α): its descent is ascent on the Lagrangian in α (grows iff MMD > ε)."""
    return -anp.sum(anp.exp(log_alpha)) * F32(mmd_value - epsilon)


def vae_raw_samples(vae: dict, s, rng: np.random.Generator, n: int):
    """n pre-tanh decoder outputs per state, z ~ N(0, I) clipped to ±0.5 as ``vae.sample``: s (B, S) -> (B, n, A)."""
    B, L = s.shape[0], latent_dim(vae)
    z = np.clip(rng.standard_normal((B * n, L)), -PRIOR_CLIP, PRIOR_CLIP).astype(F32)   # (B·n, L)
    return mlp(vae["dec"], np.concatenate([np.repeat(s, n, axis=0), z], axis=-1)).reshape(B, n, -1)  # (B, n, A)


# ---------------------------------------------------------------------------------------------------------------
# The agent: init, update, act
# ---------------------------------------------------------------------------------------------------------------
def init(config: Config, S: int, A: int, low, high, rng, s_mean=None, s_std=None) -> TrainState:
    """Fresh networks: params {"critic": [K MLPs], "actor", "vae", "log_alpha" (1,)}."""
    if not isinstance(config, Config):
        raise TinyOraacError(f"bear.init needs a bear.Config, got {type(config).__name__}")
    rng = as_generator(rng)
    params = {"critic": [init_mlp(rng, [S + A, *config.critic_hidden, 1]) for _ in range(config.n_critics)],
              "actor": init_mlp(rng, [S, *config.actor_hidden, 2 * A]),
              "vae": init_vae(rng, S, A, config.vae_hidden, config.vae_latent),
              "log_alpha": np.array([config.log_alpha_init], F32)}
    lrs = {"critic": config.lr_critic, "actor": config.lr_actor, "vae": config.lr_vae, "log_alpha": config.lr_alpha}
    return new_state(config, params, lrs, S, A, low, high, s_mean, s_std)


def update(state: TrainState, batch: dict, rng: np.random.Generator) -> tuple[TrainState, dict]:
    """One iteration of BEAR-QL on ``batch`` = {s (B,S), a (B,A), r (B,), s2 (B,S), d (B,)} (normalised s), in place."""
    cfg, p, lo, hi = state.config, state.params, state.low, state.high
    s, a, s2, d = batch["s"], batch["a"], batch["s2"], batch["d"]
    r = F32(cfg.reward_scale) * batch["r"]                                     # (B,)
    B, A, n, P = s.shape[0], a.shape[1], cfg.n_mmd, cfg.n_target_actions
    eps_vae = rng.standard_normal((B, latent_dim(p["vae"]))).astype(F32)     # 1. the behaviour model
    metrics = {"vae_loss": step(state, "vae", vae_loss, s, a, eps_vae, lo, hi)}
    # 2. the Q-ensemble on the soft-clipped target, p actions of the target actor at s' (outside the loss)
    s2_rep = np.repeat(s2, P, axis=0)                                          # (B·p, S)
    mu2, log_std2 = gaussian_actor(state.targets["actor"], s2_rep, cfg.log_std_min, cfg.log_std_max)
    a2 = squash(mu2 + np.exp(log_std2) * rng.standard_normal(mu2.shape).astype(F32), lo, hi)  # (B·p, A)
    q2 = q_values(state.targets["critic"], s2_rep, a2).reshape(-1, B, P)      # (K, B, p)
    y = soft_clipped_target(q2, r, d, cfg.gamma, cfg.lam_clip)                # (B,)
    metrics["critic_loss"] = step(state, "critic", critic_loss, s, a, y)
    # 3. the actor under the MMD penalty, α held fixed
    eps = np.clip(rng.standard_normal((B, n, A)), -0.5, 0.5).astype(F32)      # authors' clipped noise
    b_raw = vae_raw_samples(p["vae"], s, rng, n)                               # (B, n, A)
    mu, log_std = gaussian_actor(p["actor"], s, cfg.log_std_min, cfg.log_std_max)
    mmd_now = float(np.mean(mmd(b_raw, mu[:, None, :] + np.exp(log_std)[:, None, :] * eps, cfg.kernel,
                                cfg.mmd_sigma)))                               # E_s[MMD] before the actor step
    alpha = float(np.exp(p["log_alpha"][0]))
    warm = state.step < cfg.warmstart_steps
    metrics["actor_loss"] = step(state, "actor", actor_loss, p["critic"], s, eps, b_raw, alpha, cfg, lo, hi, warm)
    # 4. dual gradient ascent on log α, then the clamp
    step(state, "log_alpha", dual_loss, mmd_now, cfg.epsilon)
    np.clip(p["log_alpha"], cfg.log_alpha_min, cfg.log_alpha_max, out=p["log_alpha"])
    metrics.update(mmd=mmd_now, alpha=alpha, z_target_mean=float(np.mean(y)) / cfg.reward_scale)
    # 5. soft updates
    polyak(state.targets["critic"], p["critic"], cfg.mu)
    polyak(state.targets["actor"], p["actor"], cfg.mu)
    state.step += 1
    return state, metrics


def act(state: TrainState, s, rng: np.random.Generator | None = None) -> np.ndarray:
    """The policy on raw states s (n, S) or (S,): tanh of the Gaussian mean (``eval_samples = 0``), or BEAR's own
    rule, the best of ``eval_samples`` sampled actions by min_j Q_j; its noise comes from ``rng`` or, if None, from a
    generator seeded by the observations, so that an evaluation is a function of its episode seeds."""
    s, single = observe(state, s)                                                  # (n, S)
    cfg, p = state.config, state.params
    mu, log_std = gaussian_actor(p["actor"], s, cfg.log_std_min, cfg.log_std_max)  # (n, A)
    if not cfg.eval_samples:
        a = squash(mu, state.low, state.high)
    else:
        k, (N, A) = cfg.eval_samples, mu.shape
        rng = rng if rng is not None else np.random.default_rng(zlib.crc32(s.tobytes()))
        u = mu[:, None, :] + np.exp(log_std)[:, None, :] * rng.standard_normal((N, k, A)).astype(F32)  # (n, k, A)
        cand = squash(u, state.low, state.high)                                                      # (n, k, A)
        q = ensemble_min(q_values(p["critic"], np.repeat(s, k, axis=0), cand.reshape(N * k, A))).reshape(N, k)
        a = cand[np.arange(N), np.argmax(q, axis=1)]                                                 # (n, A)
    return a[0] if single else a


AGENT = Agent("BEAR", Config, init, update, act)
