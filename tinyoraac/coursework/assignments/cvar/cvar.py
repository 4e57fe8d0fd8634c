"""Assignment "cvar": CVaR_α as a distortion β(u) (instructions: cvar.md; contract: tinyoraac/distortions.py).

Grade:   python -m tinyoraac.coursework grade cvar cvar.py
Use it:  python -m tinyoraac.car --distortion cvar.py:cvar:alpha=0.1 --algos raac --quick
"""
import numpy as np


def cvar(u, alpha=0.1):
    """CVaR_α by Acerbi's formula (paper eq. 7): the actor's τ_k = β(u_k) should cover the worst α of outcomes.

    u: NumPy array of any shape, values in [0, 1]. Returns τ, same shape, values in [0, 1], non-decreasing in u.
    alpha: the CVaR level in (0, 1]; alpha = 1 is the mean.
    """
    u = np.asarray(u, dtype=np.float64)
    # YOUR CODE HERE: compute tau from u and alpha (and delete the placeholder line below)
    tau = u.copy()   # placeholder: β(u) = u is the risk-neutral mean; it meets the contract but is not CVaR_α
    # END OF YOUR CODE
    return tau
