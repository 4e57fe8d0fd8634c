"""The agent interface: what O-RAAC, its ablations, O-WCPG and BEAR implement, and what every loop calls.

An agent is an :class:`Agent`, a name, a config class and three functions:

    init(config, S, A, low, high, rng, s_mean=None, s_std=None) -> TrainState    fresh networks
    update(state, batch, rng) -> (state, metrics)    one iteration of the algorithm on a batch, in place
    act(state, s, rng=None) -> actions               the policy on raw states; deterministic without ``rng``

``batch`` is ``{"s" (B, S), "a" (B, A), "r" (B,), "s2" (B, S), "d" (B,)}`` with normalised states, and optionally
``"g"`` (B,), each sample's bootstrap discount (n-step returns); ``metrics`` are the update's losses and the mean
Bellman target, as NumPy numbers (the loops record them as floats). The agents: ``oraac.AGENT`` (O-RAAC, O-D4PG,
RAAC and VAE by configuration), ``baselines.wcpg.AGENT`` (WCPG; O-WCPG with ``use_vae``), ``baselines.bear.AGENT``.
Loops take an agent and a config and name no agent: ``training.loop.train(agent, config, dataset, ...)`` offline
(every agent's ``train`` is that), ``training.online.train(agent, config, online_config, make_env, ...)`` on an
environment, ``training.population.train`` for seeds in lockstep (of agents whose config's ``trains_alone()`` is
None).

Configs share :class:`AgentConfig` (the fields of every agent: seed, γ, μ, learning rates, batch, networks, the
loop's budget); agents with O-RAAC's actor (``tinyoraac.actor``) extend :class:`PerturbationConfig`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import distortions
from .lib.chunked_adam import ChunkedAdam as Adam   # nn.Adam's numbers, faster
from .nn import F32, adam_step, tree_copy
from .utils import TinyOraacError


@dataclass
class AgentConfig:
    """The fields every agent's Config has. Defaults are CPU-sized; ``Config.preset(name, algo)`` gives the others."""
    seed: int = 0                                  # seed of the one random generator of a run
    gamma: float = 0.99                            # discount factor γ
    mu: float = 0.005                              # soft-update rate μ of the target networks
    lr_actor: float = 1e-4                         # Adam learning rate of the actor
    lr_critic: float = 1e-3                        # Adam learning rate of the critic
    lr_vae: float = 1e-3                           # Adam learning rate of the VAE
    batch_size: int = 256                          # B, transitions per update
    actor_hidden: tuple = (64, 64)                 # hidden layers of the actor
    vae_hidden: tuple = (256, 256)                 # hidden layers of the VAE's encoder and decoder (paper: 750, 750)
    vae_latent: int | None = None                  # latent dimension of the VAE (None: 2·|A|, as in BCQ)
    steps: int = 20_000                            # gradient steps of ``train``
    eval_every: int = 2_500                        # evaluate every this many steps (0: never)
    eval_start: int = 0                            # evaluate (and so select checkpoints) only after this step
    log_every: int = 250                           # record training metrics every this many steps
    normalize_states: bool = True                  # standardise states with the dataset's mean and std
    reward_scale: float = 1.0                      # rewards are multiplied by this inside the critic

    PRESETS = {"cpu": {}}                          # size presets by name: overrides of the defaults
    ALGOS = {}                                     # variants of the agent by name: overrides (the first: default)

    @classmethod
    def preset(cls, name: str = "cpu", algo: str | None = None, **overrides):
        """A config from a size preset, a variant of the agent and explicit overrides."""
        if name not in cls.PRESETS:
            raise TinyOraacError(f"unknown preset {name!r}; choose one of {sorted(cls.PRESETS)}")
        algo = next(iter(cls.ALGOS), None) if algo is None else algo
        if algo is not None and algo not in cls.ALGOS:
            raise TinyOraacError(f"unknown algorithm {algo!r}; choose one of {sorted(cls.ALGOS)}")
        return cls(**{**cls.PRESETS[name], **cls.ALGOS.get(algo, {}), **overrides})

    def __post_init__(self):
        for name in ("lr_actor", "lr_critic", "lr_vae"):
            if not getattr(self, name) > 0:
                raise TinyOraacError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.gamma <= 1 or not 0 < self.mu <= 1:
            raise TinyOraacError(f"need 0 ≤ gamma ≤ 1 and 0 < mu ≤ 1, got gamma={self.gamma}, mu={self.mu}")
        if not self.reward_scale > 0:   # 0 would leave the critic nothing to learn, a negative one flip the goal
            raise TinyOraacError(f"reward_scale must be positive, got {self.reward_scale}")
        at_least_one(self, "batch_size", "actor_hidden", "vae_hidden", "vae_latent")
        at_least_zero(self, "eval_start")

    def trains_alone(self) -> str | None:
        """Why agents of this config cannot be trained as one stack of networks (``training/population.py``), or
        None if they can. An agent whose update serves a stack (its axes counted from the end, its dense layers
        ``nn``'s) says so by returning None; by default an agent trains alone."""
        return (f"{type(self).__module__}.{type(self).__name__} trains alone: its agent does not declare that its "
                f"update serves a stack of agents (Config.trains_alone)")

    def to_dict(self) -> dict:
        """Every field, a distortion by its label (what checkpoints compare and histories record)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {k: distortions.label(v) if isinstance(v, distortions.Distortion) else v for k, v in d.items()}


@dataclass
class PerturbationConfig(AgentConfig):
    """AgentConfig plus the actor of ``tinyoraac.actor``: π = b + λξ(s, b), b ~ VAE(s), or without the VAE RAAC's
    plain actor (O-RAAC and its ablations, WCPG and O-WCPG)."""
    use_vae: bool = True                           # False: no imitation learner, the plain actor (RAAC, WCPG)
    lam: float = 0.25                              # λ, the perturbation scale of π = b + λξ (eq. 8)
    actor_every: int = 1                           # the actor (and its target) steps on every this-many-th update
    critic_first: int = 0                          # the first this many updates step the critic (and VAE) only

    def __post_init__(self):
        super().__post_init__()
        if self.lam < 0:
            raise TinyOraacError(f"lam (λ) must be ≥ 0, got {self.lam}")
        at_least_one(self, "actor_every")
        at_least_zero(self, "critic_first")


def at_least_one(config, *names: str) -> None:
    """Raise :class:`TinyOraacError` unless each field ``names`` of ``config`` is a whole number of at least 1, a list
    of them (hidden layers; empty: none), or None (where None means "the default", as ``vae_latent``'s 2·|A|)."""
    for name in names:
        value = getattr(config, name)
        sizes = list(value) if isinstance(value, (list, tuple)) else [] if value is None else [value]
        if not all(isinstance(n, (int, float, np.number)) and not isinstance(n, bool) and n >= 1
                   and float(n).is_integer() for n in sizes):          # inf and NaN are not whole numbers
            what = "a list of layer widths, each a whole number of at least 1" if isinstance(value, (list, tuple)) \
                else "a whole number of at least 1"
            raise TinyOraacError(f"{name} must be {what}, got {value!r}")


def at_least_zero(config, *names: str) -> None:
    """Raise :class:`TinyOraacError` unless each field ``names`` of ``config`` is a whole number ≥ 0 (a step count)."""
    for name in names:
        value = getattr(config, name)
        if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= 0):
            raise TinyOraacError(f"{name} must be a whole number ≥ 0, got {value!r}")


@dataclass
class TrainState:
    """Everything an update changes: parameters, targets, optimiser moments, the step count."""
    config: AgentConfig
    params: dict                 # {"critic", "actor", "vae", ...}: pytrees
    targets: dict                # {"critic", "actor"}: Polyak copies
    opts: dict                   # one Adam per non-empty network of params
    low: np.ndarray              # (A,) action bounds
    high: np.ndarray
    s_mean: np.ndarray           # (S,) state normaliser (identity when normalize_states is False)
    s_std: np.ndarray
    step: int = 0
    extras: dict = field(default_factory=dict)


def new_state(config, params: dict, lrs: dict, S: int, A: int, low, high, s_mean=None, s_std=None) -> TrainState:
    """The TrainState of freshly initialised ``params``: an Adam of rate ``lrs[k]`` per non-empty network k,
    target copies of the critic and the actor, bounds as (A,) and the state normaliser as (S,) float32 arrays."""
    bound = lambda x: np.broadcast_to(np.asarray(x, F32), (A,)).copy()                           # (A,)
    scale = lambda x, default: np.broadcast_to(np.asarray(default if x is None else x, F32), (S,)).copy()  # (S,)
    opts = {k: Adam(params[k], lrs[k]) for k in params if len(params[k])}
    return TrainState(config, params, {k: tree_copy(params[k]) for k in ("critic", "actor")}, opts, bound(low),
                      bound(high), scale(s_mean, 0.0), scale(s_std, 1.0))


def step(state: TrainState, name: str, loss_fn, *args):
    """One Adam step of network ``name`` on ``loss_fn(params[name], *args)`` (``nn.adam_step``); returns the loss.
    A non-finite loss or gradient raises FloatingPointError naming the network and the update."""
    try:
        return adam_step(state.opts[name], state.params[name], loss_fn, *args, name=name)
    except FloatingPointError as e:
        raise FloatingPointError(f"{e} at step {state.step + 1}") from None


def actor_turn(state: TrainState) -> bool:
    """Does this update step the actor? None of the first ``critic_first`` (the critic first learns the initial
    policy's return distribution, tail included), then every ``actor_every``-th one (TD3's delayed policy
    updates; 1: all)."""
    cfg = state.config
    return state.step >= cfg.critic_first and (state.step + 1) % cfg.actor_every == 0


def observe(state: TrainState, s) -> tuple[np.ndarray, bool]:
    """Raw states s (n, S) or (S,) as the networks see them, (n, S) float32 standardised; and whether s was one."""
    s = np.asarray(s, F32)
    single = s.ndim == 1
    return ((s[None] if single else s) - state.s_mean) / state.s_std, single


@dataclass(frozen=True)
class Agent:
    """An agent as the loops see it (the module docstring gives the signatures)."""
    name: str                            # for progress lines: "O-RAAC", "WCPG", "BEAR"
    Config: type                         # its config class, an AgentConfig
    init: Callable
    update: Callable
    act: Callable
    quantiles: Callable | None = None    # (state, s, a, tau) -> Z(s, a; τ) in reward units, where it has a critic of Z
