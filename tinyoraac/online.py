"""The off-policy setting of Section 5.1 ("without the offline layer"): an online loop shared by three agents.

    RAAC  IQN critic, actor maximising CVaR_0.1 of Z (any distortion), no VAE     oraac.Config.preset(algo="raac")
    D4PG  RAAC with the neutral distortion: IQN critic, mean actor                   (Barth-Maron et al. 2018)
    WCPG  Gaussian critic (mean and second moment), actor on the Gaussian CVaR_0.1  wcpg.Config.preset(algo="wcpg")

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
  (``tinyoraac.car.RECIPE``, explained in ``docs/car.md``).

``train(config, make_env) -> history`` is the whole experiment for one agent and one seed; all randomness
comes from ``np.random.default_rng(config.seed)``, so the same seed gives the same numbers.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from . import checkpoint, oraac, wcpg
from .nn import F32, check_finite
from .replay import BUFFER_FIELDS, ReplayBuffer
from .utils import DivergenceError, Progress, TinyOraacError, TrainingInterrupted, interrupt_between_steps

# name -> (agent module, config class, preset algo)
ALGOS = {"raac": (oraac, oraac.Config, "raac"), "d4pg": (oraac, oraac.Config, "raac"),
         "wcpg": (wcpg, wcpg.Config, "wcpg")}


@dataclass
class OnlineConfig:
    """One online run. Defaults are the car's (Appendix "Architectures": embeddings 64, actor 64-64)."""
    algo: str = "raac"                  # agent: "raac", "d4pg" or "wcpg"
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
        if self.algo not in ALGOS:
            raise TinyOraacError(f"unknown algorithm {self.algo!r}; choose one of {sorted(ALGOS)}")
        if self.warmup_mode not in ("constant", "uniform", "prefix"):
            raise TinyOraacError(f"warmup_mode must be 'constant', 'uniform' or 'prefix', got {self.warmup_mode!r}")
        if self.n_step < 1 or self.explore_len < 0 or self.prefix_steps < 0 or not 0 <= self.prefix_prob <= 1:
            raise TinyOraacError(f"need n_step ≥ 1, explore_len ≥ 0, prefix_steps ≥ 0 and 0 ≤ prefix_prob ≤ 1, got "
                                 f"n_step={self.n_step}, explore_len={self.explore_len}, "
                                 f"prefix_steps={self.prefix_steps}, prefix_prob={self.prefix_prob}")
        if not 0 <= self.warmup < self.env_steps:
            raise TinyOraacError(f"need 0 ≤ warmup < env_steps, got warmup={self.warmup}, "
                                 f"env_steps={self.env_steps}")
        if self.batch_size > self.buffer_size:
            raise TinyOraacError("batch_size cannot exceed buffer_size")

    def agent_config(self):
        """The agent's own Config (oraac.Config for RAAC/D4PG, wcpg.Config for WCPG)."""
        _, cls, preset = ALGOS[self.algo]
        kw = dict(seed=self.seed, gamma=self.gamma, mu=self.mu, reward_scale=self.reward_scale,
                  batch_size=self.batch_size, n_quantiles=self.n_quantiles, n_target_quantiles=self.n_quantiles,
                  actor_every=self.actor_every,
                  n_actor_quantiles=self.n_actor_quantiles, kappa=self.kappa, critic_width=self.critic_width,
                  actor_hidden=tuple(self.actor_hidden), lr_actor=self.lr_actor, lr_critic=self.lr_critic,
                  normalize_states=False)
        if self.algo in ("raac", "d4pg"):
            kw["critic_merge"] = self.critic_merge
        if self.algo == "raac":
            kw["distortion"] = self.distortion
        elif self.algo == "d4pg":
            kw["distortion"] = "neutral"
        else:
            kw["alpha"] = self.alpha
        return cls.preset("cpu", preset, **kw)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["distortion"] = getattr(self.distortion, "spec", self.distortion if isinstance(self.distortion, str)
                                  else getattr(self.distortion, "__name__", "custom"))
        return d


def _save(folder, state, rng, env, buf, loop: dict, history: dict) -> None:
    """The whole online run at an environment step: agent, replay buffer, env, loop variables, history."""
    tree = {**checkpoint.agent_tree(state), "buffer": {k: getattr(buf, k) for k in BUFFER_FIELDS},
            "obs": loop["obs"], "held": loop["held"]}
    meta = {"config": history["config"], "step": state.step, "rng": rng.bit_generator.state,
            "env": env.get_state(), "buffer": [buf.n, buf.i], "history": {k: history[k] for k in
                                                                          ("log", "episodes", "evals")},
            "loop": {k: loop[k] for k in ("t", "ep_return", "ep_len", "ep_risky", "plen")}}
    checkpoint.save_raw(folder, tree, meta)


def _load(folder, state, rng, env, buf, history: dict) -> dict:
    tree, meta = checkpoint.load_raw(folder)
    if meta["config"] != checkpoint.jsonable(history["config"]):
        raise checkpoint.CheckpointMismatch(f"{folder} holds an online run with other settings")
    checkpoint.restore_agent(state, tree, meta["step"])
    for k in BUFFER_FIELDS:
        getattr(buf, k)[...] = tree["buffer"][k]
    buf.n, buf.i = meta["buffer"]
    rng.bit_generator.state = meta["rng"]
    env.set_state(meta["env"])
    history.update(meta["history"])
    return {**meta["loop"], "obs": tree["obs"], "held": tree["held"]}


def train(config: OnlineConfig, make_env, s_mean=None, s_std=None, evaluate=None, progress: bool = True,
          desc: str | None = None, checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False,
          prefix=None) -> dict:
    """Run ``config.env_steps`` interactions with ``make_env()``; returns the history.

    ``s_mean``, ``s_std`` (S,) fix the state normalisation (None: identity). ``evaluate(act_fn) -> dict``
    (optional) is called every ``config.eval_every`` environment steps with the deterministic policy on raw
    states. History: ``{"config", "state" (the agent's TrainState), "module" (oraac or wcpg, for act and
    quantiles), "log": [{step, losses}], "episodes": [{"env_step", "return", "length", "risky"}],
    "evals": [{"env_step", metrics}]}``. With ``checkpoint_dir`` the run (agent, replay buffer, environment and
    loop) is saved every ``checkpoint_every`` environment steps, at the end and on Ctrl-C (between steps), and
    ``resume=True`` continues it to exactly the parameters of an uninterrupted run; the environment must have
    ``get_state`` / ``set_state`` (the car has). ``prefix(rng) -> (action (A,), steps)`` draws the exploratory
    prefix of ``warmup_mode="prefix"`` (None: a uniform action in the warm-up range for U{0..prefix_steps} steps).
    ``tinyoraac.population.train`` runs several seeds of one agent this way with one update for all of them.
    """
    module = ALGOS[config.algo][0]
    # np.errstate: autograd's tanh gradient 1/cosh² overflows to 1/inf = 0 for a saturated actor; that is the
    # correct limit, so the warning is silenced rather than shown to every user.
    with np.errstate(over="ignore"), interrupt_between_steps() as ctrl_c:
        run = steps(config, make_env, s_mean, s_std, evaluate, progress, desc, checkpoint_dir, checkpoint_every,
                    resume, prefix, ctrl_c)
        try:
            request = next(run)
            while True:                       # request = (state, batch, rng): one update is due
                try:
                    _, metrics = module.update(*request)
                except FloatingPointError as e:
                    request = run.throw(e)    # the loop turns it into a DivergenceError naming the checkpoint
                else:
                    request = run.send(metrics)
        except StopIteration as done:
            return done.value


def steps(config: OnlineConfig, make_env, s_mean=None, s_std=None, evaluate=None, progress: bool = True,
          desc: str | None = None, checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False,
          prefix=None, ctrl_c=None):
    """The loop of ``train`` as a generator that leaves the updates to its caller: whenever an update is due it
    yields ``(state, batch, rng)`` and takes the update's metrics back (``send``; a ``FloatingPointError``
    comes back with ``throw``); it returns the history. ``ctrl_c.requested`` (from
    ``utils.interrupt_between_steps``) stops it between environment steps with a checkpoint."""
    ctrl_c = ctrl_c or SimpleNamespace(requested=False)
    module = ALGOS[config.algo][0]
    rng = np.random.default_rng(config.seed)
    env = make_env()
    S, A = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = env.action_space.low.astype(F32), env.action_space.high.astype(F32)     # (A,)
    state = module.init(config.agent_config(), S, A, low, high, rng, s_mean, s_std)
    if config.actor_zero_init:  # a ≡ centre (the car coasts): see the module docstring
        for net in (state.params["actor"], state.targets["actor"]):
            net[-1]["W"][...], net[-1]["b"][...] = 0.0, 0.0
    buf = ReplayBuffer(S, A, config.buffer_size, config.n_step, config.gamma)
    w_low = low if config.warmup_low is None else np.full(A, config.warmup_low, F32)
    w_high = high if config.warmup_high is None else np.full(A, config.warmup_high, F32)
    if prefix is None:
        def prefix(g):
            return g.uniform(w_low, w_high).astype(F32), int(g.integers(0, config.prefix_steps + 1))

    def new_episode(t: int) -> tuple:
        """(held action, prefix length) of an episode starting at step t (length 0: no prefix)."""
        held = rng.uniform(w_low, w_high).astype(F32)                  # (A,) the warm-up action of this episode
        if config.warmup_mode == "prefix" and (t < config.warmup or rng.random() < config.prefix_prob):
            a, k = prefix(rng)
            return np.asarray(a, F32).reshape(A), int(k)
        return held, 0

    history = {"config": config.to_dict(), "state": state, "module": module, "log": [], "episodes": [],
               "evals": []}

    start = config.warmup if config.learning_starts is None else config.learning_starts
    if start < config.batch_size:
        raise TinyOraacError(f"updates start at step {start}, before the buffer holds one batch "
                             f"({config.batch_size}); raise learning_starts / warmup")
    obs, _ = env.reset(seed=int(rng.integers(2 ** 31)))
    held, plen = new_episode(0)
    ep_return, ep_len, ep_risky, t0 = 0.0, 0, 0, 0
    if resume and checkpoint.exists(checkpoint_dir):
        loop = _load(checkpoint_dir, state, rng, env, buf, history)
        t0, obs, held, plen = loop["t"], loop["obs"], loop["held"], loop["plen"]
        ep_return, ep_len, ep_risky = loop["ep_return"], loop["ep_len"], loop["ep_risky"]

    def save(t):
        if checkpoint_dir is not None:
            _save(checkpoint_dir, state, rng, env, buf, dict(t=t, obs=obs, held=held, plen=plen, ep_len=ep_len,
                                                             ep_return=ep_return, ep_risky=ep_risky), history)
    with Progress(config.env_steps, desc or config.algo.upper(), enabled=progress) as bar:
        bar.update(t0)
        for t in range(t0, config.env_steps):
            if t > t0 and checkpoint_every and t % checkpoint_every == 0 or ctrl_c.requested:
                save(t)
            if ctrl_c.requested:
                raise TrainingInterrupted(t, checkpoint_dir)
            if config.warmup_mode == "prefix":
                agent = ep_len >= plen
                a = module.act(state, obs) if agent else held
            elif t < config.warmup:
                agent = False
                a = held if config.warmup_mode == "constant" else rng.uniform(w_low, w_high).astype(F32)
            else:
                agent, a = True, module.act(state, obs)             # (A,) deterministic policy
            a = np.clip(a + config.noise * rng.standard_normal(A), low, high).astype(F32)
            obs2, r, terminated, truncated, info = env.step(a)
            truncated = truncated or bool(config.explore_len and ep_len + 1 >= plen + config.explore_len)
            buf.add(obs, a, r, obs2, float(terminated), agent, terminated or truncated)
            obs = obs2
            ep_return, ep_len, ep_risky = ep_return + r, ep_len + 1, ep_risky + bool(info.get("risky", False))
            if t >= start:
                state.opts["actor"].lr = 0.0 if state.step < config.actor_delay else config.lr_actor
                for _ in range(config.updates_per_step):
                    try:
                        m = yield state, buf.sample(rng, config.batch_size, state.s_mean, state.s_std), rng
                    except FloatingPointError as e:
                        where = checkpoint_dir if checkpoint.exists(checkpoint_dir) else "none saved"
                        raise DivergenceError(f"training diverged: {e}. Last good checkpoint: {where}") from None
                    if state.step % config.log_every == 0:
                        history["log"].append({"step": state.step, **m})
                bar.update(1, ret=history["episodes"][-1]["return"] if history["episodes"] else 0.0,
                           **{k: v for k, v in m.items() if k.endswith("loss")})
            else:
                bar.update(1)
            if evaluate is not None and config.eval_every and (t + 1) % config.eval_every == 0:
                history["evals"].append({"env_step": t + 1, **evaluate(lambda s: module.act(state, s))})
            if terminated or truncated:
                history["episodes"].append({"env_step": t + 1, "return": ep_return, "length": ep_len,
                                            "risky": ep_risky})
                obs, _ = env.reset(seed=int(rng.integers(2 ** 31)))
                held, plen = new_episode(t + 1)
                ep_return, ep_len, ep_risky = 0.0, 0, 0
    check_finite(state.params, f"{config.algo} parameters after {state.step} updates")
    if checkpoint_dir is not None and t0 < config.env_steps:
        save(config.env_steps)
    return history


def act_fn(history: dict):
    """The trained deterministic policy of a history, on raw states (n, S) -> (n, A)."""
    return lambda s: history["module"].act(history["state"], s)


def quantile_fn(history: dict):
    """The trained critic's quantile function on raw states: (s (B,S), a (B,A), tau (B,N)) -> (B,N), reward units."""
    return lambda s, a, tau: history["module"].quantiles(history["state"], s, a, tau)
