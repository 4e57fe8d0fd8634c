"""Shared test set-up, the test process's entry point: one BLAS thread (shared 2-core machines) and glibc keeping
freed memory, as the commands do (tinyoraac/lib/process.py); quiet progress bars; a private cache. Also the helpers
tests in several folders use (``from conftest import ...``: pytest puts tests/ on sys.path for this file)."""
import contextlib
import os

from tinyoraac.lib import process

process.start()  # before NumPy is imported; a thread count set in the environment is kept
os.environ.setdefault("TINYORAAC_QUIET", "1")

import autograd  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from autograd.core import VJPNode  # noqa: E402

from tinyoraac import nn  # noqa: E402


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Every test sees its own empty user cache unless it sets TINYORAAC_CACHE itself."""
    if "TINYORAAC_CACHE" not in os.environ:
        monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path_factory.mktemp("cache")))


def full_size() -> bool:
    """True when the slow, full-size versions of the studies should run (``make test-full``)."""
    return os.environ.get("TINYORAAC_FULL") == "1"


def pytest_collection_modifyitems(config, items):
    """The tests marked ``long(seconds)`` run first, the longest first: with ``make test``'s two test processes
    (pytest-xdist, ``--dist worksteal``: an idle process takes tests queued behind a long one) the longest then
    starts at once instead of being the last thing one process does."""
    def seconds(item):
        mark = item.get_closest_marker("long")
        return mark.args[0] if mark and mark.args else (1 if mark else 0)
    items.sort(key=lambda item: -seconds(item))                  # stable: the others keep their order


@pytest.fixture(scope="session")
def hopper_cache(tmp_path_factory):
    """A cache holding a small hopper-medium dataset (20k transitions, seed 0) for runs on the command line."""
    from tinyoraac import data
    folder = tmp_path_factory.mktemp("hopper-cache")
    ds = data.make("hopper-medium", size=20_000, seed=0, verbose=False)
    data.save(ds, data.dataset_path("hopper-medium", 20_000, 0, folder / "datasets"))
    return folder


def cli_env(cache) -> dict:
    """The environment of a command run in a subprocess on ``cache``: quiet, one BLAS thread."""
    return {**os.environ, "TINYORAAC_CACHE": str(cache), "TINYORAAC_QUIET": "1", "OPENBLAS_NUM_THREADS": "1"}


def tiny_dataset(T: int = 300, S: int = 3, A: int = 2) -> dict:
    """A random offline dataset of ``T`` steps, ``S`` observations, ``A`` actions (float32), seed 0: the loop's."""
    F = np.float32
    rng = np.random.default_rng(0)
    return {"observations": rng.normal(size=(T, S)).astype(F), "actions": rng.uniform(-1, 1, (T, A)).astype(F),
            "rewards": rng.normal(size=T).astype(F), "next_observations": rng.normal(size=(T, S)).astype(F),
            "terminals": rng.random(T) < 0.05}


def _dtype(value):
    """The dtype of an array or NumPy scalar; Python floats count as float64; containers are skipped."""
    if isinstance(value, float):
        return np.dtype(np.float64)
    return getattr(value, "dtype", np.dtype(object))


@contextlib.contextmanager
def trace_dtypes():
    """Record the dtype of every value autograd's tape holds: forward outputs and backward gradients."""
    records, original = [], VJPNode.__init__

    def init(self, value, fun, args, kwargs, parent_argnums, parents):
        original(self, value, fun, args, kwargs, parent_argnums, parents)
        name, vjp = getattr(fun, "__name__", str(fun)), self.vjp
        records.append(("forward", name, _dtype(value)))

        def recording_vjp(g):
            grads = list(vjp(g))
            records.extend(("backward", name, _dtype(x)) for x in grads)
            return grads
        self.vjp = recording_vjp

    VJPNode.__init__ = init
    try:
        yield records
    finally:
        VJPNode.__init__ = original


def assert_float32_throughout(loss, params, name: str, min_values: int) -> None:
    """Every float the tape holds, forward and backward, is float32; so are the loss and its gradients.
    ``min_values`` guards against a trace that saw (almost) nothing. Used by the losses' and the baselines' tests."""
    with trace_dtypes() as records:
        value, grads = autograd.value_and_grad(loss)(params)
    floats = [r for r in records if np.issubdtype(r[2], np.floating)]
    assert len(floats) > min_values and any(r[0] == "backward" for r in floats)
    upcast = [r for r in floats if r[2] != np.float32]
    assert not upcast, f"float64 inside the {name} loss: {upcast[:5]}"
    assert np.asarray(value).dtype == np.float32 and all(g.dtype == np.float32 for _, g in nn.tree_leaves(grads))


def sweep_of(**kw) -> dict:
    """``table.make_jobs``'s ``template`` and ``settings`` from one flat dict of run fields and agent settings (the
    tests' shorthand): ``make_jobs(..., **sweep_of(steps=20, data_size=2000, agent={"batch_size": 16}))``."""
    import dataclasses

    from tinyoraac.experiments import offline
    run_fields = {f.name for f in dataclasses.fields(offline.OfflineConfig)} - {"settings", "agent"}
    settings = dict(kw.pop("agent", {}))
    settings.update({k: v for k, v in kw.items() if k not in run_fields})
    return dict(template=offline.OfflineConfig(**{k: v for k, v in kw.items() if k in run_fields}), settings=settings)


def hopper_dataset(T=400, seed=0):
    """A synthetic Hopper-shaped dataset (11 states, 3 actions) with the metadata the offline protocol reads."""
    F, rng = np.float32, np.random.default_rng(seed)
    ds = {"observations": 0.1 * rng.normal(size=(T, 11)).astype(F), "actions": rng.uniform(-1, 1, (T, 3)).astype(F),
          "rewards": rng.normal(size=T).astype(F), "next_observations": 0.1 * rng.normal(size=(T, 11)).astype(F),
          "terminals": rng.random(T) < 0.05, "risky": rng.random(T) < 0.3}
    ds["metadata"] = {"name": "hopper-medium", "env_id": "Hopper-v5", "size": T, "horizon": 500,
                      "risk": {"index": 1, "threshold": 0.1, "two_sided": True, "name": "pitch"}}
    return ds
