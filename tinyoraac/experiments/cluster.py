"""The sweep on a Dask cluster: ``python -m tinyoraac.table --executor dask --address tcp://HOST:PORT``.

The sweep (``experiments/table.py``) hands its runs to any ``concurrent.futures.Executor``. This module makes one
that sends them to the workers of a Dask distributed scheduler: ``connect`` to the scheduler, then
``DaskExecutor(client)``. It is the only module that imports Dask, and only when it is asked for, so that the
learning code and the local sweep never need it (``pip install 'tinyoraac[cluster]'`` adds it).

Why Dask distributed: ``Client.get_executor()`` is a ``concurrent.futures.Executor``, so the sweep runs on it
unchanged; it installs from PyPI as pure Python in a few seconds; ``dask scheduler`` and ``dask worker`` are
two commands, on a laptop or on many machines; and dask-jobqueue starts the workers as SLURM / PBS / SGE jobs.
Ray would do the same with a heavier install (a compiled core, its own object store and dashboard) that this
sweep of independent, file-writing runs does not use. docs/cluster.md has the commands.

What a dying worker costs. A worker that dies (killed, out of memory, its machine gone) takes the run it was
doing with it, but not the run's files: every run writes its checkpoints and results into its own folder under
``--out``, which all workers and the command must share (NFS, a cluster file system). The scheduler gives a
task whose worker died to another worker (up to ``distributed.scheduler.allowed-failures`` times, 3 by
default), where the run continues from its last checkpoint, bit for bit as if it had not been stopped
(``training/checkpoint.py``); finished runs stay finished, and running the command again skips them.

Every run executes in a worker process set up as the local pool's workers are (``prepare_worker``): one BLAS
thread, imposed at run time with threadpoolctl, because a Dask worker has NumPy loaded before its first task, and
the results are the local ones bit for bit only with the same thread count.
"""
from __future__ import annotations

import concurrent.futures as cf
import time
from pathlib import Path

from ..lib import process
from ..utils import TinyOraacError

INSTALL = "pip install 'tinyoraac[cluster]'"
DOCS = "docs/cluster.md"


class ClusterError(TinyOraacError):
    """The cluster cannot be used: Dask is not installed, no scheduler was named, or it cannot be reached."""


def _distributed():
    """The ``distributed`` package, or a ClusterError that names the install command."""
    try:
        import distributed
    except ImportError:
        raise ClusterError(f"--executor dask needs Dask distributed, which is not installed here: {INSTALL}") \
            from None
    return distributed


def _wait_for_file(path: Path, timeout: float) -> None:
    """The scheduler writes its file when it starts (``dask scheduler --scheduler-file``): wait for it a little."""
    end = time.monotonic() + timeout
    while not path.exists():
        if time.monotonic() > end:
            raise ClusterError(f"no scheduler file at {path} after {timeout:g} s: start the scheduler with "
                               f"`dask scheduler --scheduler-file {path}` ({DOCS})")
        time.sleep(0.2)


def connect(address: str | None = None, scheduler_file: str | Path | None = None, timeout: float = 10.0):
    """A ``distributed.Client`` of the scheduler at ``address`` (``tcp://HOST:PORT``) or the one that wrote
    ``scheduler_file``; a one-line ClusterError when Dask is missing, neither or both are given, or the
    scheduler does not answer within ``timeout`` seconds."""
    if not address and not scheduler_file:
        raise ClusterError("--executor dask needs the scheduler: --address tcp://HOST:PORT (what `dask scheduler` "
                           f"prints) or --scheduler-file PATH ({DOCS})")
    if address and scheduler_file:
        raise ClusterError("give the scheduler's --address or its --scheduler-file, not both")
    distributed = _distributed()
    where = address or f"the address in {scheduler_file}"
    if scheduler_file:
        _wait_for_file(Path(scheduler_file), timeout)
    try:
        return distributed.Client(address, scheduler_file=scheduler_file and str(scheduler_file), timeout=timeout,
                                  set_as_default=False)
    except ValueError as e:  # a malformed address
        raise ClusterError(f"{address!r} is not a scheduler address ({e}); expected tcp://HOST:PORT") from None
    except (OSError, TimeoutError):
        raise ClusterError(f"cannot reach a Dask scheduler at {where} within {timeout:g} s: is `dask scheduler` "
                           f"running there, and the port open? ({DOCS})") from None


def worker_count(client) -> int:
    """The workers connected to the scheduler now."""
    return len(client.nthreads())


class DaskExecutor(cf.Executor):
    """The sweep's executor on a Dask cluster: each submitted call is one Dask task, run by ``_on_worker``.

    ``pure=False``: every submission is its own task, even of equal arguments. Tasks that raise are not retried
    (a run's errors are its own and would repeat); tasks whose worker died are, by the scheduler."""

    def __init__(self, client):
        self.client = client
        self._executor = client.get_executor(pure=False)

    @property
    def description(self) -> str:
        """For the sweep's first line: where the runs go."""
        return f"the Dask cluster at {self.client.scheduler.address} ({worker_count(self.client)} workers now)"

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        return self._executor.submit(_on_worker, fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Forget the tasks not started (``cancel_futures``), or wait for all; the client stays open."""
        self._executor.shutdown(wait=wait and not cancel_futures)


# ---------------------------------------------------------------------------------------------------------------
# In the worker processes
# ---------------------------------------------------------------------------------------------------------------
_PREPARED = False


def blas_threads() -> int:
    """The most threads any BLAS (or OpenMP) library loaded in this process will use."""
    from threadpoolctl import threadpool_info
    return max([lib["num_threads"] for lib in threadpool_info()] or [1])


def prepare_worker() -> None:
    """Set up this worker process once, as the local pool's initializer does (``process.start_worker``): one BLAS
    thread (for NumPy, already loaded, through threadpoolctl; for processes a run starts, through the
    environment) and glibc keeping freed memory."""
    global _PREPARED
    if _PREPARED:
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        raise ClusterError(f"the Dask workers need threadpoolctl to run with one BLAS thread: {INSTALL} where "
                           f"the workers run") from None
    process.one_blas_thread(force=True)
    process.keep_freed_memory()
    threadpool_limits(limits=1)
    if blas_threads() != 1:
        raise ClusterError(f"this worker's BLAS kept {blas_threads()} threads; start the workers with "
                           "OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1")
    _PREPARED = True


def _on_worker(fn, /, *args, **kwargs):
    """A submitted call, run in a prepared worker process."""
    prepare_worker()
    return fn(*args, **kwargs)


def failure(error: BaseException) -> str | None:
    """A one-line explanation of a cluster failure the command should report without a traceback, else None:
    a run whose workers kept dying, or the scheduler lost."""
    name = type(error).__name__
    kept = "finished runs are kept: run the command again to continue the others from their checkpoints"
    if name == "KilledWorker":
        return f"{error}; {kept}"
    if name in ("CancelledError", "FutureCancelledError"):
        return f"a run was cancelled by the cluster (was the scheduler restarted or lost?); {kept}"
    return None
