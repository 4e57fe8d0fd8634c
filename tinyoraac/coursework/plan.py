"""What the grader asks of a solution in one grading run: the parameter settings, the u arrays, the calls.

Everything random here comes from the run's seed, drawn fresh from the operating system unless given
(``grade --seed N`` repeats a run exactly). Per graded function:

* **settings**: the default (called without keyword arguments), the stored values of ``reference.json`` and
  ``formulas.N_FRESH`` values drawn fresh in the parameter's domain, one per stratum (assignments with a unique
  answer); for ``design``, the default and, per numeric keyword parameter, values around its default (some
  fixed, two drawn fresh) for the parameter check;
* **inputs**, each call on a fresh copy: ``grid32`` (1,001 points of [0, 1], float32: the actor's dtype),
  ``block32`` (a (7, 5) float32 block of fresh uniform u), ``points64`` (the 101-point grid of reference.json and
  200 fresh uniform u, sorted, float64), ``block64`` (a fresh (2, 3, 4) float64 block); and at the settings the
  ``risk_averse`` and ``behaviour`` checks use, ``fine64`` (0, the 10,000 midpoints (i + ½)/10,000 and 1).
"""
from __future__ import annotations

import secrets
from dataclasses import dataclass, field

import numpy as np

from . import formulas

CONTRACT_INPUTS = ("grid32", "block32", "points64", "block64")
MAX_DESIGN_PARAMS = 4                       # design: the parameter check tries at most this many parameters


def key(kwargs: dict) -> tuple:
    return tuple(sorted(kwargs.items()))


@dataclass
class Setting:
    fn: str
    kwargs: dict                            # {} for the default, else {param: value}
    origin: str                             # "default", "stored", "fresh" or "tried"
    inputs: list = field(default_factory=lambda: list(CONTRACT_INPUTS))


@dataclass
class Plan:
    seed: int
    inputs: dict                            # id -> np.ndarray
    settings: list                          # [Setting]

    def calls(self) -> list[tuple[str, dict, str]]:
        return [(s.fn, s.kwargs, i) for s in self.settings for i in s.inputs]

    def of(self, fn: str, origins=None) -> list[Setting]:
        return [s for s in self.settings if s.fn == fn and (origins is None or s.origin in origins)]


def fresh_seed() -> int:
    return secrets.randbelow(2 ** 31)


def make_inputs(rng: np.random.Generator) -> dict:
    grid = np.linspace(0.0, 1.0, 101)
    return {"grid32": np.linspace(0.0, 1.0, 1001, dtype=np.float32),
            "block32": rng.uniform(size=(7, 5)).astype(np.float32),
            "points64": np.unique(np.concatenate([grid, rng.uniform(size=200)])),
            "block64": rng.uniform(size=(2, 3, 4)),
            "fine64": np.concatenate([[0.0], (np.arange(10_000) + 0.5) / 10_000, [1.0]])}


def tried_values(default: float, rng: np.random.Generator) -> list[float]:
    """Design's parameter check: values around ``default`` (halved, doubled, ± 0.25, a few fixed ones, and two
    drawn fresh within a factor e^0.7 ≈ 2 of it), rounded to 4 significant digits, the default left out."""
    drawn = default * np.exp(rng.uniform(-0.7, 0.7, 2)) if default else rng.uniform(-0.5, 0.5, 2)
    values = [default * 0.5, default * 2, default + 0.25, default - 0.25, 0.5, 0.1, 2.0, *drawn]
    return [v for v in dict.fromkeys(float(f"{x:.4g}") for x in values) if v != default]


def make(a, loaded: dict, seed: int | None = None) -> Plan:
    """The plan for assignment ``a`` given the load record (signatures and numeric defaults)."""
    seed = fresh_seed() if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    inputs, settings = make_inputs(rng), []
    for fn in a.meta["functions"]:
        formula = formulas.of(a.name).get(fn)
        settings.append(Setting(fn, {}, "default"))
        if formula is not None:
            p = formula.param
            settings += [Setting(fn, {p.name: float(v)}, "stored") for v in p.stored]
            settings += [Setting(fn, {p.name: v}, "fresh") for v in p.fresh(rng) if v not in p.stored]
        else:
            params = {k: d for k, d in loaded["functions"][fn]["params"].items() if d is not None}
            for name, d in list(params.items())[:MAX_DESIGN_PARAMS]:
                settings += [Setting(fn, {name: v}, "tried") for v in tried_values(d, rng)]
    fine = {(fn, ()) for fn in a.meta["functions"]} if "risk_averse" in a.meta["checks"] else set()
    if "behaviour" in a.meta["checks"]:
        fine.add((a.meta["behaviour"]["function"], key(a.meta["behaviour"]["kwargs"])))
    for fn, k in sorted(fine):                  # the fine grid, at the settings risk_averse and behaviour read
        target = next((s for s in settings if s.fn == fn and key(s.kwargs) == k), None)
        if target is None:
            target = Setting(fn, dict(k), "behaviour")
            settings.append(target)
        target.inputs.append("fine64")
    return Plan(seed, inputs, settings)
