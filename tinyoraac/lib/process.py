"""Process-wide settings, made by entry points only: the commands (``python -m tinyoraac.car`` ...), the worker
pools of the experiments, and the set-up of the tests and benchmarks. Nothing in the learning code calls them.

NumPy-free, so that it runs before NumPy is imported (BLAS reads its thread variables then).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import signal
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


_STOP = _CAUGHT = None  # in a pool's worker (``start_worker``): the pool's stop event, the wake-up pipe's end


def start_worker(parent: int, stop=None) -> None:
    """Initializer of a pool's worker process: glibc keeps freed memory, and the worker exits when the process that
    started it (pid ``parent``) is gone (killed or closed), instead of running on.

    ``stop`` (a ``multiprocessing`` Event of the pool's context) stops the pool as Ctrl-C stops one run: once it is
    set, the call running here is sent one SIGINT (it finishes its step, saves its checkpoint and raises
    ``TrainingInterrupted``) and no further call starts (``unless_stopped``)."""
    import threading
    import time

    global _STOP, _CAUGHT
    keep_freed_memory()
    if stop is not None:
        # Only a training loop's own handler (utils.interrupt_between_steps) takes SIGINT here: elsewhere (idle,
        # evaluating) a KeyboardInterrupt would kill the worker, and the broken pool would then terminate the
        # others in the middle of their checkpoints. The sweep's Ctrl-C reaches them through ``stop``.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        # Every signal a handler catches also writes its number here: how the watch thread knows that a SIGINT
        # already reached the loop (a second one would abort its checkpoint).
        _CAUGHT, write = os.pipe()
        for fd in _CAUGHT, write:
            os.set_blocking(fd, False)
        signal.set_wakeup_fd(write)
        _STOP = stop

    def watch():
        told = False  # whether the running call's training loop has had a SIGINT (the user's, or this thread's)
        while os.getppid() == parent:
            if stop is None:
                time.sleep(1.0)
                continue
            if not stop.wait(1.0):         # wakes at once when the event is set
                continue
            told = told or _got_sigint(_CAUGHT)
            if not told and _in_training_loop():
                os.kill(os.getpid(), signal.SIGINT)
                told = True
            time.sleep(0.1)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def _got_sigint(fd: int) -> bool:
    """Whether the wake-up pipe ``fd`` holds a SIGINT (read empty)."""
    got = False
    while True:
        try:
            got = signal.SIGINT in os.read(fd, 512) or got
        except BlockingIOError:
            return got


def _in_training_loop() -> bool:
    """Whether a training loop's SIGINT handler is installed (the worker ignores SIGINT elsewhere)."""
    handler = signal.getsignal(signal.SIGINT)
    return callable(handler) and handler is not signal.default_int_handler


def unless_stopped(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a pool worker, unless the pool is stopping: then KeyboardInterrupt before any
    work. A call interrupted (KeyboardInterrupt, e.g. ``TrainingInterrupted``) stops the pool: the others save, stop."""
    if _STOP is not None and _STOP.is_set():
        raise KeyboardInterrupt("not started: the sweep is stopping")
    if _CAUGHT is not None:
        _got_sigint(_CAUGHT)  # forget a SIGINT an earlier call got too late to stop (in its last step)
    try:
        return fn(*args, **kwargs)
    except KeyboardInterrupt:
        if _STOP is not None:
            _STOP.set()  # before the pool hears of it, so that this worker starts nothing more
        raise


class Pool(cf.ProcessPoolExecutor):
    """A pool of ``workers`` spawned worker processes (``start_worker``) that stops as one run stops on Ctrl-C:
    after ``stop()``, or once one of its calls is interrupted (KeyboardInterrupt), every running call finishes its
    training step, saves its checkpoint and stops, and no other starts."""

    def __init__(self, workers: int):
        spawn = multiprocessing.get_context("spawn")
        self.stopping, self.futures = spawn.Event(), []
        super().__init__(workers, mp_context=spawn, initializer=start_worker, initargs=(os.getpid(), self.stopping))

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        self.futures.append(super().submit(unless_stopped, fn, *args, **kwargs))
        return self.futures[-1]

    def stop(self) -> None:
        """Stop every call and wait for the running ones (the pool has queued a few more: they stop at once)."""
        self.stopping.set()
        cf.wait([f for f in self.futures if not f.cancel()])


class QuietOutput:
    """``sys.stdout`` for a reader that may leave (``... | head``): once the pipe is closed, the rest of the output
    goes to the null device and the work goes on, with no BrokenPipeError (``reader_may_leave``)."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        return self._guard(self._stream.write, text) or len(text)

    def flush(self) -> None:
        self._guard(self._stream.flush)

    def _guard(self, method, *args):
        try:
            return method(*args)
        except BrokenPipeError:        # Python's recipe for SIGPIPE: the descriptor now writes to the null device,
            null = os.open(os.devnull, os.O_WRONLY)       # so nothing raises again, not even the flush at exit
            try:
                os.dup2(null, self._stream.fileno())
            except (OSError, ValueError):                 # a stream without a descriptor: drop the rest
                self._stream = open(os.devnull, "w")
            finally:
                os.close(null)

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def reader_may_leave():
    """Within the block ``sys.stdout`` is a :class:`QuietOutput`: a closed pipe ends the printing, not the work."""
    stream = sys.stdout
    guard = sys.stdout = QuietOutput(stream)
    try:
        yield guard
        guard.flush()
    finally:
        if sys.stdout is guard:
            sys.stdout = stream
