"""Readers for real D4RL and Minari files, relabelled with the paper's stochastic reward (Section 4.2).

Both return a dataset in the schema of ``tinyoraac.data`` (``schema.py``) (``rewards`` = one stochastic realization,
``rewards_bar`` = the file's reward, ``risky``) and pass it through ``validate``. h5py is an optional
extra (``pip install tinyoraac[hdf5]``), imported only here and only when a reader is called.

- D4RL: one HDF5 file with top-level datasets ``observations`` (T, S), ``actions`` (T, A), ``rewards`` (T,),
  ``next_observations`` (T, S), ``terminals`` (T,), ``timeouts`` (T,), optionally ``infos/qpos``, ``infos/qvel``.
- Minari: a dataset folder holding ``data/main_data.hdf5`` (or that file itself), one group per episode
  ``episode_{i}`` with ``observations`` (T+1, S), ``actions`` (T, A), ``rewards``, ``terminations``,
  ``truncations`` (T,).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..envs.mujoco import ENV_IDS, HORIZONS, paper_risk
from ..utils import TinyOraacError, as_generator
from .schema import relabel, validate

# The per-step infos of a tinyoraac Minari export (data/export.py): dataset key -> Minari info key.
STEP_INFOS = {"rewards_bar": "reward_bar", "risky": "risky", "infos/qpos": "qpos", "infos/qvel": "qvel",
              "infos/policy": "policy", "infos/speed": "speed"}
OBS_DIMS = {"halfcheetah": 17, "hopper": 11, "walker2d": 17}
ACT_DIMS = {"halfcheetah": 6, "hopper": 3, "walker2d": 6}


def _h5py():
    try:
        import h5py
    except ImportError as e:
        raise TinyOraacError("reading HDF5 files needs h5py: pip install 'tinyoraac[hdf5]'") from e
    return h5py


def _get(group, key: str, where: str) -> np.ndarray:
    if key not in group:
        raise TinyOraacError(f"{where} has no key {key!r} (has {sorted(group.keys())})")
    return np.asarray(group[key][()])


def _finish(ds: dict, env: str, level: str, threshold, rng, source: str) -> dict:
    """Cast dtypes, check the dims against ``env``, relabel with the stochastic reward, validate."""
    if env not in ENV_IDS:
        raise TinyOraacError(f"unknown env {env!r}; pass env= one of {sorted(ENV_IDS)}")
    for k in ("observations", "next_observations", "actions", "rewards"):
        ds[k] = ds[k].astype(np.float32)
    for k in ("terminals", "timeouts"):
        ds[k] = ds[k].astype(bool)
    S, A = OBS_DIMS[env], ACT_DIMS[env]
    for k, dim in (("observations", S), ("next_observations", S), ("actions", A)):
        if ds[k].ndim != 2 or ds[k].shape[1] != dim:
            raise TinyOraacError(f"{source}: {k!r} has shape {ds[k].shape}, expected (T, {dim}) for {env}")
    risk = paper_risk(env, level)
    if threshold is not None:
        risk = type(risk)(**{**risk.to_dict(), "threshold": float(threshold)})
    ds["metadata"] = {"name": f"{env}-{level}", "env": env, "env_id": ENV_IDS[env], "level": level,
                      "horizon": HORIZONS[env], "source": source, "risk": risk.to_dict(),
                      "threshold_rule": "paper" if threshold is None else "given"}
    validate(ds)  # before relabelling: errors then name the file's own keys
    return validate(relabel(ds, as_generator(rng), risk))


def _exported(meta: str, arrays: dict, env, threshold, source: str) -> dict:
    """A dataset tinyoraac exported (data/export.py), exactly as it was: its own rewards, no relabelling."""
    ds = dict(arrays, metadata=json.loads(meta))
    if env is not None and env != ds["metadata"]["env"]:
        raise TinyOraacError(f"{source} is tinyoraac's {ds['metadata']['name']}, an {ds['metadata']['env']} "
                             f"dataset, not {env}: drop env= or pass env={ds['metadata']['env']!r}")
    if threshold is not None:
        raise TinyOraacError(f"{source} carries its own risk spec and reward realization; for another one use "
                             f"data.relabel(ds, rng, risk)")
    return validate(ds)


def _read_all(group, prefix: str = "") -> dict:
    """Every dataset under an HDF5 group, by its path ("infos/qpos")."""
    out = {}
    for k, v in group.items():
        if hasattr(v, "keys"):
            out.update(_read_all(v, f"{prefix}{k}/"))
        else:
            out[prefix + k] = np.asarray(v[()])
    return out


def load_hdf5(path, env: str | None = None, level: str = "medium", threshold: float | None = None, rng=0) -> dict:
    """Read a D4RL HDF5 file and relabel it with the stochastic reward of ``env`` (threshold: paper's).

    A file tinyoraac exported (``python -m tinyoraac.data export NAME --format d4rl``) comes back exactly as
    exported, whatever ``env`` and ``level``."""
    h5py = _h5py()
    path = Path(path).expanduser()
    if not path.exists():
        raise TinyOraacError(f"no such file: {path}")
    with h5py.File(path, "r") as f:
        if "tinyoraac_metadata" in f.attrs:
            return _exported(f.attrs["tinyoraac_metadata"], _read_all(f), env, threshold, str(path))
        if env is None:
            raise TinyOraacError(f"{path} is not a tinyoraac export: pass env= one of {sorted(ENV_IDS)}")
        ds = {k: _get(f, k, str(path)) for k in ("observations", "actions", "rewards", "next_observations",
                                               "terminals", "timeouts")}
        for k in ("infos/qpos", "infos/qvel"):
            if k in f:
                ds[k] = np.asarray(f[k][()], np.float32)
    return _finish(ds, env, level, threshold, rng, str(path))


def load_minari(folder, env: str | None = None, level: str = "medium", threshold: float | None = None,
                rng=0) -> dict:
    """Read a Minari dataset (folder with ``data/main_data.hdf5``) and relabel it like ``load_hdf5``.

    A dataset tinyoraac exported (its Minari metadata has the key ``tinyoraac``) comes back exactly."""
    h5py = _h5py()
    folder = Path(folder).expanduser()
    candidates = [folder, folder / "main_data.hdf5", folder / "data" / "main_data.hdf5"]
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        raise TinyOraacError(f"no Minari main_data.hdf5 in {folder} (looked at {[str(p) for p in candidates]})")
    meta_file = path.parent / "metadata.json"
    meta = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
    if "tinyoraac" in meta:
        return _exported(meta["tinyoraac"], _minari_episodes(h5py, path, infos=True), env, threshold,
                         str(path.parent.parent))
    if env is None:
        raise TinyOraacError(f"{folder} is not a tinyoraac export: pass env= one of {sorted(ENV_IDS)}")
    return _finish(_minari_episodes(h5py, path), env, level, threshold, rng, str(path))


def _minari_episodes(h5py, path: Path, infos: bool = False) -> dict:
    """The episodes of a Minari ``main_data.hdf5`` concatenated in order as dataset arrays (checked), with the
    per-step infos of a tinyoraac export (``STEP_INFOS``) if ``infos``."""
    parts: dict = {k: [] for k in ("observations", "next_observations", "actions", "rewards", "terminals",
                                   "timeouts")}
    with h5py.File(path, "r") as f:
        names = sorted((k for k in f.keys() if k.startswith("episode_")), key=lambda k: int(k.split("_")[1]))
        if not names:
            raise TinyOraacError(f"{path} holds no 'episode_<i>' groups (has {sorted(f.keys())})")
        for name in names:
            g, where = f[name], f"{path}:{name}"
            obs = _get(g, "observations", where)
            act = _get(g, "actions", where)
            T = len(act)
            if obs.ndim != 2 or len(obs) != T + 1:
                raise TinyOraacError(f"{where}: 'observations' has shape {obs.shape}, expected (T+1, S) "
                                     f"with T = {T} actions")
            parts["observations"].append(obs[:-1])
            parts["next_observations"].append(obs[1:])
            parts["actions"].append(act)
            for src, dst in (("rewards", "rewards"), ("terminations", "terminals"), ("truncations", "timeouts")):
                v = _get(g, src, where).reshape(-1)
                if len(v) != T:
                    raise TinyOraacError(f"{where}: {src!r} has {len(v)} entries, expected T = {T}")
                parts[dst].append(v)
            if infos:                             # a tinyoraac export: its per-step infos, its flags as written
                for k, info in STEP_INFOS.items():
                    if info in g.get("infos", {}):
                        parts.setdefault(k, []).append(np.asarray(g["infos"][info][()]))
            elif not (parts["terminals"][-1][-1] or parts["timeouts"][-1][-1]):
                parts["timeouts"][-1] = parts["timeouts"][-1].astype(bool).copy()
                parts["timeouts"][-1][-1] = True  # an episode's last step ends it, flagged or not
    return {k: np.concatenate(v) for k, v in parts.items()}
