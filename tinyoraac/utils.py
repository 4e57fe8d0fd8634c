"""Small helpers every module shares: atomic files, the user cache, progress, errors.

Nothing here knows about reinforcement learning. It exists once so that no other file re-implements it.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import tempfile
import threading
import time
import types
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np


class TinyOraacError(ValueError):
    """A user mistake or bad input, with a message that names the problem and the fix."""


class DivergenceError(RuntimeError):
    """A loss, gradient or parameter became NaN or inf; the message names the network, step and checkpoint."""


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during training: the run was saved (if it has a checkpoint folder) and can be resumed."""

    def __init__(self, step: int, folder=None):
        self.step, self.folder = step, folder
        where = (f"saved to {folder}; continue with the same command and --resume" if folder is not None
                 else "not saved (no checkpoint folder)")
        super().__init__(f"interrupted at step {step}: {where}")


@contextlib.contextmanager
def interrupt_between_steps():
    """Within the block, Ctrl-C (SIGINT) sets ``flag.requested`` instead of raising in the middle of an update,
    so a training loop can finish its step, save a consistent checkpoint and stop. A second Ctrl-C raises
    at once. Outside the main thread (where signals cannot be caught) it does nothing."""
    flag = types.SimpleNamespace(requested=False)
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum, frame):
        if flag.requested:
            raise KeyboardInterrupt
        flag.requested = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


# ---------------------------------------------------------------------------------------------------------------
# Files: written atomically (a crash leaves the old file or the new one, never half of one)
# ---------------------------------------------------------------------------------------------------------------
def atomic_write(path: str | os.PathLike, write: Callable[[str], None], suffix: str = "") -> Path:
    """Call ``write(tmp_path)`` on a temporary file next to ``path``, fsync it, then rename it over ``path``.

    ``suffix`` is given to the temporary name (``np.savez`` insists on ``.npz``). Errors such as a full disk
    or an unwritable folder are re-raised as :class:`TinyOraacError` naming the path; the old file is kept.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + suffix, dir=path.parent)
        os.close(fd)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would hide the file from the class sharing a cache
    except OSError as e:
        raise TinyOraacError(f"cannot write to folder {path.parent}: {e.strerror}. "
                             f"Choose a writable output folder (--out) or free some space.") from e
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _sync_folder(path.parent)  # the rename itself survives a power cut
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise TinyOraacError(f"could not save {path}: {e.strerror or e}. The previous file, if any, is "
                             f"unchanged; free some disk space or choose another folder.") from e
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _sync_folder(folder: Path) -> None:
    """fsync a folder, so that a rename in it is on disk (POSIX; a no-op where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_json(path: str | os.PathLike, obj) -> Path:
    """Write ``obj`` as indented JSON, atomically. NumPy scalars and arrays are converted."""
    def default(x):
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, Path):
            return str(x)
        raise TypeError(f"cannot store {type(x).__name__} in JSON")

    text = json.dumps(obj, indent=2, default=default, allow_nan=False)
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text + "\n"))


def cache_dir() -> Path:
    """The user cache folder: ``$TINYORAAC_CACHE``, else ``$XDG_CACHE_HOME/tinyoraac``, else ``~/.cache/tinyoraac``."""
    if os.environ.get("TINYORAAC_CACHE"):
        return Path(os.environ["TINYORAAC_CACHE"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "tinyoraac"


# ---------------------------------------------------------------------------------------------------------------
# Progress: one line, rewritten in place on a terminal, a few plain lines otherwise
# ---------------------------------------------------------------------------------------------------------------
class Progress:
    """``with Progress(total, "train") as p: p.update(1, loss=0.3)`` prints rate, ETA and the latest values."""

    def __init__(self, total: int, desc: str = "", stream=None, every: float = 0.5, enabled: bool = True):
        self.total, self.desc, self.n = int(total), desc, 0
        self.stream = stream or sys.stderr
        self.every, self.enabled = every, enabled and os.environ.get("TINYORAAC_QUIET") != "1"
        # a terminal (one line rewritten with "\r"), or a notebook: one output that each print replaces
        self.jupyter = type(self.stream).__module__.startswith("ipykernel")
        self.tty = (hasattr(self.stream, "isatty") and self.stream.isatty()) or self.jupyter
        self.t0 = self.last = time.time()
        self.info, self.handle = "", None

    def update(self, n: int = 1, **values) -> None:
        self.n += n
        if values:
            self.info = " ".join(f"{k}={v:.4g}" if isinstance(v, (float, np.floating)) else f"{k}={v}"
                                 for k, v in values.items())
        now = time.time()
        if self.enabled and (now - self.last >= (self.every if self.tty else 10 * self.every)
                             or self.n >= self.total):
            self.last = now
            self._print(now)

    def _print(self, now: float) -> None:
        rate = self.n / max(now - self.t0, 1e-9)
        eta = (self.total - self.n) / rate if rate > 0 else float("inf")
        line = (f"{self.desc} {self.n}/{self.total} [{now - self.t0:.0f}s elapsed, "
                f"{eta:.0f}s left] {self.info}")
        if self.jupyter and self._show(line):
            return
        if self.tty:
            self.stream.write("\r" + line[:150].ljust(150))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def _show(self, line: str) -> bool:
        """In a notebook, one display output updated in place (``IPython.display``, a display id): the saved
        notebook keeps one line per run, not one per print. False outside a running kernel."""
        try:
            from IPython.core.interactiveshell import InteractiveShell
            from IPython.display import Pretty, display
        except ImportError:
            return False
        if not InteractiveShell.initialized():
            return False
        if self.handle is None:
            self.handle = display(Pretty(line), display_id=True)
        else:
            self.handle.update(Pretty(line))
        return True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.enabled and self.tty and self.handle is None:
            self.stream.write("\n")
            self.stream.flush()


def progress(iterable: Iterable, total: int | None = None, desc: str = "") -> Iterator:
    """Iterate with a :class:`Progress` line."""
    total = len(iterable) if total is None else total  # type: ignore[arg-type]
    with Progress(total, desc) as p:
        for x in iterable:
            yield x
            p.update(1)


def as_generator(seed_or_rng) -> np.random.Generator:
    """A ``np.random.Generator`` from an int seed, a ``SeedSequence`` or an existing generator (returned as is)."""
    if isinstance(seed_or_rng, np.random.Generator):
        return seed_or_rng
    return np.random.default_rng(seed_or_rng)


def uniform(rng, shape) -> np.ndarray:
    """U(0, 1) draws of ``rng`` as float32 of ``shape``."""
    return rng.uniform(size=shape).astype(np.float32)


def check_seeds(seeds) -> None:
    """Refuse a list of training seeds unless it has at least one, each a number ≥ 0 given once."""
    seeds = list(seeds)
    if not seeds:
        raise TinyOraacError("give at least one seed")
    if len(set(seeds)) != len(seeds) or any(int(s) < 0 for s in seeds):
        raise TinyOraacError(f"seeds are numbers ≥ 0, each once; got {seeds}")
