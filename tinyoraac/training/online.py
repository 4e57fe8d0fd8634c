"""The off-policy setting of Section 4.1 ("without the offline layer"): an online loop for any agent.

The loop takes an ``agent.Agent`` and that agent's config, and names no agent: the car's three (RAAC, D4PG and
WCPG), and how an ``OnlineConfig`` becomes each one's config, are the experiment's table
(``tinyoraac.experiments.car.ALGOS`` and ``agent_config``).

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

Choices the paper does not specify, and why (each is a field of ``OnlineConfig``):
* ``kappa = 0.01`` in *scaled* reward units (1 reward unit with ``reward_scale = 0.01``). The quantile Huber
  loss is quadratic for |δ| < κ, where it fits *expectiles*, not quantiles; with κ = 1 (= 100 reward units)
  every TD error of the car is in that regime and the learned distribution collapses towards its mean: the
  fines' tail, the one thing RAAC needs, disappears (on a 10-step chain of Bernoulli fines the learned
  quantiles span 26 instead of 96 reward units at κ = 1, and match the true ones at κ = 0.01).
* ``actor_zero_init``: the actor's output layer starts at zero, so the first policy coasts (a ≡ 0);
* the warm-up. The defaults here (one random throttle per episode, 1-step targets) are the loop's plain form;
  the car's experiment uses exploratory prefixes, 20-step returns and a frozen actor at first
  (``tinyoraac.experiments.car.RECIPE``, explained in ``docs/car.md``).

``train(agent, agent_config, config, make_env) -> history`` is the whole experiment for one agent and one seed;
all randomness comes from ``np.random.default_rng(config.seed)``, so the same seed gives the same numbers. The
loop is a :class:`Run` advanced one environment step at a time by the loops' one skeleton
(``training.skeleton.drive``: Ctrl-C, divergence, progress, checkpoints), for one run by ``train`` and for several
in lockstep by ``population.train``."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import distortions
from ..nn import F32
from ..utils import NONNEGATIVE, OPEN_UNIT, POSITIVE, UNIT, TinyOraacError, check_fields
from . import checkpoint, skeleton
from .replay import ReplayBuffer

# What OnlineConfig refuses before a run starts: settings that count something (≥ 1), the domains of the others.
COUNTS = ("batch_size", "n_quantiles", "n_actor_quantiles", "critic_width", "buffer_size", "updates_per_step",
          "actor_every", "log_every", "n_step")
DOMAINS = {"gamma": UNIT, "prefix_prob": UNIT, "alpha": OPEN_UNIT, "mu": OPEN_UNIT,
           "actor_hidden": ("widths ≥ 1", lambda h: len(h) > 0 and all(int(w) >= 1 for w in h)),
           **dict.fromkeys(("lr_actor", "lr_critic", "kappa", "reward_scale"), POSITIVE),
           **dict.fromkeys(("noise", "actor_delay", "eval_every", "explore_len", "prefix_steps"), NONNEGATIVE)}


@dataclass
class OnlineConfig:
    """One online run. Defaults are the car's (Appendix "Architectures": embeddings 64, actor 64-64)."""
    algo: str = "raac"                  # the algorithm's name (the car's: "raac", "d4pg", "wcpg"; experiments/car.py)
    seed: int = 0                       # seed of the run's one random generator
    env_steps: int = 6000               # environment interactions, warm-up included
    warmup: int = 1000                  # first steps: exploratory (warm-up) actions instead of the actor's
    learning_starts: int | None = None  # first environment step with updates (None: = warmup)
    warmup_mode: str = "constant"       # "constant": one uniform action per episode; "uniform": i.i.d. per step;
    #                                     "prefix": a held action for some steps, then the agent (see above)
    prefix_prob: float = 0.0            # after the warm-up, the probability that an episode starts with a prefix
    prefix_steps: int = 30              # the default prefix's longest length (train's ``prefix`` replaces it)
    explore_len: int = 0                # training episodes end this many steps after their prefix (0: never)
    n_step: int = 1                     # n of the n-step returns (1: the paper's 1-step target)
    warmup_low: float | None = None     # warm-up actions are drawn from [warmup_low, warmup_high] (None: bounds)
    warmup_high: float | None = None
    noise: float = 0.2                  # σ of the Gaussian exploration noise (in action units)
    actor_zero_init: bool = True        # start the actor at the centre of the action box (output layer zeroed)
    updates_per_step: int = 1           # gradient updates per environment step after the warm-up
    actor_delay: int = 0                # the actor is frozen (learning rate 0) for the first this many updates
    actor_every: int = 1                # the actor steps on every this-many-th update (TD3's policy delay; 1: all)
    buffer_size: int = 100_000          # replay buffer capacity (oldest transitions are overwritten)
    distortion: object = "cvar:0.1"     # RAAC's risk distortion (any spec of tinyoraac.distortions)
    alpha: float = 0.1                  # WCPG's CVaR level
    gamma: float = 0.99                 # discount γ
    reward_scale: float = 0.01          # rewards are multiplied by this inside the critics
    batch_size: int = 64                # B, transitions per update
    n_quantiles: int = 16               # N = N', quantile levels of the IQN loss (RAAC, D4PG)
    n_actor_quantiles: int = 8          # K, distorted levels of the actor loss (paper: 8)
    kappa: float = 0.01                 # κ of the Huber loss in scaled reward units (0.01 = 1 reward unit)
    critic_width: int = 64              # d, the critic's embedding width (WCPG: hidden width of Q and M)
    critic_merge: int | None = None     # n, the width of m_sa, ψ_τ and their product (RAAC, D4PG; None: d)
    actor_hidden: tuple = (64, 64)      # hidden layers of the actor
    lr_actor: float = 1e-3              # Adam learning rate of the actor
    lr_critic: float = 1e-3             # Adam learning rate of the critic(s)
    mu: float = 0.005                   # soft-update rate of the target networks
    log_every: int = 250                # record training losses every this many updates
    eval_every: int = 0                 # call ``evaluate`` every this many environment steps (0: never)

    def __post_init__(self):
        if self.warmup_mode not in ("constant", "uniform", "prefix"):
            raise TinyOraacError(f"warmup_mode must be 'constant', 'uniform' or 'prefix', got {self.warmup_mode!r}")
        if not 0 <= self.warmup < self.env_steps:
            raise TinyOraacError(f"need 0 ≤ warmup < env_steps, got warmup={self.warmup}, env_steps={self.env_steps}")
        if self.batch_size > self.buffer_size:
            raise TinyOraacError("batch_size cannot exceed buffer_size")
        check_fields(self, COUNTS, DOMAINS, "online setting")
        start = self.warmup if self.learning_starts is None else self.learning_starts
        if start < self.batch_size:
            raise TinyOraacError(f"updates would start at step {start}, before the buffer holds one batch of "
                                 f"{self.batch_size}: give a warm-up of at least {self.batch_size} (and more steps) "
                                 f"or a smaller batch (--set batch_size=...)")
        self.distortion = distortions.get(self.distortion)  # parsed and checked once, here

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "distortion": distortions.label(self.distortion)}


# What a checkpoint keeps of the episode under way, besides the observation and the held action (``state_tree``)
LOOP_VARIABLES = ("ep_return", "ep_len", "ep_risky", "plen")


class Run(skeleton.Run):
    """One online run of ``agent`` (an ``agent.Agent``, with its config ``agent_config``) under the loop settings
    ``config`` on ``make_env()``: its generator, environment, agent, replay buffer and history.

    Its position is the environment step t. Step t is ``begin()`` (act, store the transition; it returns the
    number of updates due now), that many updates of ``agent`` on ``sample()`` recorded with ``record``, and
    ``end()`` (evaluation, the episode's end); the skeleton (``training.skeleton.drive``) makes the steps, its
    checkpoints before step t. The arguments are those of :func:`train`."""

    def __init__(self, agent, agent_config, config: OnlineConfig, make_env, s_mean=None, s_std=None, *,
                 evaluate=None, name: str | None = None, checkpoint_dir=None, checkpoint_every: int = 0,
                 resume: bool = False, prefix=None):
        if not isinstance(agent_config, agent.Config):
            raise TinyOraacError(f"{agent.name} takes a {agent.Config.__module__}.{agent.Config.__name__}, got a "
                                 f"{type(agent_config).__module__}.{type(agent_config).__name__}")
        self.config, self.evaluate, self.dir, self.every = config, evaluate, checkpoint_dir, checkpoint_every
        self.agent, self.name, self.total = agent, name or config.algo.upper(), config.env_steps
        self.rng = rng = np.random.default_rng(config.seed)
        self.env = make_env()
        S, self.A = self.env.observation_space.shape[0], self.env.action_space.shape[0]
        self.low, self.high = (x.astype(F32) for x in (self.env.action_space.low, self.env.action_space.high))
        self.state = agent.init(agent_config, S, self.A, self.low, self.high, rng, s_mean, s_std)
        if config.actor_zero_init:  # a ≡ centre (the car coasts): see the module docstring
            for net in (self.state.params["actor"], self.state.targets["actor"]):
                net[-1]["W"][...], net[-1]["b"][...] = 0.0, 0.0
        self.buf = ReplayBuffer(S, self.A, config.buffer_size, config.n_step, config.gamma)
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
        if self.config.warmup_mode == "prefix" and (t < self.config.warmup or self.rng.random() < self.config.prefix_prob):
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
        state.opts["actor"].lr = 0.0 if state.step < cfg.actor_delay else cfg.lr_actor
        return cfg.updates_per_step

    def sample(self) -> dict:
        """A batch of the replay buffer, drawn with the run's generator."""
        return self.buf.sample(self.rng, self.config.batch_size, self.state.s_mean, self.state.s_std)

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


def train(agent, agent_config, config: OnlineConfig, make_env, s_mean=None, s_std=None, evaluate=None,
          progress: bool = True, desc: str | None = None, checkpoint_dir=None, checkpoint_every: int = 0,
          resume: bool = False, prefix=None) -> dict:
    """Run ``config.env_steps`` interactions of ``agent`` (an ``agent.Agent``) configured by ``agent_config`` with
    ``make_env()``; returns the history.

    ``s_mean``, ``s_std`` (S,) fix the state normalisation (None: identity). ``evaluate(act_fn) -> dict``
    (optional) is called every ``config.eval_every`` environment steps with the deterministic policy on raw
    states. History: ``{"config", "state" (the agent's TrainState), "agent" (its ``agent.Agent``, for act and
    quantiles), "log": [{step, losses}], "episodes": [{"env_step", "return", "length", "risky"}],
    "evals": [{"env_step", metrics}]}``. With ``checkpoint_dir`` the run (agent, replay buffer, environment and
    loop) is saved every ``checkpoint_every`` environment steps, at the end and on Ctrl-C (between steps), and
    ``resume=True`` continues it to exactly the parameters of an uninterrupted run; the environment must have
    ``get_state`` / ``set_state`` (the car has). ``prefix(rng) -> (action (A,), steps)``: see the module docstring.
    ``desc``: the progress line's name (default the algorithm's). A NaN or inf raises a ``DivergenceError``.
    """
    run = Run(agent, agent_config, config, make_env, s_mean, s_std, evaluate=evaluate, name=desc,
              checkpoint_dir=checkpoint_dir, checkpoint_every=checkpoint_every, resume=resume, prefix=prefix)
    return run.train(progress)


def act_fn(history: dict):
    """The trained deterministic policy of a history, on raw states (n, S) -> (n, A)."""
    return lambda s: history["agent"].act(history["state"], s)


def quantile_fn(history: dict):
    """The trained critic's quantile function on raw states: (s (B,S), a (B,A), tau (B,N)) -> (B,N), reward units."""
    return lambda s, a, tau: history["agent"].quantiles(history["state"], s, a, tau)
