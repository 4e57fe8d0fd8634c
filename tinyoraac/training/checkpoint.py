"""Checkpoints of a training run: everything needed to continue it exactly, in one atomically written file.

What a checkpoint holds is the run's to say: a run gives ``state_tree() -> (tree, meta)`` and takes it back with
``restore(tree, meta)`` (``training.skeleton.Run``; the offline run's: the parameters, the target networks, every
Adam moment and step count, the state normaliser and action bounds, the step, the random generator's exact state,
the history so far and the best-so-far checkpoint selection; the online run's adds its replay buffer, environment
and episode under way). This file writes and reads it, and has the helpers a run's tree is made of
(``agent_tree``, ``restore_agent``, ``jsonable``, ``refuse_other_settings``). Resuming from it and training to the
end gives **bit-for-bit** the same parameters as an uninterrupted run with the same seed (the reliability tests
kill a run with SIGKILL to check it). The file is ``.npz`` (arrays under their pytree paths) with one JSON string
for the rest; it is written with ``utils.atomic_write``, so an interrupted write leaves the previous checkpoint.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import nn
from ..utils import TinyOraacError, atomic_write

FILE = "checkpoint.npz"
VERSION = 1          # of the offline run's meta (``loop.Run.state_tree``)


class CheckpointMismatch(TinyOraacError):
    """The checkpoint belongs to a run with other settings."""


def _plain(x):
    """NumPy scalars as Python numbers (so a resumed history equals an uninterrupted one); others as text."""
    return x.item() if isinstance(x, np.generic) else str(x)


def jsonable(config_dict: dict) -> dict:
    """``config_dict`` as it reads back from JSON (tuples as lists, NumPy scalars as numbers)."""
    return json.loads(json.dumps(config_dict, default=_plain))


def agent_tree(state) -> dict:
    """The arrays of an agent's TrainState: parameters, targets, Adam moments, normaliser and bounds."""
    return {"params": state.params, "targets": state.targets,
            "opts": {k: opt.state() for k, opt in state.opts.items()},
            "s_mean": state.s_mean, "s_std": state.s_std, "low": state.low, "high": state.high}


def restore_agent(state, tree: dict, step: int) -> None:
    """Put ``agent_tree``'s arrays back into a freshly initialised ``state`` (in place) at update ``step``."""
    copy_into(state.params, tree["params"])
    copy_into(state.targets, tree["targets"])
    for k, opt in state.opts.items():
        saved = tree["opts"][k]
        copy_into(opt.m, saved["m"])
        copy_into(opt.v, saved["v"])
        opt.t = int(saved["t"])
    for k in ("s_mean", "s_std", "low", "high"):
        setattr(state, k, tree[k])
    state.step = int(step)


def save_raw(folder, tree, meta: dict) -> Path:
    """Write any pytree of arrays and a JSON-able ``meta`` to ``folder/checkpoint.npz``, atomically."""
    flat = dict(nn.tree_leaves(tree))
    flat["meta.json"] = np.array(json.dumps(meta, default=_plain))
    path = Path(folder) / FILE
    return atomic_write(path, lambda tmp: np.savez(tmp, **flat), suffix=".npz")


def load_raw(folder) -> tuple[dict, dict]:
    """``(tree, meta)`` of ``folder/checkpoint.npz``; TinyOraacError for a file that is not a checkpoint."""
    path = Path(folder) / FILE
    tree = nn.load(path)
    return tree, _meta(path, tree.pop("meta.json", None))


def load_meta(folder) -> dict:
    """The ``meta`` of ``folder/checkpoint.npz`` alone, without reading its arrays (the sweep's check of a run)."""
    path = Path(folder) / FILE
    try:
        with np.load(path, allow_pickle=False) as f:
            raw = f["meta.json"] if "meta.json" in f.files else None
    except FileNotFoundError as e:
        raise TinyOraacError(f"no checkpoint at {path}") from e
    except Exception as e:  # zipfile.BadZipFile, ValueError from a truncated file, ... (as nn.load)
        raise TinyOraacError(f"{path} is not a readable checkpoint ({e}); it may be truncated") from e
    return _meta(path, raw)


def _meta(path: Path, raw) -> dict:
    """The checkpoint's JSON metadata from its ``meta.json`` entry (None: the file has none)."""
    error = TinyOraacError(f"{path} is not a tinyoraac checkpoint (no readable metadata)")
    if raw is None:
        raise error
    try:
        return json.loads(str(raw))
    except ValueError as e:
        raise error from e


def exists(folder) -> bool:
    return folder is not None and (Path(folder) / FILE).exists()


def refuse_other_settings(path, now: dict, saved: dict) -> None:
    """Raise :class:`CheckpointMismatch`, naming the fields that differ (a nested config's as ``agent.lr_critic``),
    unless the config a run has ``now`` is the one its checkpoint at ``path`` was ``saved`` with (both as JSON
    reads them back: ``jsonable``)."""
    now, saved = _flat(now), _flat(saved)
    diff = sorted(k for k in set(now) | set(saved) if now.get(k) != saved.get(k))
    if diff:
        raise CheckpointMismatch(f"{path} was made with other settings ({', '.join(diff)} differ: e.g. "
                                 f"{diff[0]}={saved.get(diff[0])!r} there, {now.get(diff[0])!r} now); "
                                 f"resume with the same settings or start a new output folder")


def _flat(config: dict, prefix: str = "") -> dict:
    """A config dict with the fields of its nested dicts as ``name.field``."""
    out = {}
    for k, v in config.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) and v else {f"{prefix}{k}": v})
    return out


def copy_into(dst, src) -> None:
    """Copy the arrays of ``src`` into the same-shaped leaves of ``dst`` (which Adam and Polyak update in place)."""
    dst_leaves, src_leaves = nn.tree_leaves(dst), dict(nn.tree_leaves(src))
    for path, x in dst_leaves:
        if path not in src_leaves or src_leaves[path].shape != x.shape:
            raise TinyOraacError(f"checkpoint does not match the networks at {path or 'root'} (other sizes?)")
        x[...] = src_leaves[path]
