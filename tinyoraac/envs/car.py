"""The paper's 1-D car with a random speeding fine (Section 4.1, Appendix "Car"), as a gymnasium Env.

State s = (x, v), action a ∈ [−1, 1] (an acceleration), Δt = 0.1, starting at rest at x = 0:

    x_{t+1} = x_t + v_t Δt + ½ a_t Δt²,      v_{t+1} = v_t + a_t Δt
    R_t     = −10 + 370·1{x_{t+1} ≥ x_g} − 25·1{v_t > 1}·B_t,    B_t ~ Bernoulli(0.2),  x_g = 2.5

The paper writes the reward as R_t(s, a) with indicators 1{x_t = x_g} and 1{v_t > 1}; two choices make it
concrete, and they are the ones that reproduce all four columns of Table 2:

* **the speed is tested before the step** (v_t, the state the action is taken in): the fine is for driving
  faster than 1 during step t;
* **the goal is "reached" by the step that ends at x_{t+1} ≥ x_g** (≥, not =, as x = 2.5 exactly has measure
  zero); this step pays the +370 and ends the episode (``terminated``). Otherwise ``truncated`` after 400 steps.

Check by hand, full throttle a ≡ 1: x_t = 0.005 t², v_t = 0.1 t. x_22 = 2.42 < 2.5 ≤ x_23 = 2.645, so the
episode has T = 23 steps. The speed exceeds 1 at v_11 = 1.1, ..., v_23 = 2.3, i.e. in 13 of the 24 visited
states s_0..s_23 ("Risky Steps 13, Total Steps 24" in Table 2, which counts the time points of the trajectory),
of which the 12 states s_11..s_22 are fined. Return = −10·23 + 370 − 25·Bin(12, 0.2): mean 80, CVaR_0.1 = 15.9
(paper: 79.8 and 15.6). Keeping v ≤ 1 instead: 10 steps at full throttle to v = 1, x = 0.5, then 20 steps at
v = 1: T = 30, return 370 − 300 = 70 with no risk at all (the paper's RAAC: 33 (1) steps, 48 (8.3)).

``info``: ``risky`` = 1{v_{t+1} > 1}, the state reached is above the limit (as in ``envs/mujoco.py``, the risk
event of the state reached; summed over an episode it counts the risky time points, 13 above, since s_0 is at
rest); ``penalty`` = the fine actually charged at this step, 25·1{v_t > 1}·B_t (0 or 25).
The Bernoulli draws come from the env's seeded ``self.np_random`` (``reset(seed=...)``).

``render_mode``: ``"rgb_array"`` (a 64 × 256 image: the road from x = −0.5 to 3, the goal line, the car, blue
at v ≤ 1 and red above, and a speed bar with a tick at the limit) or ``"ansi"`` (one line of text); gymnasium's
``gym.make`` adds ``"rgb_array_list"`` and ``"human"`` (a window, with pygame) on top of ``"rgb_array"``.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

DT = 0.1            # Δt
GOAL = 2.5          # x_g
SPEED_LIMIT = 1.0   # the fine applies when v > 1
STEP_REWARD = -10.0     # r_d, the delay cost of every step
GOAL_REWARD = 370.0     # r_f, paid by the step that reaches x ≥ x_g
FINE = 25.0             # r_v, charged with probability FINE_PROB when v_t > 1
FINE_PROB = 0.2         # p of the Bernoulli
MAX_STEPS = 400         # truncation horizon

ENV_ID = "tinyoraac/Car-v0"


def dynamics(x, v, a):
    """One step of the car: (x, v, a) -> (x', v'), elementwise on arrays or floats (a is clipped to [−1, 1])."""
    a = np.clip(a, -1.0, 1.0)
    return x + v * DT + 0.5 * a * DT * DT, v + a * DT


class CarEnv(gym.Env):
    """The car of Section 4.1. Observation (x, v) float32; action (1,) in [−1, 1]. Internal state in float64."""

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": round(1 / DT)}

    def __init__(self, max_steps: int = MAX_STEPS, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise gym.error.UnsupportedMode(f"{ENV_ID} renders {' or '.join(self.metadata['render_modes'])}, not "
                                            f"render_mode={render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.max_steps = int(max_steps)
        self.x = self.v = 0.0
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.v], dtype=np.float32)

    def get_state(self) -> dict:
        """Everything the next step depends on (JSON-able), for checkpoints of the online loop."""
        return {"x": self.x, "v": self.v, "t": self.t, "rng": self.np_random.bit_generator.state}

    def set_state(self, state: dict) -> None:
        self.x, self.v, self.t = float(state["x"]), float(state["v"]), int(state["t"])
        self.np_random.bit_generator.state = state["rng"]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # seeds self.np_random, the source of the Bernoulli fines
        self.x, self.v, self.t = 0.0, 0.0, 0
        return self._obs(), {}

    def step(self, action):
        a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        speeding = self.v > SPEED_LIMIT                                  # tested before the step (v_t)
        fined = speeding and self.np_random.random() < FINE_PROB         # B_t ~ Bernoulli(0.2)
        self.x, self.v = dynamics(self.x, self.v, a)
        self.t += 1
        terminated = self.x >= GOAL                                      # reached: x_{t+1} ≥ x_g
        truncated = (not terminated) and self.t >= self.max_steps
        reward = STEP_REWARD + GOAL_REWARD * terminated - FINE * fined
        info = {"risky": bool(self.v > SPEED_LIMIT), "penalty": FINE * fined, "speeding": bool(speeding)}
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def render(self):
        """The current state as an image (``"rgb_array"``: (64, 256, 3) uint8) or a line of text (``"ansi"``)."""
        if self.render_mode == "ansi":
            cells = 40
            road = ["-"] * cells
            road[min(cells - 1, round((GOAL + 0.5) / 3.5 * (cells - 1)))] = "|"
            road[int(np.clip(round((self.x + 0.5) / 3.5 * (cells - 1)), 0, cells - 1))] = "C"
            fast = "  over the limit" if self.v > SPEED_LIMIT else ""
            return f"t={self.t:3d}  x={self.x:+6.3f}  v={self.v:+6.3f}  [{''.join(road)}]{fast}\n"
        if self.render_mode != "rgb_array":
            return None
        height, width = 64, 256
        px = lambda x: int(np.clip(round((x + 0.5) / 3.5 * (width - 1)), 0, width - 1))   # x ∈ [−0.5, 3]
        img = np.full((height, width, 3), 255, np.uint8)
        img[36:52] = (200, 200, 200)                                     # the road
        img[30:58, px(GOAL)] = (0, 160, 0)                               # the goal line x_g
        c = px(self.x)
        img[38:50, max(0, c - 5):c + 6] = (220, 40, 40) if self.v > SPEED_LIMIT else (40, 80, 220)
        img[8:16, 8:8 + int(np.clip(abs(self.v) / 3.0, 0, 1) * (width - 16))] = (120, 120, 120)   # |v| up to 3
        img[4:20, 8 + (width - 16) // 3] = (0, 0, 0)                     # the speed limit v = 1
        return img


def make(max_steps: int = MAX_STEPS) -> CarEnv:
    """A fresh car (no wrappers: the env truncates itself, and passive checks would only slow rollouts)."""
    return CarEnv(max_steps)


def register() -> None:
    """Register ``tinyoraac/Car-v0`` with gymnasium (done on import; ``gym.make("tinyoraac/Car-v0")``)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=f"{__name__}:CarEnv", max_episode_steps=MAX_STEPS)


register()
