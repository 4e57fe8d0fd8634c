"""The paper's stochastic-reward MuJoCo tasks (Section 4.2) as gymnasium wrappers, and the one penalty function.

    R = r̄ − c · 1{x > x̄} · B_p        (the paper's form, Section 4.2's rewards; B_p a Bernoulli(p) draw)

The paper's risk variables x are the forward velocity v = qvel[0] for HalfCheetah and the torso pitch |θ| =
|qpos[2]| for Hopper and Walker2d, with p = 0.1. Two designs use that form (docs/datasets.md, "The risk design"):

  * Table 1's datasets (``MAIN_DATASETS``, e.g. ``hopper-medium``): the forward velocity for all three envs,
    with c, p and v̄ chosen so that a risky step pays on average but costs in the tail (the pitch gives no lever
    on our Hopper and Walker2d gaits: a faster gait is not a more tilted one);
  * the paper's penalties (``PAPER_DATASETS``, e.g. ``hopper-medium-paper``): the first session's data, kept
    with the paper's c, p and x̄ (a calibrated x̄ where the paper's leaves the data all on one side).

r̄ is gymnasium's ``*-v5`` reward. Episodes last 200 steps (HalfCheetah) or 500 steps (Hopper, Walker2d);
falling ends Hopper/Walker2d episodes exactly as in gymnasium.

**Convention.** The risk event of a transition (s, a, s') is judged on s' = ``next_obs``, the state the step
reached: the penalty is for *being* too fast or too tilted after acting, so the last transition of an episode
that ends by falling is risky. ``penalty(spec, obs, action, next_obs, u)`` is the only code that computes it;
the online wrapper (``StochasticReward``) and the offline relabelling (``tinyoraac.data.relabel``) both call it
with one uniform draw u per transition, taken in order from a ``np.random.Generator`` (B = 1{u < prob}), so the
same generator gives the same rewards online and offline.

``DATASETS`` maps each dataset name to its env id, horizon, risk spec and behaviour policies.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import sys

import gymnasium as gym
import mujoco
import numpy as np

from ..utils import TinyOraacError

ENV_IDS = {"halfcheetah": "HalfCheetah-v5", "hopper": "Hopper-v5", "walker2d": "Walker2d-v5"}
HORIZONS = {"halfcheetah": 200, "hopper": 500, "walker2d": 500}
# Where the risk variable sits in the v5 observation (checked against qpos / qvel in
# tests/components/test_mujoco_env.py).
# obs = [qpos[1:], qvel]: the forward velocity qvel[0] follows the nq − 1 positions; the pitch is qpos[2].
VELOCITY_INDEX = {"halfcheetah": 8, "hopper": 5, "walker2d": 8}
PITCH_INDEX = 1      # Hopper, Walker2d: obs[1] = qpos[2], the torso pitch
RISK_STREAM = 7      # generator of the wrapper's Bernoulli draws: default_rng([reset seed, RISK_STREAM])


def _mujoco_warning(message: str) -> None:
    """MuJoCo's warnings go to stderr, except the one every v5 XML triggers (a deprecated ``settotalmass``
    attribute, harmless), which MuJoCo would otherwise print, and append to ./MUJOCO_LOG.TXT, per env made."""
    if "settotalmass" not in message:
        print(f"MuJoCo warning: {message}", file=sys.stderr)


mujoco.set_mju_user_warning(_mujoco_warning)


@dataclass(frozen=True)
class RiskSpec:
    """Risk event 1{x > threshold} (or 1{|x| > threshold} if ``two_sided``) on x = next_obs[index]."""
    index: int              # position of the risk variable in the observation
    threshold: float        # v̄ or θ̄
    penalty: float          # subtracted when the event happens and the Bernoulli fires (70, 30 or 50)
    prob: float = 0.1       # Bernoulli probability
    two_sided: bool = False  # |x| (pitch) rather than x (velocity)
    name: str = ""          # "forward velocity" or "pitch", for messages and tables

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RiskSpec":
        return cls(**d)


def paper_risk(env: str, level: str = "medium") -> RiskSpec:
    """The paper's reward parameters (Section 4.2) for ``env`` and ``level`` ("medium" or "expert")."""
    if env == "halfcheetah":
        return RiskSpec(VELOCITY_INDEX[env], 4.0 if level == "medium" else 10.0, 70.0, name="forward velocity")
    if env == "hopper":
        return RiskSpec(PITCH_INDEX, 0.1, 50.0, two_sided=True, name="pitch")
    if env == "walker2d":
        return RiskSpec(PITCH_INDEX, 0.5, 30.0, two_sided=True, name="pitch")
    raise TinyOraacError(f"unknown env {env!r}; choose one of {sorted(ENV_IDS)}")


def risk_variable(spec: RiskSpec, obs) -> np.ndarray:
    """The risk variable x of observation(s) ``obs`` (..., S): velocity or |pitch|."""
    x = np.asarray(obs)[..., spec.index]
    return np.abs(x) if spec.two_sided else x


def penalty(spec: RiskSpec, obs, action, next_obs, u) -> tuple[np.ndarray, np.ndarray]:
    """Penalty and risk flag of transition(s) (obs, action, next_obs): the one definition of the paper's reward.

    ``u`` are uniform draws in [0, 1), one per transition (shape (...,)). Returns ``(pen, risky)`` with
    risky = 1{risk event on next_obs} and pen = spec.penalty · risky · 1{u < spec.prob}; the stochastic
    reward is r̄ − pen. ``obs`` and ``action`` are part of the contract (R_t(s, a) in the paper) though the
    paper's events depend on next_obs only.
    """
    del obs, action  # the event is judged on the state reached (module docstring)
    risky = risk_variable(spec, next_obs) > spec.threshold
    fired = np.asarray(u) < spec.prob
    return spec.penalty * (risky & fired).astype(np.float64), risky


class StochasticReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """``reward = r̄ − penalty``; ``info["risky"]`` (bool), ``info["penalty"]`` (float), ``info["reward_bar"]``.

    The Bernoulli draws come from ``default_rng([seed, RISK_STREAM])``, re-created whenever ``reset`` is
    given a seed (the first reset uses the ``seed`` given at construction, if any), and continue across
    unseeded resets, one draw per step. ``risk`` is a RiskSpec or its ``to_dict()``; the wrapper records it as
    plain data, so ``env.spec`` rebuilds the stochastic env (``gym.make(env.spec)``, Minari's
    ``recover_environment``).
    """

    def __init__(self, env: gym.Env, risk: RiskSpec | dict, seed: int | None = None):
        risk = risk if isinstance(risk, RiskSpec) else RiskSpec.from_dict(risk)
        gym.utils.RecordConstructorArgs.__init__(self, risk=risk.to_dict(), seed=seed)
        gym.Wrapper.__init__(self, env)
        self.risk = risk
        self._pending_seed = seed
        self._risk_rng: np.random.Generator | None = None
        self._obs = None

    def reset(self, *, seed: int | None = None, options=None):
        if seed is None and self._pending_seed is not None:
            seed = self._pending_seed
        self._pending_seed = None
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._risk_rng = np.random.default_rng([seed, RISK_STREAM])
        elif self._risk_rng is None:  # never seeded: derive the stream from the env's own seeded generator
            self._risk_rng = np.random.default_rng(self.env.np_random.integers(2**63))
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise TinyOraacError("call reset() before step()")
        next_obs, r_bar, terminated, truncated, info = self.env.step(action)
        pen, risky = penalty(self.risk, self._obs, action, next_obs, self._risk_rng.random())
        self._obs = next_obs
        info = dict(info, risky=bool(risky), penalty=float(pen), reward_bar=float(r_bar))
        return next_obs, float(r_bar - pen), terminated, truncated, info


# ---------------------------------------------------------------------------------------------------------------
# The registry: dataset name → env id, horizon, risk spec
# ---------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DatasetSpec:
    name: str            # e.g. "hopper-medium"
    env: str             # hopper | walker2d | halfcheetah
    level: str           # medium | expert
    env_id: str          # gymnasium id
    horizon: int         # steps per episode
    risk: RiskSpec       # reward parameters used for this dataset
    threshold_rule: str  # how the reward parameters were chosen (docs/datasets.md)
    policies: tuple      # ((policy name, share of the episodes), ...): the behaviour, in tinyoraac/policies/
    switch: float = 0.0  # per-step probability of a change: to the other gait, or a new target speed (0: never)
    speeds: tuple = ()   # (lo, hi): the target speeds v* a speed-knob policy is driven at (uniform; () for none)

    @property
    def reference(self) -> tuple:
        """The safer and the riskier behaviour the data contain, ((policy, v* or None), ...): the two gaits of a
        mixture, or the knob policy at its lowest and highest target speed; () for one plain policy."""
        if self.speeds:
            return tuple((self.policies[0][0], v) for v in self.speeds)
        return tuple((p, None) for p, _ in self.policies) if len(self.policies) == 2 else ()


def _paper(env: str, level: str, threshold: float | None = None, rule: str = "paper") -> DatasetSpec:
    """The first datasets: one ARS policy, the paper's penalty (thresholds calibrated where the paper's is empty)."""
    risk = paper_risk(env, level)
    if threshold is not None:
        risk = RiskSpec(**{**risk.to_dict(), "threshold": threshold})
    return DatasetSpec(f"{env}-{level}-paper", env, level, ENV_IDS[env], HORIZONS[env], risk, rule,
                       ((f"{env}-{level}", 1.0),))


def _tradeoff(env: str, level: str, cautious: str, bold: str, threshold: float, penalty: float, prob: float,
              switch: float = 0.02, rule: str = "design") -> DatasetSpec:
    """A cautious and a bold gait (policy names), each episode starting with either and handing over to the
    other with probability ``switch`` per step; R = r̄ − penalty · 1{v > threshold} · B_prob on the forward
    velocity v, chosen so that the bold gait's risky steps pay on average and cost in the tail."""
    risk = RiskSpec(VELOCITY_INDEX[env], threshold, penalty, prob, name="forward velocity")
    return DatasetSpec(f"{env}-{level}", env, level, ENV_IDS[env], HORIZONS[env], risk, rule,
                       ((cautious, 0.5), (bold, 0.5)), switch=switch)


def _knob(env: str, level: str, policy: str, speeds: tuple, threshold: float, penalty: float, prob: float,
          switch: float = 0.01, rule: str = "design") -> DatasetSpec:
    """A speed-knob policy driven at target speeds v* drawn uniformly in ``speeds``, a new one with probability
    ``switch`` per step; the same reward form as ``_tradeoff``."""
    risk = RiskSpec(VELOCITY_INDEX[env], threshold, penalty, prob, name="forward velocity")
    return DatasetSpec(f"{env}-{level}", env, level, ENV_IDS[env], HORIZONS[env], risk, rule, ((policy, 1.0),),
                       switch=switch, speeds=tuple(speeds))


# Table 1's datasets (docs/datasets.md, "The risk design"): penalties that make a trade-off between the gaits.
MAIN_DATASETS = {s.name: s for s in [
    _tradeoff("halfcheetah", "medium", "halfcheetah-cap1", "halfcheetah-cap3", 3.0, 75.0, 0.02),
    _tradeoff("halfcheetah", "expert", "halfcheetah-cap3", "halfcheetah-expert", 5.0, 75.0, 0.03),
    _knob("hopper", "medium", "hopper-knob", (0.8, 2.4), 1.6, 28.0, 0.02),
    _knob("hopper", "expert", "hopper-knob", (1.6, 2.4), 1.6, 23.0, 0.02),
    _knob("walker2d", "medium", "walker2d-knob", (1.4, 2.6), 2.0, 34.0, 0.02),
    _knob("walker2d", "expert", "walker2d-knob", (1.4, 2.6), 1.8, 65.0, 0.01),   # medium's behaviour (docs)
]}
# The paper's penalties on the first session's data. Thresholds: the paper's where it puts 25–90 % of the data in
# the risky region, else the median of the risk variable over the data's next_observations
# (``data.stats.calibrate_threshold``; `python -m tinyoraac.data calibrate paper`).
PAPER_DATASETS = {s.name: s for s in [
    _paper("halfcheetah", "medium"),                                        # v > 4: 29 % risky
    _paper("halfcheetah", "expert", 5.7, "median (paper's v̄ = 10: 0 % risky)"),
    _paper("hopper", "medium", 0.03, "median (paper's θ̄ = 0.1: 2 % risky)"),
    _paper("hopper", "expert"),                                             # |θ| > 0.1: 67 % risky
    _paper("walker2d", "medium", 0.15, "median (paper's θ̄ = 0.5: 12 % risky)"),
    _paper("walker2d", "expert", 0.21, "median (paper's θ̄ = 0.5: 6 % risky)"),
]}
DATASETS = {**MAIN_DATASETS, **PAPER_DATASETS}


def dataset_spec(name: str) -> DatasetSpec:
    """The registry entry of a dataset name, with a clear error listing the names."""
    if name not in DATASETS:
        raise TinyOraacError(f"unknown dataset {name!r}; choose one of {sorted(DATASETS)}")
    return DATASETS[name]


def make_env(name: str, risk: RiskSpec | None = None, seed: int | None = None,
             horizon: int | None = None) -> StochasticReward:
    """The stochastic-reward env for ``name`` ("hopper", or a dataset name such as "hopper-medium").

    ``risk`` defaults to the dataset's spec (or the paper's medium spec for a bare env name); ``horizon`` to
    200 / 500 steps (gymnasium's TimeLimit sets ``truncated``); ``seed`` seeds the first ``reset``.
    """
    if name in DATASETS:
        spec = DATASETS[name]
        env, risk = spec.env, risk or spec.risk
    elif name in ENV_IDS:
        env, risk = name, risk or paper_risk(name)
    else:
        raise TinyOraacError(f"unknown env {name!r}; choose one of {sorted(ENV_IDS)} or {sorted(DATASETS)}")
    base = gym.make(ENV_IDS[env], max_episode_steps=horizon or HORIZONS[env])
    return StochasticReward(base, risk, seed=seed)


# ---------------------------------------------------------------------------------------------------------------
# Gymnasium ids: one per dataset's task (registered when this file is imported; ``import tinyoraac`` sees to it
# as soon as gymnasium is imported, envs/ids.py)
# ---------------------------------------------------------------------------------------------------------------
def task_id(name: str) -> str:
    """The gymnasium id of dataset ``name``'s task: hopper-medium → ``tinyoraac/HopperMediumRisky-v5``."""
    spec = dataset_spec(name)
    base, version = spec.env_id.rsplit("-v", 1)
    words = [base, spec.level.capitalize()] + (["Paper"] if name in PAPER_DATASETS else [])
    return f"tinyoraac/{''.join(words)}Risky-v{version}"


def register() -> None:
    """Register every dataset's task: gymnasium's ``*-v5`` env, ``TimeLimit`` at the horizon, ``StochasticReward``
    with the dataset's risk spec; ``gym.make(task_id(name))`` steps exactly as ``make_env(name)``."""
    for name, spec in DATASETS.items():
        if task_id(name) not in gym.registry:
            base = gym.spec(spec.env_id)
            wrapper = gym.envs.registration.WrapperSpec(
                "StochasticReward", f"{__name__}:StochasticReward", {"risk": spec.risk.to_dict(), "seed": None})
            gym.register(task_id(name), entry_point=base.entry_point, kwargs=dict(base.kwargs),
                         max_episode_steps=spec.horizon, additional_wrappers=(wrapper,))


register()
