"""The grader's own answers: each assignment's formula, its parameter's domain, and fresh parameter draws.

The grader computes every expected τ here, at whatever parameter value it chose for this grading run, so a
solution passes only if it computes the formula; the stored ``reference.json`` (written from these formulas by
``_make_reference.py``) documents the numbers and is never read by the grader. The formulas are written from
the papers in float64 with the standard library (``statistics.NormalDist`` for Φ and Φ⁻¹), independently of
``tinyoraac.distortions``:

* CVaR_α, Acerbi's formula (paper eq. 7):  β(u) = α·u,                              α ∈ (0, 1];
* Wang (2000):                            β(u) = Φ(Φ⁻¹(u) + η), β(0) = 0, β(1) = 1,  η real;
* CPW (Tversky & Kahneman 1992):          β(u) = u^η / (u^η + (1 − u)^η)^(1/η),     η ≳ 0.28 (monotone).

Reading this file tells a student the answer, as reading a textbook does: the grader's guarantee is that a
solution which does not compute the formula fails, not that the formula is secret (docs/coursework.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Callable

import numpy as np

PHI = NormalDist()
N_FRESH = 6                                      # fresh values per parameter and grading run, one per stratum


def cvar(u: float, alpha: float) -> float:
    return alpha * u


def wang(u: float, eta: float) -> float:
    if u <= 0.0 or u >= 1.0:                     # Φ⁻¹(0) = −∞ and Φ⁻¹(1) = +∞: the limits are 0 and 1
        return float(u >= 1.0)
    return PHI.cdf(PHI.inv_cdf(u) + eta)


def cpw(u: float, eta: float) -> float:
    a, b = u ** eta, (1.0 - u) ** eta
    return a / (a + b) ** (1.0 / eta)


@dataclass(frozen=True)
class Param:
    """A function's graded parameter: its name, default, the stored values and the domain fresh values come from."""
    name: str
    default: float
    stored: tuple                                # the values of reference.json (documented in the instructions)
    low: float                                   # fresh values are drawn in [low, high] ...
    high: float
    log: bool = False                            # ... uniformly in log(value) when True

    def fresh(self, rng: np.random.Generator, n: int = N_FRESH) -> list[float]:
        """``n`` values, one uniform draw in each of ``n`` equal strata of the domain (so every part of the
        domain is visited on every run), rounded to 4 significant digits (so a report's label is the value)."""
        lo, hi = (math.log(self.low), math.log(self.high)) if self.log else (self.low, self.high)
        x = lo + (hi - lo) * (np.arange(n) + rng.uniform(size=n)) / n
        return [float(f"{v:.4g}") for v in (np.exp(x) if self.log else x)]

    def scan(self) -> list[float]:
        """Candidate values for diagnosing a wrong τ (clipped, rounded, ignored or sign-flipped parameters): the
        numbers of one or two significant digits in the domain and in its mirror image, 0 and the stored ones."""
        out = set(self.stored) | {self.default, 0.0}
        for e in range(-4, 2):
            for m in range(10, 100):
                for v in (m * 10.0 ** (e - 1), -m * 10.0 ** (e - 1)):
                    if min(self.low, -self.high) <= v <= max(self.high, -self.low):
                        out.add(float(f"{v:.2g}"))
        return sorted(out)


@dataclass(frozen=True)
class Formula:
    param: Param
    beta: Callable[[float, float], float]

    def __call__(self, u, value: float) -> np.ndarray:
        """τ = β(u; value) elementwise, float64, for an array ``u`` of any shape (NaN where undefined)."""
        u = np.asarray(u, dtype=np.float64)
        try:
            flat = np.array([self.beta(float(x), float(value)) for x in u.ravel()], dtype=np.float64)
        except (ArithmeticError, ValueError):     # outside the formula's domain (a diagnosis candidate): no match
            flat = np.full(u.size, np.nan)
        return flat.reshape(u.shape)


# assignment -> function -> its formula (the parameter names and defaults are those of assignment.json)
FORMULAS = {
    "cvar": {"cvar": Formula(Param("alpha", 0.1, (0.05, 0.1, 0.25, 0.5, 1.0), 1e-3, 1.0, log=True), cvar)},
    "wang_cpw": {"wang": Formula(Param("eta", -0.75, (-0.75, -0.25, 0.0, 0.25, 0.75), -3.0, 3.0), wang),
                 "cpw": Formula(Param("eta", 0.71, (0.5, 0.71, 1.0, 1.5), 0.4, 2.0), cpw)},
}


def of(assignment: str) -> dict[str, Formula]:
    """``{function: Formula}`` of an assignment with a unique answer; ``{}`` for one without (``design``)."""
    return FORMULAS.get(assignment, {})
