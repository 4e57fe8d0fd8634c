"""The standard normal without SciPy: Φ, φ and Φ⁻¹ (Wang's distortion, WCPG's Gaussian CVaR, O-WCPG's study)."""
from __future__ import annotations

import math

import numpy as np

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
