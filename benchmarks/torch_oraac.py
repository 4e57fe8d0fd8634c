"""The O-RAAC update written in PyTorch, shaped like the authors' code (nuria95/O-RAAC), for the paired timing.

Used by ``benchmarks/paired_torch.py`` only; the package never imports it (nor PyTorch). It needs PyTorch in a
venv of its own (docs/speed.md, "Against PyTorch"):

    python3 -m venv ~/peer-venv && ~/peer-venv/bin/pip install torch==2.13.0 -e .

One training iteration, as ``tinyoraac.oraac.update``: a VAE step (eq. 10), a critic step on the quantile Huber
loss (eq. 2-4) against targets from the target actor and critic, an actor step on −mean_k Z(s, π(s); τ_k) with
τ_k ~ U(0, α) (eq. 5-7, CVaR_α), and Polyak averaging. Two critics:

* ``critic_mode="repeat"``: the authors' ``get_sampled_Z``: (s, a) tiled to B·N rows before the embedding;
* ``critic_mode="bcast"``: the (s, a) embedding once per sample, broadcast over the τ's (what tinyoraac does).

``init_params`` draws the weights in NumPy (W as (in, out)), so both sides of a comparison can start alike.
"""
import copy
import math

import numpy as onp
import torch
import torch.nn as nn
import torch.nn.functional as F


# --- weights, drawn in NumPy --------------------------------------------------------------------------------------

def init_linear(rng, n_in, n_out, dtype, w_std=None, w_unif=None):
    """[W (n_in, n_out), b (n_out,)]: uniform ±1/√n_in (PyTorch's default), or N(0, w_std²), or ±w_unif with b = 0."""
    bound = 1.0 / onp.sqrt(n_in)
    if w_std is not None:
        W = rng.normal(0, w_std, (n_in, n_out))
    elif w_unif is not None:
        W = rng.uniform(-w_unif, w_unif, (n_in, n_out))
    else:
        W = rng.uniform(-bound, bound, (n_in, n_out))
    b = onp.zeros(n_out) if w_unif is not None else rng.uniform(-bound, bound, n_out)
    return [W.astype(dtype), b.astype(dtype)]


def init_params(cfg, seed=0, dtype=onp.float32):
    """The three networks' weights for sizes ``cfg`` (S, A, hs, ha, emb, n_cos, f, actor, vae): a dict of lists."""
    rng = onp.random.default_rng(seed)
    S, A, L = cfg["S"], cfg["A"], 2 * cfg["A"]
    dims = [S + A] + cfg["actor"] + [A]                                 # actor: concat(s, b) -> hidden -> A
    actor = [init_linear(rng, i, o, dtype) for i, o in zip(dims[:-1], dims[1:])]
    h1, h2 = cfg["vae"]
    vae = dict(e1=init_linear(rng, S + A, h1, dtype), e2=init_linear(rng, h1, h2, dtype),
               mean=init_linear(rng, h2, L, dtype), log_std=init_linear(rng, h2, L, dtype),
               d1=init_linear(rng, S + L, h1, dtype), d2=init_linear(rng, h1, h2, dtype),
               d3=init_linear(rng, h2, A, dtype))
    E = cfg["emb"]
    fd = [E] + cfg["f"]
    critic = dict(s=init_linear(rng, S, cfg["hs"], dtype, w_std=0.1),
                  a=init_linear(rng, A, cfg["ha"], dtype, w_std=0.1),
                  sa=init_linear(rng, cfg["hs"] + cfg["ha"], E, dtype, w_std=0.1),
                  tau=init_linear(rng, cfg["n_cos"], E, dtype, w_std=0.1),
                  f=[init_linear(rng, i, o, dtype, w_std=0.1) for i, o in zip(fd[:-1], fd[1:])],
                  head=init_linear(rng, fd[-1], 1, dtype, w_unif=3e-4))
    return dict(actor=actor, vae=vae, critic=critic)


# --- the networks -------------------------------------------------------------------------------------------------

class VAE(nn.Module):
    """BCQ's conditional VAE (eq. 9): encoder (s, a) -> μ, log σ; decoder (s, z) -> b, squashed by tanh."""

    def __init__(self, S, A, h, max_action):
        super().__init__()
        L = 2 * A
        self.e1, self.e2 = nn.Linear(S + A, h[0]), nn.Linear(h[0], h[1])
        self.mean, self.log_std = nn.Linear(h[1], L), nn.Linear(h[1], L)
        self.d1, self.d2, self.d3 = nn.Linear(S + L, h[0]), nn.Linear(h[0], h[1]), nn.Linear(h[1], A)
        self.max_action = max_action

    def forward(self, s, a, eps):
        z = F.relu(self.e2(F.relu(self.e1(torch.cat([s, a], 1)))))
        mean, std = self.mean(z), torch.exp(self.log_std(z).clamp(-4, 15))
        return self.decode(s, mean + std * eps), mean, std

    def decode(self, s, z):
        a = F.relu(self.d2(F.relu(self.d1(torch.cat([s, z], 1)))))
        return self.max_action * torch.tanh(self.d3(a))


class Actor(nn.Module):
    """The perturbation actor π(s) = clip(b + λ·max_action·tanh(MLP(s, b))) (eq. 8)."""

    def __init__(self, S, A, hidden, max_action, lam):
        super().__init__()
        dims = [S + A] + hidden + [A]
        self.layers = nn.ModuleList([nn.Linear(i, o) for i, o in zip(dims[:-1], dims[1:])])
        self.max_action, self.lam = max_action, lam

    def forward(self, s, b):
        x = torch.cat([s, b], 1)
        for layer in self.layers[:-1]:
            x = F.relu(layer(x))
        x = self.lam * self.max_action * torch.tanh(self.layers[-1](x))
        return (x + b).clamp(-self.max_action, self.max_action)


class IQN(nn.Module):
    """Z(s, a; τ) = f(m_sa([ψ_s(s), ψ_a(a)]) ⊙ ψ_τ(τ)), ψ_τ on n_cos cosine features (Appendix "Architectures")."""

    def __init__(self, S, A, hs, ha, emb, n_cos, f, mode):
        super().__init__()
        self.fc_s, self.fc_a = nn.Linear(S, hs), nn.Linear(A, ha)
        self.fc_sa = nn.Linear(hs + ha, emb)
        self.fc_tau = nn.Linear(n_cos, emb)
        fd = [emb] + f
        self.f = nn.ModuleList([nn.Linear(i, o) for i, o in zip(fd[:-1], fd[1:])])
        self.head = nn.Linear(fd[-1], 1)
        self.register_buffer("i_pi", torch.arange(1, n_cos + 1, dtype=torch.float64) * math.pi)
        self.mode, self.S, self.A = mode, S, A

    def out(self, h):
        for layer in self.f:
            h = F.relu(layer(h))
        return self.head(h)

    def forward(self, s, a, tau):                                      # tau (B, n) -> Z (B, n)
        B, n = tau.shape
        phi = torch.cos(tau.unsqueeze(-1) * self.i_pi)                  # (B, n, n_cos)
        t = F.relu(self.fc_tau(phi.reshape(B * n, -1)))                  # (B·n, emb)
        if self.mode == "repeat":                                        # as the authors' get_sampled_Z
            x = s.repeat(1, n).view(-1, self.S)                          # (B·n, S)
            y = a.repeat(1, n).view(-1, self.A)
            m = F.relu(self.fc_sa(torch.cat([F.relu(self.fc_s(x)), F.relu(self.fc_a(y))], -1)))
            return self.out(m * t).view(B, n)
        m = F.relu(self.fc_sa(torch.cat([F.relu(self.fc_s(s)), F.relu(self.fc_a(a))], -1)))  # (B, emb)
        h = (m.unsqueeze(1) * t.view(B, n, -1)).view(B * n, -1)          # (B, 1, emb) * (B, n, emb)
        return self.out(h).view(B, n)


def quantile_huber_loss(target, z, tau):
    """eq. 3-4 as the authors' ``losses``: target (B, N'), z (B, N), tau (B, N); mean over b, i, j."""
    n = z.shape[1]
    theta, t = z.unsqueeze(2), target.unsqueeze(1)                     # (B, N, 1), (B, 1, N')
    quantile = torch.abs(tau.unsqueeze(2) - (t - theta).le(0.).to(z.dtype))
    huber = F.smooth_l1_loss(theta.expand(-1, -1, n), t.expand(-1, n, -1), reduction="none")
    return (quantile * huber).mean()


def soft_update(target, source, tau):
    """Polyak averaging θ' ← (1 − τ)θ' + τθ."""
    with torch.no_grad():
        for tp, p in zip(target.parameters(), source.parameters()):
            tp.mul_(1 - tau).add_(p, alpha=tau)


def load_linear(layer, p):
    """Copy NumPy [W (in, out), b] into an ``nn.Linear``."""
    W, b = p
    with torch.no_grad():
        layer.weight.copy_(torch.from_numpy(onp.ascontiguousarray(W.T)))
        layer.bias.copy_(torch.from_numpy(b))


# --- the update ---------------------------------------------------------------------------------------------------

class ORAAC:
    """The three networks, their targets and Adam optimisers; ``train_step(batch)`` is one O-RAAC iteration."""

    def __init__(self, cfg, params, dtype=torch.float32, critic_mode="repeat", B=256, N=32, K=8, gamma=0.99,
                 lam=0.25, max_action=1.0, alpha=0.1, soft_tau=0.05, lr_actor=1e-4, lr_critic=1e-3, lr_vae=1e-3,
                 seed=1):
        S, A = cfg["S"], cfg["A"]
        self.cfg, self.dtype = cfg, dtype
        self.B, self.N, self.K, self.gamma, self.alpha, self.soft_tau = B, N, K, gamma, alpha, soft_tau
        self.vae = VAE(S, A, cfg["vae"], max_action)
        self.actor = Actor(S, A, cfg["actor"], max_action, lam)
        self.critic = IQN(S, A, cfg["hs"], cfg["ha"], cfg["emb"], cfg["n_cos"], cfg["f"], critic_mode)
        for m in (self.vae, self.actor, self.critic):
            m.to(dtype)
        for k in ["e1", "e2", "mean", "log_std", "d1", "d2", "d3"]:
            load_linear(getattr(self.vae, k), params["vae"][k])
        for layer, p in zip(self.actor.layers, params["actor"]):
            load_linear(layer, p)
        pc, c = params["critic"], self.critic
        for layer, k in [(c.fc_s, "s"), (c.fc_a, "a"), (c.fc_sa, "sa"), (c.fc_tau, "tau"), (c.head, "head")]:
            load_linear(layer, pc[k])
        for layer, p in zip(c.f, pc["f"]):
            load_linear(layer, p)
        self.actor_t, self.critic_t = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=lr_actor)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=lr_critic)
        self.opt_vae = torch.optim.Adam(self.vae.parameters(), lr=lr_vae)
        self.gen = torch.Generator().manual_seed(seed)

    def sample_noise(self):
        """The iteration's random draws: VAE ε, the clipped latents for b at s' and s, τ, τ' and the actor's τ_k."""
        g, B, L, dt = self.gen, self.B, 2 * self.cfg["A"], self.dtype
        return dict(eps=torch.randn(B, L, generator=g, dtype=dt),
                    z_next=torch.randn(B, L, generator=g, dtype=dt).clamp(-0.5, 0.5),
                    z_act=torch.randn(B, L, generator=g, dtype=dt).clamp(-0.5, 0.5),
                    tau=torch.rand(B, self.N, generator=g, dtype=dt),
                    tau2=torch.rand(B, self.N, generator=g, dtype=dt),
                    tau_k=torch.rand(B, self.K, generator=g, dtype=dt) * self.alpha)

    def train_step(self, batch):
        """One iteration on ``batch`` = (s, a, r, s', d) tensors; returns the three losses."""
        s, a, r, s2, d = batch
        nz = self.sample_noise()
        recon, mean, std = self.vae(s, a, nz["eps"])                   # 1. the VAE (eq. 10)
        kl = (-torch.log(std) + 0.5 * (std ** 2 + mean ** 2) - 0.5).mean()
        vae_loss = F.mse_loss(recon, a) + 0.5 * kl
        self.opt_vae.zero_grad()
        vae_loss.backward()
        self.opt_vae.step()
        with torch.no_grad():                                           # 2. the critic: targets, then eq. 4
            a2 = self.actor_t(s2, self.vae.decode(s2, nz["z_next"]))
            target = r.unsqueeze(-1) + self.gamma * self.critic_t(s2, a2, nz["tau2"]) * (1 - d.unsqueeze(-1))
        critic_loss = quantile_huber_loss(target, self.critic(s, a, nz["tau"]), nz["tau"])
        self.opt_critic.zero_grad()
        critic_loss.backward()
        self.opt_critic.step()
        with torch.no_grad():                                           # 3. the actor (eq. 5-7)
            b = self.vae.decode(s, nz["z_act"])
        actor_loss = -self.critic(s, self.actor(s, b), nz["tau_k"]).mean()
        self.opt_actor.zero_grad()
        actor_loss.backward()
        self.opt_actor.step()
        soft_update(self.critic_t, self.critic, self.soft_tau)          # 4. Polyak averaging
        soft_update(self.actor_t, self.actor, self.soft_tau)
        return dict(vae=vae_loss.item(), critic=critic_loss.item(), actor=actor_loss.item())
