"""The off-policy setting of Section 4.1 ("without the offline layer"): an online loop for any agent.

The loop takes an ``agent.Agent`` and an :class:`OnlineConfig`, the loop's settings and that agent's Config
(``config.agent``), and names no agent: the car's three (RAAC, D4PG and WCPG) and their configs, from the
agents' ``"car"`` presets, are the experiment's table (``tinyoraac.experiments.car.ALGOS`` and ``agent_config``).

The loop (as in DDPG / TD3): ``warmup`` steps of exploratory actions fill the replay buffer, then at every
environment step the agent acts (its deterministic policy plus Gaussian noise σ, clipped to the action box),
the transition (s, a, r, s', d) is stored, with d = 1 only when the episode *terminated* (a truncated episode
is bootstrapped), and ``updates_per_step`` updates run on uniform minibatches of the buffer. Warm-up actions
are either i.i.d. uniform (``warmup_mode="uniform"``) or one uniform draw per episode held constant
(``"constant"``, plus the noise): temporally correlated, so that a car reaches every speed, the risky ones too.
With ``warmup_mode="prefix"`` every warm-up episode, and each later one with probability ``prefix_prob``,
starts with an exploratory *prefix*: one action held for a number of steps, both drawn by ``prefix(rng)`` (an
argument of ``train``; by default a uniform action for U{0..prefix_steps} steps); then the agent drives (during
the warm-up, the initial actor). ``explore_len`` ends training episodes that many steps after the prefix
(truncated, so bootstrapped). ``n_step`` > 1 replaces the 1-step target by the n-step return along the agent's
own actions: Σ_{k<m} γ^k r_{t+k} + γ^m Z'(s_{t+m}, π'(s_{t+m})), where m ≤ n stops at the episode's end and
before the first prefix or warm-up action after t (the first action a_t may be any: it is the one Z(s, a)
is about). The agent's Gaussian noise is not corrected for (as in D4PG's n-step returns).

Choices the paper does not specify, and why (each is a field of ``OnlineConfig``; the agents' own, such as the
car's κ, are in their ``"car"`` presets, explained in ``experiments/car.py``):
* ``actor_zero_init``: the actor's output layer starts at zero, so the first policy coasts (a ≡ 0);
* the warm-up. The defaults here (one random throttle per episode, 1-step targets) are the loop's plain form;
  the car's experiment uses exploratory prefixes, 20-step returns and a frozen actor at first
  (``tinyoraac.experiments.car.RECIPE``, explained in ``docs/car.md``).

``train(agent, config, make_env) -> history`` is the whole experiment for one agent and one seed; all randomness
comes from ``np.random.default_rng(config.agent.seed)``, so the same seed gives the same numbers. The
loop is a :class:`Run` advanced one environment step at a time by the loops' one skeleton
(``training.skeleton.drive``: Ctrl-C, divergence, progress, checkpoints), for one run by ``train`` and for several
in lockstep by ``population.train``."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..lib import fields
from ..lib.fields import setting
from ..nn import F32
from ..utils import TinyOraacError
from . import checkpoint, skeleton
from .replay import ReplayBuffer

@dataclass
class OnlineConfig:
    """One online run: the loop's own settings, and ``agent``, the agent's Config (its seed, γ, batch size B,
    learning rates, networks: ``oraac.Config`` for RAAC and D4PG, ``wcpg.Config`` for WCPG; the car's come from
    their ``"car"`` preset, ``experiments/car.py``). The loop reads of it the seed of its one generator, γ (the
    n-step returns), B (the batches it samples) and the actor's learning rate (released after ``actor_delay``)."""
    agent: object = setting(help="the agent's Config (oraac.Config, wcpg.Config, ...): seed, γ, B, learning rates")
    env_steps: int = setting(6000, "environment interactions, warm-up included", at_least=1)
    warmup: int = setting(1000, "first steps: exploratory (warm-up) actions instead of the actor's", at_least=0)
    learning_starts: int | None = setting(None, "first environment step with updates (None: warmup)", at_least=0)
    warmup_mode: str = setting("constant", "\"constant\": one uniform action per episode; \"uniform\": i.i.d. per "
                                           "step; \"prefix\": a held action for some steps, then the agent",
                               choices=("constant", "uniform", "prefix"))
    prefix_prob: float = setting(0.0, "after the warm-up, the probability that an episode starts with a prefix",
                                 within=(0, 1))
    prefix_steps: int = setting(30, "the default prefix's longest length (train's prefix replaces it)", at_least=0)
    explore_len: int = setting(0, "training episodes end this many steps after their prefix (0: never)", at_least=0)
    n_step: int = setting(1, "n of the n-step returns (1: the paper's 1-step target)", at_least=1)
    warmup_low: float | None = setting(None, "warm-up actions are drawn from [warmup_low, warmup_high] (None: the "
                                             "action bounds)")
    warmup_high: float | None = setting(None, "the upper end of the warm-up actions (None: the action bound)")
    noise: float = setting(0.2, "σ of the Gaussian exploration noise (in action units)", at_least=0)
    actor_zero_init: bool = setting(True, "start the actor at the centre of the action box (output layer zeroed)")
    updates_per_step: int = setting(1, "gradient updates per environment step after the warm-up", at_least=1)
    actor_delay: int = setting(0, "the actor is frozen (learning rate 0) for the first this many updates",
                               at_least=0)
    buffer_size: int = setting(100_000, "replay buffer capacity (oldest transitions are overwritten)", at_least=1)
    log_every: int = setting(250, "record training losses every this many updates", at_least=1)
    eval_every: int = setting(0, "call evaluate every this many environment steps (0: never)", at_least=0)

    def __post_init__(self):
        if not dataclasses.is_dataclass(self.agent) or not hasattr(self.agent, "batch_size"):
            raise TinyOraacError(f"OnlineConfig.agent is the agent's Config (e.g. oraac.Config.preset(\"car\", "
                                 f"\"raac\")), got {self.agent!r}")
        fields.check(self, "online setting ")
        if not self.warmup < self.env_steps:
            raise TinyOraacError(f"need 0 ≤ warmup < env_steps, got warmup={self.warmup}, env_steps={self.env_steps}")
        B = self.agent.batch_size
        if B > self.buffer_size:
            raise TinyOraacError(f"the agent's batch_size {B} cannot exceed buffer_size {self.buffer_size}")
        start = self.warmup if self.learning_starts is None else self.learning_starts
        if start < B:
            raise TinyOraacError(f"updates would start at step {start}, before the buffer holds one batch of "
                                 f"{B}: give a warm-up of at least {B} (and more steps) or a smaller batch "
                                 f"(--set batch_size=...)")

    def to_dict(self) -> dict:
        """The loop's settings and the agent's whole config (what checkpoints compare and histories record)."""
        own = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "agent"}
        return {**own, "agent": self.agent.to_dict()}


# What a checkpoint keeps of the episode under way, besides the observation and the held action (``state_tree``)
LOOP_VARIABLES = ("ep_return", "ep_len", "ep_risky", "plen")


class Run(skeleton.Run):
    """One online run of ``agent`` (an ``agent.Agent``) under ``config`` (the loop's settings and the agent's
    Config, ``config.agent``) on ``make_env()``: its generator, environment, agent, replay buffer and history.

    Its position is the environment step t. Step t is ``begin()`` (act, store the transition; it returns the
    number of updates due now), that many updates of ``agent`` on ``sample()`` recorded with ``record``, and
    ``end()`` (evaluation, the episode's end); the skeleton (``training.skeleton.drive``) makes the steps, its
    checkpoints before step t. The arguments are those of :func:`train`."""

    def __init__(self, agent, config: OnlineConfig, make_env, s_mean=None, s_std=None, *, evaluate=None,
                 name: str | None = None, checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False,
                 prefix=None):
        agent_config = config.agent
        if not isinstance(agent_config, agent.Config):
            raise TinyOraacError(f"{agent.name} takes a {agent.Config.__module__}.{agent.Config.__name__}, got a "
                                 f"{type(agent_config).__module__}.{type(agent_config).__name__}")
        self.config, self.evaluate, self.dir, self.every = config, evaluate, checkpoint_dir, checkpoint_every
        self.agent, self.name, self.total = agent, name or agent.name, config.env_steps
        self.rng = rng = np.random.default_rng(agent_config.seed)
        self.env = make_env()
        S, self.A = self.env.observation_space.shape[0], self.env.action_space.shape[0]
        self.low, self.high = (x.astype(F32) for x in (self.env.action_space.low, self.env.action_space.high))
        self.state = agent.init(agent_config, S, self.A, self.low, self.high, rng, s_mean, s_std)
        if config.actor_zero_init:  # a ≡ centre (the car coasts): see the module docstring
            for net in (self.state.params["actor"], self.state.targets["actor"]):
                net[-1]["W"][...], net[-1]["b"][...] = 0.0, 0.0
        self.buf = ReplayBuffer(S, self.A, config.buffer_size, config.n_step, agent_config.gamma)
        self.w_low = self.low if config.warmup_low is None else np.full(self.A, config.warmup_low, F32)
        self.w_high = self.high if config.warmup_high is None else np.full(self.A, config.warmup_high, F32)
        self.prefix = prefix or (lambda g: (g.uniform(self.w_low, self.w_high).astype(F32),
                                            int(g.integers(0, config.prefix_steps + 1))))
        self.history = {"config": config.to_dict(), "state": self.state, "agent": self.agent, "log": [],
                        "episodes": [], "evals": []}
        self.first_update = config.warmup if config.learning_starts is None else config.learning_starts
        self.obs, _ = self.env.reset(seed=int(rng.integers(2 ** 31)))
        self.held, self.plen = self._new_episode(0)
        self.ep_return, self.ep_len, self.ep_risky, self.t, self.episode_over, self.metrics = 0.0, 0, 0, 0, False, {}
        if resume:
            self.resume()
        self.start = self.t

    @property
    def position(self) -> int:
        return self.t

    def _new_episode(self, t: int) -> tuple:
        """(held action, prefix length) of an episode starting at step t (length 0: no prefix)."""
        held = self.rng.uniform(self.w_low, self.w_high).astype(F32)   # (A,) the warm-up action of this episode
        cfg = self.config
        if cfg.warmup_mode == "prefix" and (t < cfg.warmup or self.rng.random() < cfg.prefix_prob):
            a, k = self.prefix(self.rng)
            return np.asarray(a, F32).reshape(self.A), int(k)
        return held, 0

    def state_tree(self) -> tuple[dict, dict]:
        """``(tree, meta)`` of the run as it stands before environment step ``t``: the agent's arrays, the replay
        buffer, the observation and held action (arrays), and the settings, generator, environment, buffer
        position, history and episode under way (JSON)."""
        buf = self.buf
        tree = {**checkpoint.agent_tree(self.state), "buffer": {k: getattr(buf, k) for k in buf.FIELDS},
                "obs": self.obs, "held": self.held}
        meta = {"config": self.history["config"], "step": self.state.step, "rng": self.rng.bit_generator.state,
                "env": self.env.get_state(), "buffer": [buf.n, buf.i],
                "history": {k: self.history[k] for k in ("log", "episodes", "evals")},
                "loop": {"t": self.t, **{k: getattr(self, k) for k in LOOP_VARIABLES}}}
        return tree, meta

    def restore(self, tree: dict, meta: dict) -> None:
        """Put ``state_tree``'s ``(tree, meta)`` back into this freshly made run (in place); it continues at step
        ``t``. Refuses (``checkpoint.CheckpointMismatch``, naming the fields) a run saved with other settings."""
        checkpoint.refuse_other_settings(Path(self.dir) / checkpoint.FILE,
                                         checkpoint.jsonable(self.history["config"]), meta["config"])
        checkpoint.restore_agent(self.state, tree, meta["step"])
        for k in self.buf.FIELDS:
            getattr(self.buf, k)[...] = tree["buffer"][k]
        self.buf.n, self.buf.i = meta["buffer"]
        self.rng.bit_generator.state = meta["rng"]
        self.env.set_state(meta["env"])
        self.history.update(meta["history"])
        self.t, self.obs, self.held = meta["loop"]["t"], tree["obs"], tree["held"]
        for k in LOOP_VARIABLES:
            setattr(self, k, meta["loop"][k])

    def begin(self) -> int:
        """Environment step t: an exploratory or the agent's action plus noise, the transition into the buffer.
        Returns the number of updates due now: ``updates_per_step`` once learning has started, else 0."""
        cfg, state, t = self.config, self.state, self.t
        if cfg.warmup_mode == "prefix":
            agent = self.ep_len >= self.plen
            a = self.agent.act(state, self.obs) if agent else self.held
        elif t < cfg.warmup:
            agent = False
            a = self.held if cfg.warmup_mode == "constant" else self.rng.uniform(self.w_low, self.w_high).astype(F32)
        else:
            agent, a = True, self.agent.act(state, self.obs)                # (A,) deterministic policy
        a = np.clip(a + cfg.noise * self.rng.standard_normal(self.A), self.low, self.high).astype(F32)
        obs2, r, terminated, truncated, info = self.env.step(a)
        truncated = truncated or bool(cfg.explore_len and self.ep_len + 1 >= self.plen + cfg.explore_len)
        self.buf.add(self.obs, a, r, obs2, float(terminated), agent, terminated or truncated)
        self.obs, self.episode_over = obs2, terminated or truncated
        self.ep_return, self.ep_len = self.ep_return + r, self.ep_len + 1
        self.ep_risky += bool(info.get("risky", False))
        if t < self.first_update:
            return 0
        state.opts["actor"].lr = 0.0 if state.step < cfg.actor_delay else cfg.agent.lr_actor
        return cfg.updates_per_step

    def sample(self) -> dict:
        """A batch of the replay buffer, drawn with the run's generator."""
        return self.buf.sample(self.rng, self.config.agent.batch_size, self.state.s_mean, self.state.s_std)

    def record(self, metrics: dict) -> None:
        """The metrics (floats) of the update just made; logged every ``log_every`` updates."""
        self.metrics = metrics
        if self.state.step % self.config.log_every == 0:
            self.history["log"].append({"step": self.state.step, **metrics})

    def end(self) -> None:
        """After environment step t's updates: the evaluation when due, the episode's end; then step t + 1."""
        history, t = self.history, self.t
        if self.evaluate is not None and self.config.eval_every and (t + 1) % self.config.eval_every == 0:
            history["evals"].append({"env_step": t + 1, **self.evaluate(lambda s: self.agent.act(self.state, s))})
        if self.episode_over:
            history["episodes"].append({"env_step": t + 1, "return": self.ep_return, "length": self.ep_len,
                                        "risky": self.ep_risky})
            self.obs, _ = self.env.reset(seed=int(self.rng.integers(2 ** 31)))
            self.held, self.plen = self._new_episode(t + 1)
            self.ep_return, self.ep_len, self.ep_risky = 0.0, 0, 0
        self.t = t + 1

    def postfix(self) -> dict:
        """The last episode's return and the losses, once updates have begun."""
        if self.t <= self.first_update:
            return {}
        episodes = self.history["episodes"]
        return {"ret": episodes[-1]["return"] if episodes else 0.0,
                **{k: v for k, v in self.metrics.items() if k.endswith("loss")}}


def train(agent, config: OnlineConfig, make_env, s_mean=None, s_std=None, evaluate=None, progress: bool = True,
          desc: str | None = None, checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False,
          prefix=None) -> dict:
    """Run ``config.env_steps`` interactions of ``agent`` (an ``agent.Agent``, configured by ``config.agent``) with
    ``make_env()``; returns the history.

    ``s_mean``, ``s_std`` (S,) fix the state normalisation (None: identity). ``evaluate(act_fn) -> dict``
    (optional) is called every ``config.eval_every`` environment steps with the deterministic policy on raw
    states. History: ``{"config", "state" (the agent's TrainState), "agent" (its ``agent.Agent``, for act and
    quantiles), "log": [{step, losses}], "episodes": [{"env_step", "return", "length", "risky"}],
    "evals": [{"env_step", metrics}]}``. With ``checkpoint_dir`` the run (agent, replay buffer, environment and
    loop) is saved every ``checkpoint_every`` environment steps, at the end and on Ctrl-C (between steps), and
    ``resume=True`` continues it to exactly the parameters of an uninterrupted run; the environment must have
    ``get_state`` / ``set_state`` (the car has). ``prefix(rng) -> (action (A,), steps)``: see the module docstring.
    ``desc``: the progress line's name (default the agent's). A NaN or inf raises a ``DivergenceError``.
    """
    run = Run(agent, config, make_env, s_mean, s_std, evaluate=evaluate, name=desc,
              checkpoint_dir=checkpoint_dir, checkpoint_every=checkpoint_every, resume=resume, prefix=prefix)
    return run.train(progress)


def act_fn(history: dict):
    """The trained deterministic policy of a history, on raw states (n, S) -> (n, A)."""
    return lambda s: history["agent"].act(history["state"], s)


def quantile_fn(history: dict):
    """The trained critic's quantile function on raw states: (s (B,S), a (B,A), tau (B,N)) -> (B,N), reward units."""
    return lambda s, a, tau: history["agent"].quantiles(history["state"], s, a, tau)
