"""What the grader knows of a solution: the records its process sent back, and each check's verdict.

:class:`Observed` indexes the records of one grading run by (function, keyword arguments, input); every check
reads it and nothing else of the solution. :class:`Result` is one check's verdict, :class:`Fail` carries a
failing check's one-line reason.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plan import Plan, key

STATUSES = ("pass", "fail", "skip", "teacher")   # teacher: the automatic part ran, the rest is the teacher's
MIN_CHANGE, MIN_SHARE = 1e-3, 0.10               # a parameter "changes τ": by > MIN_CHANGE on ≥ MIN_SHARE of u


@dataclass
class Result:
    check: str
    status: str          # one of STATUSES
    reason: str

    @property
    def ok(self) -> bool:
        return self.status != "fail"


class Fail(Exception):
    """Raised inside a check with the one-line reason."""


def label(fn: str, kwargs: dict) -> str:
    """``cvar(u, alpha=0.1)``: how a call is named in the report (4 significant digits: the plan's values)."""
    return f"{fn}({', '.join(['u'] + [f'{k}={v:.4g}' for k, v in kwargs.items()])})"


def describe(u: np.ndarray) -> str:
    """``float32 u of shape (1001,)``: how an input is named in the report."""
    return f"{u.dtype} u of shape {tuple(u.shape)}"


class Observed:
    """The records of a plan's calls: ``get(fn, kwargs, input)`` is the dict ``sandbox.Session.run`` made."""

    def __init__(self, plan: Plan, loaded: dict, records: list[dict]):
        self.plan, self.loaded = plan, loaded
        self._by = {}
        for (fn, kwargs, inp), rec in zip(plan.calls(), records):
            self._by[(fn, key(kwargs), inp)] = rec

    def get(self, fn: str, kwargs: dict, inp: str) -> dict:
        return self._by[(fn, key(kwargs), inp)]

    def records(self, setting) -> list[tuple[str, dict]]:
        """[(input id, record)] of one setting, in the plan's order."""
        return [(i, self.get(setting.fn, setting.kwargs, i)) for i in setting.inputs]

    def values(self, fn: str, kwargs: dict, inp: str) -> np.ndarray | None:
        """τ of one call as float64 of the input's shape, or None (raised, not numbers, wrong shape)."""
        rec = self.get(fn, kwargs, inp)
        v = rec.get("values")
        return v if v is not None and v.shape == rec["input"].shape else None

    def params(self, fn: str) -> dict:
        """The function's keyword parameters and their numeric defaults (None: not a number)."""
        return self.loaded["functions"][fn]["params"]

    def share_changed(self, fn: str, kwargs: dict) -> float | None:
        """The share of ``points64`` on which τ at ``kwargs`` differs from the default's by more than MIN_CHANGE
        (None when either call gave no usable τ)."""
        base, other = self.values(fn, {}, "points64"), self.values(fn, kwargs, "points64")
        if base is None or other is None:
            return None
        return float(np.mean(~(np.abs(other - base) <= MIN_CHANGE)))
