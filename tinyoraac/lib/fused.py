"""The fused dense layer: ``relu?(x @ W + b)`` as one autograd primitive with its gradient written by hand.

A speed trick behind the switch ``nn.FUSED`` (on by default; ``nn.linear`` is the plain version a student reads).
Fusing matmul, bias and ReLU makes one node and one output array instead of four, which matters when x is the
(B, N, d) quantile embedding of the critic; x is multiplied as the rows of one matrix (M, n_in) in a single BLAS
call. The layer enters whole and its gradient is the dict ``{"W": dW, "b": db}``, so autograd does not trace the
look-ups ``layer["W"]`` and ``layer["b"]``, each a node of its own with a container gradient (a critic update
about 15% faster). ``tests/math/test_nn.py`` checks it against finite differences and against the plain layer.

It also serves a *population* (``training.population``: P networks trained as one): every leaf stacked on a new
first axis, W (P, n_in, n_out) and b (P, n_out), and x (P, ..., n_in): agent p's inputs meet agent p's weights.
"""
from __future__ import annotations

import numpy as np
from autograd.extend import defvjp_argnums, primitive


@primitive
def linear(layer: dict, x, activate: bool = False):
    """The layer ``{"W", "b"}`` applied to x (..., n_in) -> (..., n_out): ``relu?(x @ W + b)``."""
    W = layer["W"]
    out = np.matmul(_rows(x, W), W)                                 # (M, n_out), or (P, M, n_out)
    out += layer["b"][..., None, :]                                 # + (1, n_out), or + (P, 1, n_out)
    if activate:
        np.maximum(out, 0, out=out)
    return out.reshape(x.shape[:-1] + W.shape[-1:])                 # (..., n_out)


def _rows(x, W):
    """x (..., n) as the rows of one matrix (M, n), or of one per agent (P, M, n) when W is stacked (P, n, ·)."""
    return x.reshape(W.shape[:-2] + (-1, x.shape[-1]))


def _linear_vjp(argnums, ans, args, kwargs):
    layer, x = args[0], args[1]
    activate = args[2] if len(args) > 2 else kwargs.get("activate", False)
    W = layer["W"]

    def vjp(g):
        if activate:
            g = g * (ans > 0)                                       # back through the ReLU
        g2 = _rows(g, W)                                            # (M, n_out) [or (P, M, n_out)]
        grads = {0: lambda: {"W": np.matmul(np.swapaxes(_rows(x, W), -1, -2), g2),   # dL/dW  (n_in, n_out)
                             "b": g2.sum(axis=-2)},                 # dL/db  (n_out,)
                 1: lambda: _times_transpose(g2, W).reshape(x.shape)}  # dL/dx  (..., n_in)
        return [grads[i]() for i in argnums]                        # only what autograd asks for
    return vjp


def _times_transpose(g, W):
    """g @ Wᵀ: (M, n_out) @ (n_out, n_in) [or stacked]. A scalar output (n_out = 1, the critic's head) makes it an
    outer product, which BLAS does 5× slower than the elementwise product that gives the same numbers (each
    entry is one product g_i·w_j either way)."""
    if W.shape[-1] == 1:
        return g * np.swapaxes(W, -1, -2)                           # (M, 1) * (1, n_in)
    return np.matmul(g, np.swapaxes(W, -1, -2))


defvjp_argnums(linear, _linear_vjp)
