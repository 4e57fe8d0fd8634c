"""A dataset's format: its keys, ``validate`` (every loader passes a dataset through it) and ``relabel``.

Keys of a dataset (a dict of arrays, T transitions; validated by ``validate``):
    observations (T, S) f32    actions (T, A) f32        next_observations (T, S) f32
    rewards (T,) f32           the *stochastic* reward R = r̄ − penalty, one realization (D4RL key; train on it)
    rewards_bar (T,) f32       the deterministic gymnasium reward r̄
    risky (T,) bool            1{risk event on next_observations} (envs/mujoco.py, ``penalty``)
    terminals (T,) bool        the episode ended by falling (gymnasium ``terminated``)
    timeouts (T,) bool         the episode was cut: time limit (200 / 500 steps) or, for the very last
                               transition of a made dataset, the dataset size (the only episode cut short)
    infos/qpos, infos/qvel     MuJoCo state *before* the step (made datasets only)
    infos/policy (T,) i8       which behaviour policy acted; infos/speed (T,) f32: its target speed v* (or 0)
    metadata (dict)            policies, switch, speeds, noise, seed, env id, versions, reward parameters, size
``relabel(ds, rng)`` draws a fresh realization of ``rewards`` (and recomputes ``risky``) with the same penalty
function as the online wrapper. Made files are ``.npz`` in ``cache_dir()/datasets/`` with a sidecar ``.json``
holding their sha256; a file whose checksum or generator version is wrong is regenerated with a message.
"""
from __future__ import annotations

import numpy as np

from ..envs.mujoco import RiskSpec, penalty
from ..utils import TinyOraacError, as_generator

FLOAT_KEYS = ("observations", "actions", "next_observations", "rewards")
BOOL_KEYS = ("terminals", "timeouts")
INT_KEYS = ("infos/policy",)   # which behaviour policy of a mixture acted (index into metadata["policies"])


def validate(ds: dict) -> dict:
    """Check keys, dtypes, shapes, NaNs and episode boundaries; raise TinyOraacError naming the key. Returns ds."""
    for k in FLOAT_KEYS + BOOL_KEYS:
        if k not in ds:
            raise TinyOraacError(f"dataset is missing the key {k!r} (has {sorted(ds)})")
    T = len(ds["observations"])
    for k, v in ds.items():
        if k == "metadata":
            continue
        if not isinstance(v, np.ndarray):
            raise TinyOraacError(f"{k!r} must be a NumPy array, got {type(v).__name__}")
        if len(v) != T:
            raise TinyOraacError(f"{k!r} has {len(v)} rows but 'observations' has {T}: same T expected")
        if k in BOOL_KEYS + ("risky",) and v.dtype != bool:
            raise TinyOraacError(f"{k!r} must be bool, got {v.dtype}")
        if k in INT_KEYS and not np.issubdtype(v.dtype, np.integer):
            raise TinyOraacError(f"{k!r} must be an integer array, got {v.dtype}")
        if k not in BOOL_KEYS + ("risky",) + INT_KEYS and v.dtype != np.float32:
            raise TinyOraacError(f"{k!r} must be float32, got {v.dtype}")
        if v.dtype == np.float32 and not np.all(np.isfinite(v)):
            raise TinyOraacError(f"{k!r} has {np.sum(~np.isfinite(v))} NaN/inf values")
    for k, nd in (("observations", 2), ("actions", 2), ("next_observations", 2), ("rewards", 1)):
        if ds[k].ndim != nd:
            raise TinyOraacError(f"{k!r} must have {nd} dimensions, got shape {ds[k].shape}")
    if ds["next_observations"].shape != ds["observations"].shape:
        raise TinyOraacError(f"'next_observations' shape {ds['next_observations'].shape} differs from "
                             f"'observations' {ds['observations'].shape}")
    inside = ~(ds["terminals"] | ds["timeouts"])[:-1]  # transitions t followed by t+1 of the same episode
    bad = np.flatnonzero(inside & np.any(ds["next_observations"][:-1] != ds["observations"][1:], axis=1))
    if bad.size:
        raise TinyOraacError(f"'next_observations'[{bad[0]}] != 'observations'[{bad[0] + 1}] although neither "
                             f"'terminals' nor 'timeouts' is set there ({bad.size} such rows): an episode "
                             f"boundary is missing its flag")
    return ds


def relabel(ds: dict, rng, risk: RiskSpec | None = None) -> dict:
    """A copy of ``ds`` with a fresh stochastic ``rewards`` = ``rewards_bar`` − penalty and recomputed ``risky``.

    One uniform draw per transition, in order, from ``rng`` (as the online wrapper draws one per step), fed to
    ``envs.mujoco.penalty``. ``risk`` defaults to ``ds["metadata"]["risk"]``.
    """
    rng = as_generator(rng)
    if risk is None:
        risk = RiskSpec.from_dict(ds["metadata"]["risk"])
    r_bar = ds.get("rewards_bar", ds["rewards"])
    pen, risky = penalty(risk, ds["observations"], ds["actions"], ds["next_observations"],
                         rng.random(len(r_bar)))
    out = dict(ds, rewards_bar=r_bar.astype(np.float32), risky=risky,
               rewards=(r_bar - pen).astype(np.float32))
    out["metadata"] = dict(ds.get("metadata", {}), risk=risk.to_dict())
    return out

