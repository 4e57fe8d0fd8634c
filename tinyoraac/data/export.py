"""Writing a dataset for other offline-RL tools: a D4RL-layout HDF5 file or a Minari dataset.

    python -m tinyoraac.data export hopper-medium --format d4rl --out hopper-medium.hdf5
    python -m tinyoraac.data export hopper-medium --format minari --out ~/minari-datasets

**D4RL layout** (one HDF5 file, h5py: ``pip install 'tinyoraac[hdf5]'``). The keys a D4RL user reads are
where D4RL puts them, with the meaning of *this task*:

    observations (T, S)  actions (T, A)  next_observations (T, S)  terminals (T,)  timeouts (T,)
    rewards (T,)         the stochastic reward R = r̄ − penalty, the one realization the dataset holds: train on it
    rewards_bar (T,)     the deterministic gymnasium reward r̄ (D4RL's own files have r̄ under ``rewards``)
    risky (T,)           1{risk event on next_observations}
    infos/qpos, infos/qvel, infos/policy, infos/speed    as in the dataset (schema.py)

and the file's attribute ``tinyoraac_metadata`` holds the dataset's metadata as JSON (name, env, risk spec,
behaviour policies, seed, versions) and ``tinyoraac_task_id`` the gymnasium id of its task. ``load_hdf5(path)``
recognises the attribute and returns the dataset exactly as exported; a file without it is a real D4RL file,
whose ``rewards`` are relabelled.

**Minari** (``pip install 'tinyoraac[minari]'``): a dataset ``tinyoraac/{env}/{level}[-paper][-n{size}-s{seed}]-v0``
under ``--out`` (Minari's ``MINARI_DATASETS_PATH``; default ``~/.minari/datasets``), one episode group per episode
with ``observations`` (T+1, S), ``rewards`` (the stochastic reward), ``terminations``, ``truncations`` and
``infos`` (``reward_bar``, ``risky``, ``qpos``, ``qvel``, ``policy``, ``speed``: one row per step, T). Its
environment spec is the task's gymnasium spec with the ``StochasticReward`` wrapper and the dataset's risk
spec, so ``minari.load_dataset(id).recover_environment()`` gives the stochastic env; the metadata key
``tinyoraac`` holds the dataset's metadata, and ``load_minari(folder)`` returns the dataset exactly.
"""
from __future__ import annotations

import contextlib
import importlib.metadata
import json
import os
import shutil
import warnings
from pathlib import Path

import numpy as np

from ..envs.mujoco import task_id
from ..utils import TinyOraacError, atomic_write
from .generate import DEFAULT_SIZE, dataset_path
from .readers import STEP_INFOS, _h5py
from .stats import episode_ends

VERSION = importlib.metadata.version("tinyoraac")


def minari_id(ds: dict) -> str:
    """``tinyoraac/hopper/medium-v0``; ``-paper`` for the paper's penalties, ``-n{size}-s{seed}`` off the defaults."""
    m = ds["metadata"]
    return dataset_id(m["name"], m["env"], m.get("size", DEFAULT_SIZE), m.get("seed", 0))


def dataset_id(name: str, env: str, size: int = DEFAULT_SIZE, seed: int = 0) -> str:
    """The Minari id of dataset ``name`` (of environment ``env``) at ``size`` and ``seed``, before it is made."""
    stem = dataset_path(name, size, seed).stem                                        # the cache file's name
    return f"tinyoraac/{env}/{stem.removeprefix(env + '-')}-v0"


@contextlib.contextmanager
def _minari_root(root=None):
    """Minari's datasets folder is ``MINARI_DATASETS_PATH``: ``root`` (if given) within the block."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    if root is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(root).expanduser().resolve())
    try:
        yield
    finally:
        if root is not None:
            if old is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old


def existing_minari(dataset_id: str, root=None) -> Path | None:
    """The folder of Minari dataset ``dataset_id`` under ``root`` (default: Minari's) if it exists, else None."""
    import minari
    with _minari_root(root):
        folder = Path(minari.storage.get_dataset_path(dataset_id))
    return folder if folder.exists() else None


def exists_message(dataset_id: str, folder: Path) -> str:
    return (f"a Minari dataset {dataset_id} already exists in {folder}: add --force to replace it, or pass another "
            f"--out")


def how_to_load(dataset_id: str, root) -> str:
    """The lines that tell where a written Minari dataset is found and how to load it."""
    root = Path(root).expanduser().resolve()
    return (f"to load it: export MINARI_DATASETS_PATH={root}\n"
            f"            then in Python: import minari; dataset = minari.load_dataset({dataset_id!r})\n"
            f"            (or tinyoraac.data.load_minari({str(root / dataset_id)!r}) for the dataset as tinyoraac "
            f"made it)")


def to_d4rl(ds: dict, path) -> Path:
    """Write ``ds`` as one D4RL-layout HDF5 file at ``path``, atomically (nothing is left half-written)."""
    h5py = _h5py()
    path = Path(path).expanduser()
    if path.is_dir():
        raise TinyOraacError(f"{path} is a folder; --out for d4rl is a file such as {path / 'dataset.hdf5'}")

    def write(tmp):
        with h5py.File(tmp, "w") as f:
            for k, v in ds.items():
                if k != "metadata":
                    f.create_dataset(k, data=v)
            f.attrs["tinyoraac_metadata"] = json.dumps(ds["metadata"], sort_keys=True)
            f.attrs["tinyoraac_task_id"] = task_id(ds["metadata"]["name"])
            f.attrs["tinyoraac_version"] = VERSION
    atomic_write(path, write, suffix=".hdf5")
    return path


def _episodes(ds: dict) -> list:
    """Minari episode buffers: observations (T+1, S), actions, rewards, terminations, truncations, infos (T rows)."""
    from minari.data_collector import EpisodeBuffer
    ends = episode_ends(ds)
    out = []
    for i, (s, e) in enumerate(zip(np.r_[0, ends[:-1]], ends)):
        obs = np.concatenate([ds["observations"][s:e], ds["next_observations"][e - 1:e]])  # (T+1, S)
        infos = {name: ds[k][s:e] for k, name in STEP_INFOS.items() if k in ds}
        out.append(EpisodeBuffer(id=i, observations=obs, actions=ds["actions"][s:e], rewards=ds["rewards"][s:e],
                                 terminations=ds["terminals"][s:e], truncations=ds["timeouts"][s:e], infos=infos))
    return out


def to_minari(ds: dict, root=None, force: bool = False) -> Path:
    """Write ``ds`` as a Minari dataset under ``root`` (default: Minari's); returns the dataset's folder. An
    existing dataset of that id is refused, or with ``force`` replaced: it is kept aside until the new one is
    written, and put back if writing fails."""
    try:
        import minari
    except ImportError as e:
        raise TinyOraacError("writing a Minari dataset needs minari: pip install 'tinyoraac[minari]'") from e
    _h5py()
    dataset_id = minari_id(ds)
    with _minari_root(root):
        folder = Path(minari.storage.get_dataset_path(dataset_id))
        old = folder.with_name(f".{folder.name}.replaced-{os.getpid()}")      # the dataset replaced, kept aside
        if folder.exists() and not force:
            raise TinyOraacError(exists_message(dataset_id, folder))
        if folder.exists():
            folder.rename(old)
        try:
            m = ds["metadata"]
            with warnings.catch_warnings():   # Minari's advice to give a code link and an e-mail address
                warnings.filterwarnings("ignore", message="`(code_permalink|author_email)` is set to None")
                minari.create_dataset_from_buffers(
                    dataset_id, _episodes(ds), env=task_id(m["name"]), eval_env=task_id(m["name"]),
                    algorithm_name="tinyoraac behaviour policies (ARS)", author="tinyoraac",
                    description=f"{m['name']}: the stochastic-reward task of O-RAAC's Table 1 (tinyoraac "
                                f"{VERSION}); rewards are R = r̄ − penalty, infos/reward_bar is r̄",
                    requirements=[f"tinyoraac>={VERSION}"])
            minari.load_dataset(dataset_id).storage.update_metadata({"tinyoraac": json.dumps(m, sort_keys=True)})
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)   # no half-written dataset
            if old.exists():
                old.rename(folder)                     # and the replaced one back
            raise
        shutil.rmtree(old, ignore_errors=True)
    return folder
