"""Risk distortions: how the actor turns a learned return distribution into one number to maximise.

THE CONTRACT (read this before writing your own distortion)
-----------------------------------------------------------
A distortion is a function ``beta(u) -> tau``:

* **domain**  ``u`` is a NumPy array of any shape with values in [0, 1] (the actor passes u ~ U(0, 1));
* **range**   it returns an array of the **same shape** with values in [0, 1]: quantile levels τ;
* **order**   it is **non-decreasing** in u (a larger u never gives a smaller τ); it must be finite and
  must not modify its input. Only NumPy: no autograd is needed, because the actor never differentiates β.

What the actor does with it (paper eq. 3-4, Section 3.2): it draws K levels u_k ~ U(0, 1), maps them to
τ_k = β(u_k) and maximises  D[Z(s, π(s))] ≈ (1/K) Σ_k Z(s, π(s); τ_k),  the mean of the critic's quantile
function at the distorted levels. So β says *which part of the return distribution the agent cares about*:
β(u) = u weighs all outcomes equally (the mean); β(u) = 0.1·u only looks at the worst 10% (CVaR_0.1, by
Acerbi's formula, eq. 5: CVaR_α(Z) = (1/α) ∫_0^α F_Z⁻¹(τ) dτ = E_u[F_Z⁻¹(α·u)]). This convention is that of
Dabney et al. 2018 (IQN, Section 3.1): β is the inverse CDF of the sampling distribution P_D of eq. 4.

A parameter is expressed as a keyword argument with a default, ``def my_beta(u, alpha=0.1)``; a spec
string sets it: ``"my_risk.py:my_beta:alpha=0.25"``.

Everywhere a distortion is accepted (Python, ``--distortion`` on every command) you may pass
  * a spec string of a built-in: ``"neutral"``, ``"cvar:0.1"``, ``"cpw:0.71"``, ``"wang:-0.75"``,
    ``"power:-2"`` (or with names: ``"cvar:alpha=0.25"``);
  * your function in a file or module: ``"my_risk.py:my_beta"``, ``"package.module:my_beta"``;
  * a Python callable ``beta(u)``; or a name you added with ``register("mine", factory)``.
Whatever you pass is first checked by :func:`check`, which raises a :class:`DistortionError` that says what
is wrong (NaN, wrong shape, outside [0, 1], decreasing, raised) before any training starts.
"""
from __future__ import annotations

import functools
import importlib
import importlib.util
import math
import os
import sys
from typing import Callable

import numpy as np

from .utils import TinyOraacError, uniform


class DistortionError(TinyOraacError):
    """A distortion breaks the contract above, or its spec cannot be resolved."""


# ---------------------------------------------------------------------------------------------------------------
# The built-in distortions. Each factory takes the distortion's parameters and returns beta(u).
# ---------------------------------------------------------------------------------------------------------------
def neutral() -> Callable:
    """Risk-neutral: β(u) = u, so the actor maximises the mean of Z (O-D4PG)."""
    def beta(u):
        return np.asarray(u, dtype=np.float32)
    return beta


def cvar(alpha: float = 0.1) -> Callable:
    """CVaR_α by Acerbi's formula (paper eq. 5): β(u) = α·u, i.e. τ ~ U(0, α); α = 1 is the mean."""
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
# The standard normal without SciPy (used by wang, and by the Gaussian CVaR of WCPG)
# ---------------------------------------------------------------------------------------------------------------
_erfc = np.frompyfunc(math.erfc, 1, 1)


def normal_cdf(x):
    """Φ(x) = ½ erfc(−x/√2), elementwise, float64; erfc keeps full relative precision in the lower tail."""
    x = np.asarray(x, dtype=np.float64)
    return 0.5 * np.asarray(_erfc(-x / math.sqrt(2.0)), dtype=np.float64)  # frompyfunc gives a float for 0-d x


def normal_pdf(x):
    """φ(x) = exp(−x²/2)/√(2π)."""
    x = np.asarray(x, dtype=np.float64)
    return np.exp(-0.5 * x * x) / math.sqrt(2.0 * math.pi)


def normal_ppf(p):
    """Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation refined by two Newton steps (relative error < 1e-9)."""
    p = np.asarray(p, dtype=np.float64)
    a = [-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02, 1.383577518672690e+02,
         -3.066479806614716e+01, 2.506628277459239e+00]
    b = [-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02, 6.680131188771972e+01,
         -1.328068155288572e+01]
    c = [-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00, -2.549732539343734e+00,
         4.374664141464968e+00, 2.938163982698783e+00]
    d = [7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00]
    q = np.minimum(p, 1.0 - p)                            # the tails are symmetric
    t = np.sqrt(-2.0 * np.log(np.maximum(q, 1e-300)))
    tail = (((((c[0] * t + c[1]) * t + c[2]) * t + c[3]) * t + c[4]) * t + c[5]) / \
           ((((d[0] * t + d[1]) * t + d[2]) * t + d[3]) * t + 1.0)
    r = (p - 0.5) ** 2
    central = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * (p - 0.5) / \
              (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0)
    x = np.where(q > 0.02425, central, np.where(p < 0.5, tail, -tail))
    for _ in range(2):                                    # Newton on Φ(x) − p = 0
        x = x - (normal_cdf(x) - p) / np.maximum(normal_pdf(x), 1e-300)
    return x


# ---------------------------------------------------------------------------------------------------------------
# The registry and the spec strings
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


class Distortion:
    """A checked distortion: call it like ``beta``; ``.spec`` is the string that rebuilds it."""

    def __init__(self, beta: Callable, spec: str, from_string: bool = False):
        self.beta, self.spec, self.from_string = beta, spec, from_string
        check(beta, spec)

    def __call__(self, u) -> np.ndarray:
        return np.asarray(self.beta(u), dtype=np.float32)

    def __repr__(self) -> str:
        return f"Distortion({self.spec!r})"

    def __reduce__(self):  # a distortion given by a spec string crosses into worker processes as that string
        return (get, (self.spec,)) if self.from_string else (Distortion, (self.beta, self.spec))


def _parse_args(text: str) -> tuple[list, dict]:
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


def _load_function(target: str, name: str) -> Callable:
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
            raise DistortionError(f"unknown distortion {target!r}: not one of {sorted(REGISTRY)} "
                                  f"and not an importable module ({e})") from e
    fn = getattr(module, name, None)
    if not callable(fn):
        raise DistortionError(f"{target} has no function {name!r}")
    return fn


def get(spec) -> Distortion:
    """Resolve a spec (string, callable or :class:`Distortion`) into a checked :class:`Distortion`."""
    if isinstance(spec, Distortion):
        return spec
    if callable(spec):
        return Distortion(spec, getattr(spec, "__name__", "custom"))
    if not isinstance(spec, str) or not spec.strip():
        raise DistortionError(f"a distortion is a spec string such as 'cvar:0.1' or a function, got {spec!r}")
    spec = spec.strip()
    head, _, rest = spec.partition(":")
    if head in REGISTRY:
        try:
            args, kwargs = _parse_args(rest)
        except DistortionError as e:  # "cvar:cvar" may mean a function cvar in a file cvar.py
            raise DistortionError(f"{e}. ({head!r} is a built-in distortion; for a function in your own file "
                                  f"write '{head}.py:{rest.split(':')[0]}')") from None
        try:
            beta = REGISTRY[head](*args, **kwargs)
        except TypeError as e:
            raise DistortionError(f"bad parameters for distortion {head!r}: {e}") from e
        return Distortion(beta, spec, from_string=True)
    if not rest:
        raise DistortionError(f"unknown distortion {spec!r}: use one of {sorted(REGISTRY)} (e.g. 'cvar:0.1'), "
                              f"'file.py:function', 'module:function', or register() your own")
    name, _, params = rest.partition(":")
    fn = _load_function(head, name)
    args, kwargs = _parse_args(params)
    return Distortion(functools.partial(fn, *args, **kwargs) if (args or kwargs) else fn, spec, from_string=True)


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


def sample_tau(distortion, rng: np.random.Generator, shape) -> np.ndarray:
    """τ_k = β(u_k) with u_k ~ U(0, 1): the K actor quantiles of eq. 4, float32 of the given shape (a list of
    generators, a population's, gives (P, *shape): ``utils.uniform``)."""
    return distortion(uniform(rng, shape))
