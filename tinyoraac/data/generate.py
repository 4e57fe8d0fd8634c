"""Making a dataset with the shipped behaviour policies, and its files in the cache.

D4RL downloads at run time and needs mujoco-py, so ``make("hopper-medium")`` rolls out the dataset's shipped ARS
policies (``envs.mujoco.DATASETS``: one policy, two gaits handing over, or a speed knob at changing target
speeds; ``tinyoraac/policies/``) with Gaussian action noise (``NOISE``) on gymnasium's Hopper-v5. The keys of
the result are in ``schema.py``; its rewards are relabelled there with the same penalty function as the online
wrapper. Made files are ``.npz`` in ``cache_dir()/datasets/`` with a sidecar ``.json`` holding their sha256; a
file whose checksum or generator version is wrong is regenerated with a message.
"""
from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from . import ars
from ..envs.mujoco import dataset_spec
from ..utils import Progress, TinyOraacError, atomic_write, cache_dir, write_json
from .policies import POLICY_DIR, load_policy
from .schema import relabel, validate
from .stats import describe

GENERATOR_VERSION = 2   # bump when the way files are made changes: old files are then regenerated
NOISE = 0.1             # std of the Gaussian noise added to the behaviour action (then clipped to [-1, 1])
DEFAULT_SIZE = 200_000
QUICK_SIZE = 20_000     # the pipeline check's size (data make --quick, offline --quick): files NAME-n20000-s0.npz
SHARDS = 2              # episodes are made in 2 independent shards (one seed each), whatever the process count


# ---------------------------------------------------------------------------------------------------------------
# Making a dataset: roll out the behaviour policy in SHARDS independent shards
# ---------------------------------------------------------------------------------------------------------------
_DONE = None  # shared counter of transitions made, for the progress bar (set in each worker)


def _init_worker(env: str, done) -> None:
    global _DONE
    ars._init_worker(env)
    _DONE = done


def _shard(args) -> dict:
    """Roll out whole episodes until at least ``size`` transitions (``make`` cuts only the very last one).

    A mixture of behaviour policies (``DatasetSpec.policies``) draws each episode's first policy by its share
    and, with probability ``DatasetSpec.switch`` per step, hands over to another one (drawn by share among the
    others); which one acted is ``infos/policy`` (its index). One policy draws nothing extra (the same files as
    before)."""
    name, size, seed_seq, noise = args
    spec, env = dataset_spec(name), ars._ENV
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
