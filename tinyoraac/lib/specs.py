"""Spec strings of distortions: ``"cvar:0.1"``, ``"cvar:alpha=0.25"``, ``"my_risk.py:beta:alpha=0.2"``,
``"package.module:beta"`` -> the function β(u) they name (``distortions.get`` checks it against the contract).

``resolve`` parses a spec once: a built-in name (a key of ``distortions.REGISTRY``) with its parameters, or a file
or module and a function in it, with parameters bound by ``functools.partial``. A file is executed once per call.
"""
from __future__ import annotations

import functools
import importlib
import importlib.util
import os
import sys
from typing import Callable

from ..utils import TinyOraacError


class DistortionError(TinyOraacError):
    """A distortion breaks the contract of ``tinyoraac.distortions``, or its spec cannot be resolved."""


def resolve(spec: str, registry: dict) -> Callable:
    """The function β(u) that ``spec`` names; ``registry`` maps built-in names to factories ``f(*params)``."""
    if not isinstance(spec, str) or not spec.strip():
        raise DistortionError(f"a distortion is a spec string such as 'cvar:0.1' or a function, got {spec!r}")
    spec = spec.strip()
    head, _, rest = spec.partition(":")
    if head in registry:
        try:
            args, kwargs = parse_params(rest)
        except DistortionError as e:  # "cvar:cvar" may mean a function cvar in a file cvar.py
            raise DistortionError(f"{e}. ({head!r} is a built-in distortion; for a function in your own file "
                                  f"write '{head}.py:{rest.split(':')[0]}')") from None
        try:
            return registry[head](*args, **kwargs)
        except TypeError as e:
            raise DistortionError(f"bad parameters for distortion {head!r}: {e}") from e
    if not rest:
        raise DistortionError(f"unknown distortion {spec!r}: use one of {sorted(registry)} (e.g. 'cvar:0.1'), "
                              f"'file.py:function', 'module:function', or register() your own")
    name, _, params = rest.partition(":")
    fn = load_function(head, name, registry)
    args, kwargs = parse_params(params)
    return functools.partial(fn, *args, **kwargs) if (args or kwargs) else fn


def parse_params(text: str) -> tuple[list, dict]:
    """``"0.1"`` -> ([0.1], {}); ``"alpha=0.25,0.5"`` -> ([0.5], {"alpha": 0.25}). Numbers only."""
    args, kwargs = [], {}
    for part in filter(None, text.split(",")):
        key, eq, value = part.partition("=")
        try:
            val = float(value if eq else key)
        except ValueError:
            raise DistortionError(f"distortion parameter {part!r} is not a number; write e.g. "
                                  f"'cvar:0.1' or 'cvar:alpha=0.1'") from None
        (kwargs.__setitem__(key.strip(), val) if eq else args.append(val))
    return args, kwargs


def load_function(target: str, name: str, registry: dict) -> Callable:
    """``"path/to/file.py"`` or ``"package.module"`` and a function name -> the function."""
    if target.endswith(".py") or os.sep in target:
        path = os.path.abspath(target)
        if not os.path.isfile(path):
            raise DistortionError(f"distortion file {target!r} not found (looked at {path})")
        modname = "tinyoraac_user_" + os.path.splitext(os.path.basename(path))[0]
        spec = importlib.util.spec_from_file_location(modname, path)
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except Exception as e:
            raise DistortionError(f"importing {target} failed: {type(e).__name__}: {e}") from e
        sys.modules.setdefault(modname, module)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as e:
            raise DistortionError(f"unknown distortion {target!r}: not one of {sorted(registry)} "
                                  f"and not an importable module ({e})") from e
    fn = getattr(module, name, None)
    if not callable(fn):
        raise DistortionError(f"{target} has no function {name!r}")
    return fn
