"""Offline datasets for Section 5.2: made locally with the shipped behaviour policies, or read from D4RL/Minari.

D4RL downloads at run time and needs mujoco-py, so ``make("hopper-medium")`` rolls out the dataset's shipped ARS
policies (``envs.mujoco.DATASETS``: one policy, two gaits handing over, or a speed knob at changing target
speeds; ``tinyoraac/policies/``) with Gaussian action noise (``NOISE``) on gymnasium's Hopper-v5.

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

CLI: ``python -m tinyoraac.data {list, make NAME|all|paper, info NAME, table, calibrate}`` (data_cli.py).
"""
from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from . import behavior
from .behavior import POLICY_DIR, load_policy
from .envs.mujoco import RiskSpec, dataset_spec, penalty
from .utils import Progress, TinyOraacError, as_generator, atomic_write, cache_dir, write_json

GENERATOR_VERSION = 2   # bump when the way files are made changes: old files are then regenerated
NOISE = 0.1             # std of the Gaussian noise added to the behaviour action (then clipped to [-1, 1])
DEFAULT_SIZE = 200_000
SHARDS = 2              # episodes are made in 2 independent shards (one seed each), whatever the process count
FLOAT_KEYS = ("observations", "actions", "next_observations", "rewards")
BOOL_KEYS = ("terminals", "timeouts")
INT_KEYS = ("infos/policy",)   # which behaviour policy of a mixture acted (index into metadata["policies"])


# ---------------------------------------------------------------------------------------------------------------
# Validation and relabelling: used by every loader
# ---------------------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------------------
# Making a dataset: roll out the behaviour policy in SHARDS independent shards
# ---------------------------------------------------------------------------------------------------------------
_DONE = None  # shared counter of transitions made, for the progress bar (set in each worker)


def _init_worker(env: str, done) -> None:
    global _DONE
    behavior._init_worker(env)
    _DONE = done


def _shard(args) -> dict:
    """Roll out whole episodes until at least ``size`` transitions (``make`` cuts only the very last one).

    A mixture of behaviour policies (``DatasetSpec.policies``) draws each episode's first policy by its share
    and, with probability ``DatasetSpec.switch`` per step, hands over to another one (drawn by share among the
    others); which one acted is ``infos/policy`` (its index). One policy draws nothing extra (the same files as
    before)."""
    name, size, seed_seq, noise = args
    spec, env = dataset_spec(name), behavior._ENV
    pols = [load_policy(p) for p, _ in spec.policies]
    shares = np.array([w for _, w in spec.policies], np.float64)
    rng = np.random.default_rng(seed_seq)
    S, A, cap = env.observation_space.shape[0], env.action_space.shape[0], size + spec.horizon
    out = {k: np.zeros((cap, S), np.float32) for k in ("observations", "next_observations")}
    out.update(actions=np.zeros((cap, A), np.float32), rewards_bar=np.zeros(cap, np.float32),
               terminals=np.zeros(cap, bool), timeouts=np.zeros(cap, bool),
               **{"infos/qpos": np.zeros((cap, env.model.nq), np.float32),
                  "infos/qvel": np.zeros((cap, env.model.nv), np.float32),
                  "infos/policy": np.zeros(cap, np.int8), "infos/speed": np.zeros(cap, np.float32)})
    t = 0
    while t < size:
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        k = int(rng.choice(len(pols), p=shares / shares.sum())) if len(pols) > 1 else 0
        v_star = rng.uniform(*spec.speeds) if spec.speeds else None
        for step in range(spec.horizon):
            if spec.switch and step and rng.random() < spec.switch:
                if spec.speeds:                                           # a new target speed
                    v_star = rng.uniform(*spec.speeds)
                else:                                                     # hand over to another gait
                    others = np.delete(np.arange(len(pols)), k)
                    k = int(rng.choice(others, p=shares[others] / shares[others].sum()))
            out["infos/qpos"][t], out["infos/qvel"][t] = env.data.qpos, env.data.qvel
            out["infos/policy"][t], out["infos/speed"][t] = k, v_star or 0.0
            a = np.clip(pols[k].act(obs, speed=v_star) + noise * rng.standard_normal(A), -1.0, 1.0)
            next_obs, r, terminated, _, _ = env.step(a)
            out["observations"][t], out["actions"][t], out["next_observations"][t] = obs, a, next_obs
            out["rewards_bar"][t], out["terminals"][t] = r, terminated
            out["timeouts"][t] = not terminated and step + 1 == spec.horizon  # gymnasium's TimeLimit
            t += 1
            if t % 2000 == 0 and _DONE is not None:
                with _DONE.get_lock():
                    _DONE.value += 2000
            if terminated:
                break
            obs = next_obs
    return {k: v[:t] for k, v in out.items()}


def make(name: str, size: int = DEFAULT_SIZE, seed: int = 0, noise: float = NOISE, workers: int = 2,
         verbose: bool = True) -> dict:
    """Generate dataset ``name`` in memory (not saved): ``size`` transitions, deterministic for ``seed``."""
    import gymnasium
    import mujoco
    spec = dataset_spec(name)
    pols = {p: load_policy(p) for p, _ in spec.policies}
    root = np.random.SeedSequence(seed)
    *shard_seeds, reward_seed = root.spawn(SHARDS + 1)
    sizes = [size // SHARDS + (i < size % SHARDS) for i in range(SHARDS)]
    t0 = time.time()
    ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    done = ctx.Value("q", 0)
    with ctx.Pool(min(workers, SHARDS), _init_worker, (spec.env, done)) as pool, \
            Progress(size, f"make {name}", enabled=verbose) as bar:
        result = pool.map_async(_shard, [(name, n, s, noise) for n, s in zip(sizes, shard_seeds)])
        while not result.ready():
            result.wait(0.5)
            bar.update(min(done.value, size) - bar.n)
        parts = result.get()  # in shard order, whatever finished first
        bar.update(size - bar.n)
    ds = {k: np.concatenate([p[k] for p in parts])[:size] for k in parts[0]}
    ds["timeouts"][-1] = not ds["terminals"][-1]  # the last episode is cut by the dataset size
    ds["rewards"] = ds["rewards_bar"]
    ds["metadata"] = {
        "name": name, "env": spec.env, "env_id": spec.env_id, "level": spec.level, "horizon": spec.horizon,
        "size": size, "seed": seed, "noise": noise, "shards": SHARDS, "generator_version": GENERATOR_VERSION,
        "policies": [{"name": p, "share": w, "sha256": _sha256(POLICY_DIR / f"{p}.npz"),
                      **{k: pols[p].metadata.get(k) for k in ("return_mean", "iteration", "env_steps", "seed",
                                                               "command")}} for p, w in spec.policies],
        "switch": spec.switch, "speeds": list(spec.speeds),
        "risk": spec.risk.to_dict(), "threshold_rule": spec.threshold_rule,
        "versions": {"gymnasium": gymnasium.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__},
        "seconds": round(time.time() - t0, 1)}
    ds = relabel(ds, np.random.default_rng(reward_seed))
    ds["metadata"]["stats"] = describe(ds)
    return validate(ds)


# ---------------------------------------------------------------------------------------------------------------
# Files in the cache: atomic .npz + sidecar .json with the sha256
# ---------------------------------------------------------------------------------------------------------------
def dataset_path(name: str, size: int = DEFAULT_SIZE, seed: int = 0, cache=None) -> Path:
    """``{cache}/datasets/{name}.npz`` (``-n{size}-s{seed}`` appended when not the defaults)."""
    folder = Path(cache) if cache else cache_dir() / "datasets"
    tag = "" if (size, seed) == (DEFAULT_SIZE, 0) else f"-n{size}-s{seed}"
    return folder / f"{name}{tag}.npz"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save(ds: dict, path) -> Path:
    """Write ``ds`` atomically as ``.npz`` (metadata as JSON inside) and its sidecar ``.json`` (sha256)."""
    path = Path(path)
    arrays = {k: v for k, v in ds.items() if k != "metadata"}
    meta = json.dumps(ds["metadata"], sort_keys=True)
    atomic_write(path, lambda tmp: np.savez(tmp, metadata=np.array(meta), **arrays), suffix=".npz")
    write_json(path.with_suffix(".json"), {"sha256": _sha256(path), "metadata": ds["metadata"]})
    return path


def read(path) -> dict:
    """Read a saved dataset; TinyOraacError if it is missing, corrupt (checksum) or of an old generator."""
    path = Path(path)
    side = path.with_suffix(".json")
    if not path.exists() or not side.exists():
        raise TinyOraacError(f"{path} or its checksum file {side.name} does not exist")
    try:
        expected = json.loads(side.read_text())["sha256"]
    except (ValueError, KeyError) as e:
        raise TinyOraacError(f"checksum file {side} is unreadable ({e})") from e
    if _sha256(path) != expected:
        raise TinyOraacError(f"{path} is corrupt: its sha256 differs from {side.name}")
    with np.load(path) as f:
        ds = {k: f[k] for k in f.files if k != "metadata"}
        ds["metadata"] = json.loads(str(f["metadata"]))
    if ds["metadata"].get("generator_version") != GENERATOR_VERSION:
        raise TinyOraacError(f"{path} was made by generator version {ds['metadata'].get('generator_version')}, "
                             f"this code is version {GENERATOR_VERSION}")
    return validate(ds)


def load(name: str, size: int = DEFAULT_SIZE, seed: int = 0, cache=None, workers: int = 2,
         verbose: bool = True) -> dict:
    """Dataset ``name`` from the cache, made (and saved) on first use or when the file is bad or outdated."""
    path = dataset_path(name, size, seed, cache)
    if path.exists():
        try:
            ds = read(path)
            spec, m = dataset_spec(name), ds["metadata"]
            made = [(p["name"], p["share"], p["sha256"]) for p in m["policies"]] + [m.get("switch"), m.get("speeds")]
            if made != [(p, w, _sha256(POLICY_DIR / f"{p}.npz")) for p, w in spec.policies] + [spec.switch,
                                                                                                list(spec.speeds)]:
                raise TinyOraacError(f"{path} was made with other behaviour policies than the registry's")
            if ds["metadata"]["risk"] != dataset_spec(name).risk.to_dict():
                raise TinyOraacError(f"{path} was made with other reward parameters than the registry's")
            return ds
        except TinyOraacError as e:
            print(f"tinyoraac: {e}; regenerating {name}", file=sys.stderr)
    elif verbose:
        print(f"tinyoraac: making {name} ({size} transitions, first use) in {path}", file=sys.stderr)
    ds = make(name, size=size, seed=seed, workers=workers, verbose=verbose)
    save(ds, path)
    return ds


from .readers import load_hdf5, load_minari  # noqa: E402,F401  (these import validate/relabel from here)
from .data_stats import behavior_estimate, describe, episode_ends, episode_returns, markdown_table  # noqa: E402,F401,E501


def main(argv=None) -> None:
    """``python -m tinyoraac.data``: the command line (data_cli.py)."""
    from .data_cli import main as cli
    cli(argv)


if __name__ == "__main__":
    main()
