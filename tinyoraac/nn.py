"""The neural-network toolkit: pytrees of float32 arrays, MLPs, a stateful Adam, Polyak averaging, .npz files.

Parameters are plain pytrees (nested dicts / lists of ``np.ndarray``), so ``autograd.grad`` differentiates a
loss with respect to a whole network at once and returns a pytree of the same shape.

Float32, forward *and* backward. Under NumPy 2 (NEP 50) a Python float times a float32 array stays float32,
but some autograd gradient rules silently build float64 arrays: the vjp of ``np.mean`` divides by a float64
count, and those of ``np.maximum`` / ``np.where`` build float64 masks. The differentiated code in tinyoraac
therefore uses upcast-safe forms only: ``np.sum(x) / x.size`` instead of ``np.mean``, :func:`relu` and
:func:`linear` (primitives whose gradients we wrote) instead of ``np.maximum``, boolean masks multiplied in
instead of ``np.where``; and never ``np.float64`` constants.
``tests/test_losses.py`` traces the dtype of every intermediate value to hold this.

Autograd's rules for differentiated code: no in-place assignment (``a[i] = ...``, ``a += b``), no ``A.dot(B)``
(use ``A @ B``). Code that is *not* differentiated (Adam, Polyak) is in place for speed.
"""
from __future__ import annotations

from pathlib import Path

import autograd.numpy as anp
import numpy as np
from autograd.extend import defvjp, defvjp_argnums, primitive

from .utils import TinyOraacError, atomic_write, keep_freed_memory

F32 = np.float32
MALLOC_TUNED = keep_freed_memory()  # 10-20% faster updates (see utils.keep_freed_memory)


# ---------------------------------------------------------------------------------------------------------------
# Pytrees
# ---------------------------------------------------------------------------------------------------------------
def tree_map(f, tree, *rest):
    """Apply ``f`` leaf-wise to one or more pytrees of the same structure."""
    if isinstance(tree, dict):
        return {k: tree_map(f, tree[k], *(r[k] for r in rest)) for k in tree}
    if isinstance(tree, (list, tuple)):
        return type(tree)(tree_map(f, t, *(r[i] for r in rest)) for i, t in enumerate(tree))
    return f(tree, *rest)


def tree_leaves(tree, prefix: str = "") -> list[tuple[str, np.ndarray]]:
    """``[(path, array), ...]`` in a fixed order; paths look like ``"actor/0/W"``."""
    if isinstance(tree, dict):
        return [x for k in tree for x in tree_leaves(tree[k], f"{prefix}{k}/")]
    if isinstance(tree, (list, tuple)):
        return [x for i, t in enumerate(tree) for x in tree_leaves(t, f"{prefix}{i}/")]
    return [(prefix[:-1], tree)]


def tree_copy(tree):
    """A deep copy (target networks are copies, Algorithm 1)."""
    return tree_map(lambda x: np.array(x, copy=True), tree)


def tree_size(tree) -> int:
    """Number of scalar parameters."""
    return sum(int(np.size(x)) for _, x in tree_leaves(tree))


def check_finite(tree, what: str) -> None:
    """Raise :class:`FloatingPointError` naming the first non-finite leaf of ``tree``."""
    for path, x in tree_leaves(tree):
        if not np.all(np.isfinite(x)):
            raise FloatingPointError(f"{what}: non-finite values in {path or 'value'}")


# ---------------------------------------------------------------------------------------------------------------
# MLPs
# ---------------------------------------------------------------------------------------------------------------
def init_linear(rng: np.random.Generator, n_in: int, n_out: int) -> dict:
    """A dense layer with PyTorch's default init: W, b ~ U(−1/√n_in, 1/√n_in)."""
    bound = 1.0 / np.sqrt(n_in)
    return {"W": rng.uniform(-bound, bound, (n_in, n_out)).astype(F32),
            "b": rng.uniform(-bound, bound, (n_out,)).astype(F32)}


def init_mlp(rng: np.random.Generator, sizes: list[int]) -> list[dict]:
    """An MLP ``sizes = [n_in, h1, ..., n_out]`` as a list of layers ``{"W": (n_i, n_{i+1}), "b": (n_{i+1},)}``."""
    return [init_linear(rng, a, b) for a, b in zip(sizes[:-1], sizes[1:])]


@primitive
def relu(x):
    """max(x, 0) in one pass; its gradient (below) is g·1{x > 0}, which stays float32."""
    return np.maximum(x, 0)


defvjp(relu, lambda ans, x: lambda g: g * (ans > 0))


@primitive
def linear(layer: dict, x, activate: bool = False):
    """The layer ``{"W", "b"}`` applied to x (..., n_in) -> (..., n_out): ``relu?(x @ W + b)``.

    A single autograd primitive with the hand-written gradient below (checked against finite differences in
    ``tests/test_nn.py``). Fusing matmul, bias and ReLU makes one node and one output array instead of four,
    which matters when x is the (B, N, d) quantile embedding of the critic. The layer enters whole and its
    gradient is the dict ``{"W": dW, "b": db}``, so autograd does not trace the look-ups ``layer["W"]`` and
    ``layer["b"]``, each a node of its own with a container gradient (a critic update about 15% faster).

    A *population* (``tinyoraac.population``: P networks trained as one) stacks every leaf on a new first
    axis, W (P, n_in, n_out) and b (P, n_out), and x is (P, ..., n_in): agent p's inputs meet agent p's weights.
    """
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


def mlp(params: list[dict], x, activate_last: bool = False):
    """ReLU hidden layers, linear output (ReLU on the output too if ``activate_last``)."""
    for layer in params[:-1]:
        x = linear(layer, x, activate=True)
    return linear(params[-1], x, activate=activate_last)


def mean(x):
    """``np.mean`` whose gradient stays float32: sum / size."""
    return anp.sum(x) / x.size


def agent_mean(x, k: int):
    """The mean over the last ``k`` axes, float32-safe: a scalar for one agent's (B, ...) array, one value per
    agent, (P,), for a population's (P, B, ...) one (``tinyoraac.population``). Bit for bit ``mean`` for one agent."""
    axes = tuple(range(-k, 0))
    return anp.sum(x, axis=axes) / int(np.prod(x.shape[-k:]))


# ---------------------------------------------------------------------------------------------------------------
# Optimiser and target networks (not differentiated: in place)
# ---------------------------------------------------------------------------------------------------------------
class Adam:
    """Adam (Kingma & Ba 2015) with its own moment state for one network; ``step`` updates params in place.

    The moments m, v are pytrees shaped like the parameters, but their leaves are views into two flat
    vectors, so that a step is a dozen whole-network array operations instead of ten per leaf (the same
    numbers, elementwise).
    """

    def __init__(self, params, lr: float, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8):
        if not lr > 0:
            raise TinyOraacError(f"learning rate must be positive, got {lr}")
        self.lr, self.b1, self.b2, self.eps, self.t = lr, b1, b2, eps, 0
        leaves = [x for _, x in tree_leaves(params)]
        dtype = np.result_type(*leaves) if leaves else F32
        self._m, self._v = (np.zeros(sum(np.size(x) for x in leaves), dtype) for _ in range(2))   # (n,) each
        self.m, self.v = _views(params, self._m), _views(params, self._v)

    def step(self, params, grads):
        """One update θ ← θ − lr·m̂/(√v̂ + ε), in place on every leaf; returns ``params``.

        Raises :class:`FloatingPointError`, before changing anything, if a gradient has NaN or inf values."""
        g = np.concatenate([np.ravel(x) for _, x in tree_leaves(grads)]).astype(self._m.dtype, copy=False)  # (n,)
        if not np.isfinite(g).all():
            raise FloatingPointError("the gradient has NaN or inf values")
        self.t += 1
        # bias corrections folded into the step size (same result, fewer array passes)
        lr_t = self.lr * np.sqrt(1.0 - self.b2 ** self.t) / (1.0 - self.b1 ** self.t)
        eps_t = self.eps * np.sqrt(1.0 - self.b2 ** self.t)
        m, v = self._m, self._v
        m *= self.b1
        m += (1.0 - self.b1) * g
        v *= self.b2
        v += (1.0 - self.b2) * (g * g)
        delta = F32(lr_t) * m / (np.sqrt(v) + F32(eps_t))                                        # (n,)
        i = 0
        for _, p in tree_leaves(params):
            p -= delta[i:i + p.size].reshape(p.shape)
            i += p.size
        return params

    def state(self) -> dict:
        """Everything needed to resume: moments and step count."""
        return {"m": self.m, "v": self.v, "t": np.array(self.t)}

    def load_state(self, state: dict) -> None:
        """Copy saved moments (pytrees like ``state()``'s) into this optimiser."""
        for mine, saved in ((self.m, state["m"]), (self.v, state["v"])):
            for (_, x), (_, y) in zip(tree_leaves(mine), tree_leaves(saved)):
                x[...] = y
        self.t = int(state["t"])


def _views(tree, flat):
    """A pytree shaped like ``tree`` whose leaves are consecutive views into the vector ``flat``."""
    end = [0]

    def view(x):
        end[0] += np.size(x)
        return flat[end[0] - np.size(x):end[0]].reshape(np.shape(x))
    return tree_map(view, tree)


def polyak(target, source, mu: float):
    """Soft update w' ← μ w + (1 − μ) w' (Algorithm 1, last line), in place on ``target``; returns it."""
    for (_, t), (_, s) in zip(tree_leaves(target), tree_leaves(source)):
        t *= F32(1.0 - mu)
        t += F32(mu) * s
    return target


# ---------------------------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------------------------
def save(path, tree) -> Path:
    """Save a pytree to ``.npz`` atomically; leaves are stored under their paths (``"critic/psi_s/0/W"``)."""
    leaves = dict(tree_leaves(tree))
    return atomic_write(path, lambda tmp: np.savez(tmp, **leaves), suffix=".npz")


def load(path):
    """Load a pytree saved by :func:`save`. Lists come back as lists, dicts as dicts."""
    try:
        with np.load(path, allow_pickle=False) as f:
            flat = {k: f[k] for k in f.files}
    except FileNotFoundError as e:
        raise TinyOraacError(f"no parameter file at {path}") from e
    except Exception as e:  # zipfile.BadZipFile, ValueError from a truncated file, ...
        raise TinyOraacError(f"{path} is not a readable parameter file ({e}); it may be truncated") from e
    root: dict = {}
    for key, x in flat.items():
        node, parts = root, key.split("/")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = x
    return _lists(root)


def _lists(node):
    """Turn dicts whose keys are 0..n-1 back into lists."""
    if not isinstance(node, dict):
        return node
    node = {k: _lists(v) for k, v in node.items()}
    if node and all(k.isdigit() for k in node) and sorted(map(int, node)) == list(range(len(node))):
        return [node[str(i)] for i in range(len(node))]
    return node
