"""tinyoraac: O-RAAC (Urpí, Curi & Krause, ICLR 2021) in NumPy and autograd, for teaching.

Learning code: distortions, nn, critic, vae, actor, oraac, wcpg. Environments live in ``tinyoraac.envs``;
commands are ``python -m tinyoraac.car``, ``tinyoraac.data``, ``tinyoraac.offline``, ``tinyoraac.table``.
"""
__version__ = "0.1.0"

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_blas_thread(force: bool = False) -> None:
    """One BLAS thread for this process and the processes it spawns: a thread count the user set is kept unless
    ``force``. BLAS reads these variables when NumPy is imported, so call it before that (the CLIs do, first)."""
    import os
    for var in BLAS_THREAD_VARS:
        if force:
            os.environ[var] = "1"
        else:
            os.environ.setdefault(var, "1")
