"""Risk distortions: how the actor turns a learned return distribution into one number to maximise.

THE CONTRACT (read this before writing your own distortion)
-----------------------------------------------------------
A distortion is a function ``beta(u) -> tau``:

* **domain**  ``u`` is a NumPy array of any shape with values in [0, 1] (the actor passes u ~ U(0, 1));
* **range**   it returns an array of the **same shape** with values in [0, 1]: quantile levels τ;
* **order**   it is **non-decreasing** in u (a larger u never gives a smaller τ); it must be finite and
  must not modify its input. Only NumPy: no autograd is needed, because the actor never differentiates β.

What the actor does with it (paper eq. 5-6, Section 3.2): it draws K levels u_k ~ U(0, 1), maps them to
τ_k = β(u_k) and maximises  D[Z(s, π(s))] ≈ (1/K) Σ_k Z(s, π(s); τ_k),  the mean of the critic's quantile
function at the distorted levels. So β says *which part of the return distribution the agent cares about*:
β(u) = u weighs all outcomes equally (the mean); β(u) = 0.1·u only looks at the worst 10% (CVaR_0.1, by
Acerbi's formula, eq. 7: CVaR_α(Z) = (1/α) ∫_0^α F_Z⁻¹(τ) dτ = E_u[F_Z⁻¹(α·u)]). This convention is that of
Dabney et al. 2018 (IQN, Section 3.1): β is the inverse CDF of the sampling distribution P_D of eq. 6.

A parameter is expressed as a keyword argument with a default, ``def my_beta(u, alpha=0.1)``; a spec
string sets it: ``"my_risk.py:my_beta:alpha=0.25"``.

Everywhere a distortion is accepted (Python, ``--distortion`` on every command) you may pass
  * a spec string of a built-in: ``"neutral"``, ``"cvar:0.1"``, ``"cpw:0.71"``, ``"wang:-0.75"``,
    ``"power:-2"`` (or with names: ``"cvar:alpha=0.25"``);
  * your function in a file or module: ``"my_risk.py:my_beta"``, ``"package.module:my_beta"``;
  * a Python callable ``beta(u)``; or a name you added with ``register("mine", factory)``.
Whatever you pass is first checked by :func:`check`, which raises a :class:`DistortionError` that says what
is wrong (NaN, wrong shape, outside [0, 1], decreasing, raised) before any training starts. The spec strings are
parsed in ``tinyoraac/lib/specs.py``, a checked distortion is pickled and copied by ``tinyoraac/lib/pickling.py``,
the normal distribution of Wang's transform is ``tinyoraac/lib/normal.py``.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .lib.normal import normal_cdf, normal_ppf  # Wang's transform (and the wang_cpw assignment imports them here)
from .lib.pickling import BySpec
from .lib.specs import DistortionError, resolve
from .utils import uniform

# ---------------------------------------------------------------------------------------------------------------
# The built-in distortions. Each factory takes the distortion's parameters and returns beta(u).
# ---------------------------------------------------------------------------------------------------------------
def neutral() -> Callable:
    """Risk-neutral: β(u) = u, so the actor maximises the mean of Z (O-D4PG)."""
    def beta(u):
        return np.asarray(u, dtype=np.float32)
    return beta


def cvar(alpha: float = 0.1) -> Callable:
    """CVaR_α by Acerbi's formula (paper eq. 7): β(u) = α·u, i.e. τ ~ U(0, α); α = 1 is the mean."""
    if not 0.0 < alpha <= 1.0:
        raise DistortionError(f"cvar: alpha must be in (0, 1], got {alpha}")

    def beta(u):
        return (alpha * np.asarray(u, dtype=np.float32)).astype(np.float32)
    return beta


def cpw(eta: float = 0.71) -> Callable:
    """Cumulative probability weighting (Tversky & Kahneman 1992; Gonzalez & Wu 1999):
    β(u) = u^η / (u^η + (1 − u)^η)^(1/η). η = 0.71 as in the paper and in IQN; η = 1 is the mean.
    Non-decreasing only for η ≳ 0.28, which :func:`check` enforces."""
    if not eta > 0:
        raise DistortionError(f"cpw: eta must be positive, got {eta}")

    def beta(u):
        u = np.asarray(u, dtype=np.float64)
        ue, ve = u ** eta, (1.0 - u) ** eta
        return (ue / (ue + ve) ** (1.0 / eta)).astype(np.float32)
    return beta


def wang(eta: float = -0.75) -> Callable:
    """Wang's transform (Wang 2000): β(u) = Φ(Φ⁻¹(u) + η). η < 0 is risk-averse; η = 0 is the mean."""
    def beta(u):
        u = np.asarray(u, dtype=np.float64)
        inner = np.clip(u, 1e-12, 1.0 - 1e-12)  # Φ⁻¹(0) = −∞; the clip changes τ by < 1e-12
        return normal_cdf(normal_ppf(inner) + eta).astype(np.float32)
    return beta


def power(eta: float = -2.0) -> Callable:
    """Power distortion of IQN (Dabney et al. 2018, Section 4): β(u) = u^(1/(1+|η|)) for η ≥ 0 (risk-seeking),
    1 − (1 − u)^(1/(1+|η|)) for η < 0 (risk-averse); η = 0 is the mean."""
    p = 1.0 / (1.0 + abs(eta))

    def beta(u):
        u = np.asarray(u, dtype=np.float64)
        return (u ** p if eta >= 0 else 1.0 - (1.0 - u) ** p).astype(np.float32)
    return beta


# ---------------------------------------------------------------------------------------------------------------
# Names for spec strings, and the checked distortion every config holds
# ---------------------------------------------------------------------------------------------------------------
REGISTRY: dict[str, Callable[..., Callable]] = {
    "neutral": neutral, "cvar": cvar, "cpw": cpw, "wang": wang, "power": power,
}


def register(name: str, factory: Callable[..., Callable]) -> None:
    """Make ``name`` usable in spec strings: ``register("mix", make_mix)`` then ``"mix:0.5"``.
    ``factory(*params)`` must return a ``beta(u)`` that meets the contract."""
    if not name.isidentifier():
        raise DistortionError(f"distortion name {name!r} must be a Python identifier (letters, digits, _)")
    REGISTRY[name] = factory


class Distortion(BySpec):
    """A checked distortion: call it like ``beta``; ``.spec`` is its label, the string that rebuilds it. It is
    pickled as that string and copies share it (``lib/pickling.py``)."""

    def __init__(self, beta: Callable, spec: str, from_string: bool = False):
        self.beta, self.spec, self.from_string = beta, spec, from_string
        check(beta, spec)

    def __call__(self, u) -> np.ndarray:
        return np.asarray(self.beta(u), dtype=np.float32)

    def __repr__(self) -> str:
        return f"Distortion({self.spec!r})"

    def __str__(self) -> str:   # its label, as a config that held the spec string would print it
        return self.spec

    @staticmethod
    def rebuild(spec: str) -> "Distortion":
        """The distortion of a spec string made again, in the worker process it was pickled to: :func:`get`."""
        return get(spec)


def get(spec) -> Distortion:
    """A spec (string, callable or :class:`Distortion`) as a checked :class:`Distortion`; a Distortion is returned
    as it is, so a config that receives one from another config neither parses nor checks it again."""
    if isinstance(spec, Distortion):
        return spec
    if callable(spec):
        return Distortion(spec, label(spec))
    return Distortion(resolve(spec, REGISTRY), spec.strip(), from_string=True)


def label(distortion) -> str:
    """The text that names a distortion in configs, logs, checkpoints and folder names: a spec string as written
    (``"cvar:0.1"``), a :class:`Distortion`'s ``spec``, a function's ``__name__`` (``"custom"`` without one)."""
    if isinstance(distortion, Distortion):
        return distortion.spec
    if isinstance(distortion, str):
        return distortion.strip()
    return getattr(distortion, "__name__", "custom")


def sample_tau(distortion, rng: np.random.Generator, shape) -> np.ndarray:
    """τ_k = β(u_k) with u_k ~ U(0, 1): the K actor quantiles of eq. 6, float32 of the given shape."""
    return distortion(uniform(rng, shape))


# ---------------------------------------------------------------------------------------------------------------
# The check every distortion passes before it is used
# ---------------------------------------------------------------------------------------------------------------
def check(beta: Callable, name: str = "distortion", tol: float = 1e-6) -> None:
    """Raise :class:`DistortionError` naming the fault unless ``beta`` meets the contract on a test grid."""
    grid = np.linspace(0.0, 1.0, 1001, dtype=np.float32)                       # (1001,)
    block = np.random.default_rng(0).uniform(size=(7, 5)).astype(np.float32)   # (7, 5): any shape works
    for u in (grid, block):
        u_before = u.copy()
        try:
            tau = beta(u)
        except Exception as e:
            raise DistortionError(f"{name} raised {type(e).__name__}: {e} when called on an array of shape "
                                  f"{u.shape}") from e
        if not np.array_equal(u, u_before):
            raise DistortionError(f"{name} modified its input array in place; return a new array instead")
        if not isinstance(tau, np.ndarray) and not np.isscalar(tau):
            raise DistortionError(f"{name} returned {type(tau).__name__}, not a NumPy array")
        tau = np.asarray(tau)
        if tau.shape != u.shape:
            raise DistortionError(f"{name} returned shape {tau.shape} for input shape {u.shape}: "
                                  f"it must return one τ per u, same shape (work elementwise)")
        if not np.issubdtype(tau.dtype, np.number) or np.iscomplexobj(tau):
            raise DistortionError(f"{name} returned dtype {tau.dtype}; it must return real numbers")
        bad = ~np.isfinite(tau)
        if bad.any():
            raise DistortionError(f"{name} returned NaN or inf at {bad.sum()} of {bad.size} points "
                                  f"(first at u = {u[bad].ravel()[0]:.4g})")
        if tau.min() < -tol or tau.max() > 1 + tol:
            i = np.argmax((tau < -tol) | (tau > 1 + tol))
            raise DistortionError(f"{name} returned τ = {tau.ravel()[i]:.4g} at u = {u.ravel()[i]:.4g}: "
                                  f"quantile levels must lie in [0, 1]")
    drop = np.diff(np.asarray(beta(grid), dtype=np.float64))
    if drop.min() < -tol:
        i = int(np.argmin(drop))
        raise DistortionError(f"{name} is decreasing between u = {grid[i]:.3f} and u = {grid[i + 1]:.3f} "
                              f"(τ falls by {-drop[i]:.3g}): β must be non-decreasing")
