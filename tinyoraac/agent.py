"""The agent interface: what O-RAAC, its ablations, O-WCPG and BEAR implement, and what every loop calls.

An agent is an :class:`Agent`, a name, a config class and three functions:

    init(config, S, A, low, high, rng, s_mean=None, s_std=None) -> TrainState    fresh networks
    update(state, batch, rng) -> (state, metrics)    one iteration of the algorithm on a batch, in place
    act(state, s, rng=None) -> actions               the policy on raw states; deterministic without ``rng``

``batch`` is ``{"s" (B, S), "a" (B, A), "r" (B,), "s2" (B, S), "d" (B,)}`` with normalised states, and optionally
``"g"`` (B,), each sample's bootstrap discount (n-step returns); ``metrics`` are the update's losses and the mean
Bellman target, as NumPy numbers (the loops record them as floats). The agents: ``oraac.AGENT`` (O-RAAC, O-D4PG,
RAAC and VAE by configuration), ``baselines.wcpg.AGENT`` (WCPG; O-WCPG with ``use_vae``), ``baselines.bear.AGENT``.
Loops take an agent and a config and name no agent: ``training.loop.train(agent, config, dataset, ...)`` offline,
``training.online.train(agent, online_config, make_env, ...)`` on an environment (``online_config.agent`` is the
agent's config), ``training.population.train`` for seeds in lockstep (of agents whose config's ``trains_alone()``
is None).

Configs share :class:`AgentConfig` (the fields of every agent: seed, γ, μ, learning rates, batch, networks, the
loop's budget); agents with O-RAAC's actor (``tinyoraac.actor``) extend :class:`PerturbationConfig`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import distortions
from .lib import fields
from .lib.chunked_adam import ChunkedAdam as Adam   # nn.Adam's numbers, faster
from .lib.fields import setting
from .nn import F32, adam_step, tree_copy
from .utils import TinyOraacError


@dataclass
class AgentConfig:
    """The fields every agent's Config has, each with its help line and domain (``lib/fields.py``: one checker and
    the command lines read them). The defaults are the plain ones; ``Config.preset(name, algo)`` gives the recipes:
    ``"cpu"``, Table 1's (``PRESETS`` below, with the sizes of the agent's own ``PRESETS``), and ``"paper"``."""
    seed: int = setting(0, "seed of the one random generator of a run", at_least=0)
    gamma: float = setting(0.99, "discount factor γ", within=(0, 1))
    mu: float = setting(0.005, "soft-update rate μ of the target networks", within=(0, 1), open_low=True)
    lr_actor: float = setting(1e-4, "Adam learning rate of the actor", above=0)
    lr_critic: float = setting(1e-3, "Adam learning rate of the critic", above=0)
    lr_vae: float = setting(1e-3, "Adam learning rate of the VAE", above=0)
    batch_size: int = setting(256, "B, transitions per update", at_least=1)
    actor_hidden: tuple = setting((64, 64), "hidden layers of the actor", at_least=1)
    vae_hidden: tuple = setting((256, 256), "hidden layers of the VAE's encoder and decoder (paper: 750, 750)",
                                at_least=1)
    vae_latent: int | None = setting(None, "latent dimension of the VAE (None: 2·|A|, as in BCQ)", at_least=1)
    steps: int = setting(20_000, "gradient steps of a run", at_least=0)
    eval_every: int = setting(2_500, "evaluate every this many steps (0: never)", at_least=0)
    eval_start: int = setting(0, "evaluate (and so select checkpoints) only after this step", at_least=0)
    log_every: int = setting(250, "record training metrics every this many steps", at_least=1)
    normalize_states: bool = setting(True, "standardise states with the dataset's mean and std")
    reward_scale: float = setting(1.0, "rewards are multiplied by this inside the critic", above=0)

    # The presets every agent's own PRESETS extend (``preset`` merges them, this class's first):
    PRESETS = {
        # Table 1's CPU recipe (docs/critic.md, "Which recipe"): 12,000 updates of a γ = 0.9 critic whose targets
        # follow fast (μ = 0.05), at the agent's default sizes, evaluated every steps / 20 after the half (6,600 … 12,000); the
        # agents with O-RAAC's actor add a critic-first half (PerturbationConfig.PRESETS)
        "cpu": dict(gamma=0.9, mu=0.05, steps=12_000, eval_every=600, eval_start=6_000),
        # the previous Table 1 recipe: 6,000 updates, every one of them stepping the actor, evaluated every 300 from
        # the start (docs/results.md's studies before the critic-first recipe were made with it: --preset cpu-6k)
        "cpu-6k": dict(gamma=0.9, mu=0.05, steps=6_000, eval_every=300),
        # the paper's Appendix "Hyperparameters" (the agents add their network sizes)
        "paper": dict(gamma=0.99, mu=0.005, steps=200_000),
    }
    # What a preset adds on one environment (the dataset's name up to its first "-"): preset -> environment ->
    # settings, merged like PRESETS
    ENVIRONMENTS = {}
    # The points of a run's budget: a preset gives them as shares of its steps, so a config made from it with
    # other steps gets the same shares of those (the cpu recipe's critic-first half at any --steps)
    PHASES = ("critic_first", "eval_start")
    ALGOS = {}                                     # variants of the agent by name: overrides (the first: default)

    @classmethod
    def presets(cls) -> list:
        """The preset names of this config: those of its own ``PRESETS`` and of the classes it extends."""
        return list(dict.fromkeys(n for k in reversed(cls.__mro__) for n in vars(k).get("PRESETS", {})))

    @classmethod
    def preset(cls, name: str = "cpu", algo: str | None = None, dataset: str | None = None, **overrides):
        """A config from a preset (the ``PRESETS`` of this class and of those it extends, merged base first, then
        their ``ENVIRONMENTS`` entries for ``dataset``'s environment), a variant of the agent (``ALGOS``) and
        explicit overrides, in that order. Overrides that change the steps scale the preset's ``PHASES``."""
        if name not in cls.presets():
            raise TinyOraacError(f"unknown preset {name!r}; choose one of {sorted(cls.presets())}")
        algo = next(iter(cls.ALGOS), None) if algo is None else algo
        if algo is not None and algo not in cls.ALGOS:
            raise TinyOraacError(f"unknown algorithm {algo!r}; choose one of {sorted(cls.ALGOS)}")
        klasses = list(reversed(cls.__mro__))
        merged = {k: v for klass in klasses for k, v in vars(klass).get("PRESETS", {}).get(name, {}).items()}
        environment = None if dataset is None else dataset.split("-")[0]
        merged.update({k: v for klass in klasses
                       for k, v in vars(klass).get("ENVIRONMENTS", {}).get(name, {}).get(environment, {}).items()})
        steps = overrides.get("steps", merged.get("steps"))
        if "steps" in merged and steps != merged["steps"]:
            # the phase at the same share of the new steps; exact integer arithmetic, the same on every machine
            merged.update({k: merged[k] * steps // merged["steps"] for k in cls.PHASES if k in merged})
        return cls(**{**merged, **cls.ALGOS.get(algo, {}), **overrides})

    def __post_init__(self):
        fields.check(self)   # every field's domain (its ``setting``), before any work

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
    use_vae: bool = setting(True, "False: no imitation learner, the plain actor (RAAC, WCPG)")
    lam: float = setting(0.25, "λ, the perturbation scale of π = b + λξ (eq. 8)", at_least=0)
    actor_every: int = setting(1, "the actor (and its target) steps on every this-many-th update", at_least=1)
    critic_first: int = setting(0, "the first this many updates step the critic (and VAE) only", at_least=0)

    PRESETS = {
        # Table 1's recipe (docs/critic.md, "Which recipe"): the first half of the updates train the critic (and the
        # VAE) alone, at a critic rate of 3e-3, so the critic has learned the return's tail before the actor
        # moves and before the first evaluation (AgentConfig.PRESETS["cpu"] starts them at the half)
        "cpu": dict(critic_first=6_000, lr_critic=3e-3),
    }
    # λ per environment at Table 1's recipe (docs/critic.md, "Which recipe"): 0.1, and 0.05 on Hopper, whose
    # actor also steps more slowly (at 1e-4 its policies leave the data for a safer gait and fall)
    ENVIRONMENTS = {"cpu": {"halfcheetah": dict(lam=0.1), "walker2d": dict(lam=0.1),
                            "hopper": dict(lam=0.05, lr_actor=3e-5)}}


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
