"""Gymnasium ids of tinyoraac's environments, registered on ``import tinyoraac``.

    tinyoraac/Car-v0                        the car of Section 4.1 (envs/car.py), 400 steps, render_mode
                                            "rgb_array" or "ansi"
    tinyoraac/HopperMediumRisky-v5          hopper-medium's task: Hopper-v5, 500 steps, its stochastic reward
    tinyoraac/HopperMediumPaperRisky-v5     hopper-medium-paper's task (the paper's penalty)
    ...                                     one per dataset: ``envs.mujoco.task_id(name)``

    import gymnasium as gym, tinyoraac
    env = gym.make("tinyoraac/HalfCheetahExpertRisky-v5")     # steps exactly as envs.mujoco.make_env(name)

Why a hook: gymnasium imports NumPy, and ``import tinyoraac`` must not, because every command pins BLAS to one
thread *before* NumPy loads (lib/process.py; ``python -m tinyoraac.car`` imports the package first). So
``install()`` registers the ids at once if gymnasium is already imported, and otherwise puts a one-shot finder
on ``sys.meta_path`` that lets gymnasium import as usual and registers the ids right after gymnasium's own
``__init__`` has run; the finder then removes itself. Nothing else of the import system changes.
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings


def register() -> None:
    """Register the car and every dataset's task: ``envs/car.py`` and ``envs/mujoco.py`` register their ids at
    the end of their import, so importing them is enough (one of them may be importing gymnasium right now: it
    then registers when it has finished)."""
    importlib.import_module(".car", __package__)
    importlib.import_module(".mujoco", __package__)


class _Loader(importlib.abc.Loader):
    """gymnasium's own loader, with ``register()`` run after it has executed the module."""

    def __init__(self, loader):
        self.loader = loader

    def create_module(self, spec):
        return self.loader.create_module(spec)

    def exec_module(self, module):
        self.loader.exec_module(module)
        try:
            register()
        except Exception as e:  # an id problem must never break ``import gymnasium``
            warnings.warn(f"tinyoraac could not register its gymnasium ids: {e}", stacklevel=2)

    def __getattr__(self, name):  # get_resource_reader, is_package, ...: gymnasium's loader answers
        return getattr(self.loader, name)


class _AfterGymnasium(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)  # one shot; the other finders find the real gymnasium
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            spec.loader = _Loader(spec.loader)
        return spec


def install() -> None:
    """Register now if gymnasium is imported, else as soon as it is (``tinyoraac/__init__.py`` calls this)."""
    if "gymnasium" in sys.modules:
        register()
    elif not any(isinstance(f, _AfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasium())
