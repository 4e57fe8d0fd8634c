"""Process-wide settings, made by entry points only: the commands (``python -m tinyoraac.car`` ...), the worker
pools of the experiments, and the set-up of the tests and benchmarks. Nothing in the learning code calls them.

NumPy-free, so that it runs before NumPy is imported (BLAS reads its thread variables then).
"""
from __future__ import annotations

import os
import sys

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread(force: bool = False) -> None:
    """One BLAS thread for this process and the processes it spawns: a thread count the user set is kept unless
    ``force``. Effective for this process only before NumPy is imported; spawned workers always inherit it."""
    for var in BLAS_THREAD_VARS:
        if force:
            os.environ[var] = "1"
        else:
            os.environ.setdefault(var, "1")


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed memory for reuse instead of returning it to the OS after every large array.

    Training allocates and frees arrays of several MB hundreds of times per step; by default glibc hands
    such blocks back to the kernel and page-faults them in again, which costs 10-20% of an update (measured in
    ``benchmarks/bench_oraac.py``). The process keeps its peak footprint instead. Linux with glibc only; set
    ``TINYORAAC_MALLOC=default`` to leave malloc alone. Returns whether the settings were applied. It changes
    only speed, never a number.
    """
    if not sys.platform.startswith("linux") or os.environ.get("TINYORAAC_MALLOC") == "default":
        return False
    try:
        import ctypes
        libc = ctypes.CDLL("libc.so.6")
        M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
        return bool(libc.mallopt(M_MMAP_THRESHOLD, 32 * 2**20) and libc.mallopt(M_TRIM_THRESHOLD, 2**30))
    except (OSError, AttributeError):
        return False


def start() -> None:
    """What every command does first: one BLAS thread (unless the user chose another count), malloc tuned."""
    one_blas_thread()
    keep_freed_memory()


def start_worker(parent: int) -> None:
    """Initializer of a pool's worker process: glibc keeps freed memory, and the worker exits when the process that
    started it (pid ``parent``) is gone (killed or closed), instead of running on."""
    import threading
    import time

    keep_freed_memory()

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()
