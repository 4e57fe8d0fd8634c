"""Shared test set-up, the test process's entry point: one BLAS thread (shared 2-core machines) and glibc keeping
freed memory, as the commands do (tinyoraac/lib/process.py); quiet progress bars; a private cache."""
import os

from tinyoraac.lib import process

process.start()  # before NumPy is imported; a thread count set in the environment is kept
os.environ.setdefault("TINYORAAC_QUIET", "1")

import pytest  # noqa: E402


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
