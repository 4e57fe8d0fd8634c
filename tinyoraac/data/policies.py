"""The behaviour policies ARS trains (ars.py) and their ``.npz`` files: linear or a one-hidden-layer MLP.

Both act on the running-normalised state z = (s − μ) / σ:

    linear:  a = clip(M z, −1, 1)                              M (A, S)
    MLP:     a = clip(W₂ tanh(W₁ z + b₁) + b₂, −1, 1)          θ = [W₁ (H,S), b₁ (H), W₂ (A,H), b₂ (A)] flat

ARS perturbs the parameters as one array: M itself for the linear policy, the flat vector θ for the MLP
(``hidden`` = H > 0). ``forward(params, z, hidden)`` is the one function computing an action from them.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..utils import TinyOraacError, atomic_write

POLICY_DIR = Path(__file__).parents[1] / "policies"


def mlp_size(S: int, A: int, hidden: int) -> int:
    return hidden * S + hidden + A * hidden + A


def mlp_unpack(theta: np.ndarray, S: int, hidden: int):
    """``(W1, b1, W2, b2)`` views of the flat vector ``theta`` (A is implied by its length)."""
    A = (theta.size - hidden * S - hidden) // (hidden + 1)
    if theta.size != mlp_size(S, A, hidden):
        raise TinyOraacError(f"an MLP parameter vector of length {theta.size} fits no S={S}, H={hidden} network")
    i = np.cumsum([hidden * S, hidden, A * hidden])
    W1, b1, W2, b2 = np.split(theta, i)
    return W1.reshape(hidden, S), b1, W2.reshape(A, hidden), b2


def init_params(S: int, A: int, hidden: int, rng: np.random.Generator) -> np.ndarray:
    """ARS's starting point: zero actions. The MLP's first layer is random (N(0, 1/S)), so that perturbing the
    output layer changes the action at first order; its output layer and biases are zero."""
    if hidden == 0:
        return np.zeros((A, S))
    theta = np.zeros(mlp_size(S, A, hidden))
    theta[:hidden * S] = rng.standard_normal(hidden * S) / np.sqrt(S)
    return theta


def forward(params: np.ndarray, z: np.ndarray, hidden: int = 0) -> np.ndarray:
    """Action(s) for normalised state(s) ``z`` (S,) or (B, S)."""
    if hidden == 0:
        return np.clip(z @ params.T, -1.0, 1.0)
    W1, b1, W2, b2 = mlp_unpack(params, z.shape[-1], hidden)
    return np.clip(np.tanh(z @ W1.T + b1) @ W2.T + b2, -1.0, 1.0)


@dataclass
class LinearPolicy:
    """``a = clip(M (s − mean) / std, −1, 1)``; ``metadata`` is a json-able dict (env, return, steps, seed...)."""
    M: np.ndarray        # (A, S)
    mean: np.ndarray     # (S,)
    std: np.ndarray      # (S,)
    metadata: dict
    hidden = 0

    @property
    def params(self) -> np.ndarray:
        return self.M

    @property
    def speed_range(self):
        """[lo, hi] of a speed-knob policy (it takes a target speed v* as an extra input), else None."""
        return self.metadata.get("speed_range")

    def act(self, obs: np.ndarray, speed=None) -> np.ndarray:
        """Action(s) for observation(s) ``obs`` (S,) or (B, S); a speed-knob policy also needs ``speed`` v*
        (a number, or one per row)."""
        x = np.asarray(obs, np.float64)
        if self.speed_range is not None:
            if speed is None:
                raise TinyOraacError(f"this policy takes a target speed in {self.speed_range}: act(obs, speed=v)")
            x = np.concatenate([x, np.broadcast_to(np.asarray(speed, np.float64)[..., None], x.shape[:-1] + (1,))], -1)
        return forward(self.params, (x - self.mean) / self.std, self.hidden)

    def _arrays(self) -> dict:
        return {"M": self.M}

    def save(self, path) -> Path:
        meta = np.array(json.dumps(self.metadata, sort_keys=True))
        arrays = {**self._arrays(), "mean": self.mean, "std": self.std, "metadata": meta}
        path = atomic_write(path, lambda tmp: np.savez(tmp, **arrays), suffix=".npz")
        path.chmod(0o644)  # shipped with the package: readable by everyone
        return path


@dataclass
class MLPPolicy(LinearPolicy):
    """``a = clip(W₂ tanh(W₁ (s − mean) / std + b₁) + b₂, −1, 1)`` with θ = [W₁, b₁, W₂, b₂] flat."""
    hidden: int = 32     # M holds the flat θ; ``params`` (inherited) returns it

    def _arrays(self) -> dict:
        return {"theta": self.M, "hidden": np.array(self.hidden)}


def make_policy(params, mean, std, metadata: dict, hidden: int = 0) -> LinearPolicy:
    return MLPPolicy(params, mean, std, metadata, hidden) if hidden else LinearPolicy(params, mean, std, metadata)


def load_policy(name_or_path) -> LinearPolicy:
    """A shipped policy by name (``"hopper-expert"``) or any policy ``.npz`` path (linear or MLP)."""
    path = Path(name_or_path)
    if path.suffix != ".npz":   # a shipped name (which may hold a dot: "hopper-cap0.8")
        path = POLICY_DIR / f"{name_or_path}.npz"
    if not path.exists():
        shipped = sorted(p.stem for p in POLICY_DIR.glob("*.npz"))
        raise TinyOraacError(f"no behaviour policy {name_or_path!r} ({path}); shipped: {shipped}. "
                             f"Train one with `python -m tinyoraac.behavior train ENV`.")
    with np.load(path) as f:
        meta = json.loads(str(f["metadata"]))
        if "theta" in f:
            return MLPPolicy(f["theta"], f["mean"], f["std"], meta, int(f["hidden"]))
        return LinearPolicy(f["M"], f["mean"], f["std"], meta)
