"""The neural-network toolkit: pytrees of float32 arrays, MLPs, a stateful Adam, Polyak averaging, .npz files.

Parameters are plain pytrees (nested dicts / lists of ``np.ndarray``), so ``autograd.grad`` differentiates a
loss with respect to a whole network at once and returns a pytree of the same shape.

Float32, forward *and* backward. Under NumPy 2 (NEP 50) a Python float times a float32 array stays float32,
but some autograd gradient rules silently build float64 arrays: the vjp of ``np.mean`` divides by a float64
count, and those of ``np.maximum`` / ``np.where`` build float64 masks. The differentiated code in tinyoraac
therefore uses upcast-safe forms only: :func:`mean` (sum / size) instead of ``np.mean``, :func:`relu` (a
primitive whose gradient we wrote) instead of ``np.maximum``, boolean masks multiplied in instead of
``np.where``; and never ``np.float64`` constants. ``tests/math/test_losses.py`` traces the dtype of every value.

Autograd's rules for differentiated code: no in-place assignment (``a[i] = ...``, ``a += b``), no ``A.dot(B)``
(use ``A @ B``). Code that is *not* differentiated (Adam, Polyak) is in place for speed.

Two switches, read at every call (docs/architecture.md, "Speed"):
* ``FUSED`` (default on; ``TINYORAAC_FUSED=0`` turns it off): a dense layer is ``lib/fused.py``'s single autograd
  node with a hand-written gradient instead of the plain ``x @ W + b`` below. The same layer up to float32
  rounding, faster, and the one every published number was made with.
* ``STACKED``: set only by ``population.update`` while P agents stacked on a first axis update as one; then
  :func:`mean` is one mean per agent. It is the one line of the learning code that knows about populations.
"""
from __future__ import annotations

import os
from pathlib import Path

import autograd
import autograd.numpy as anp
import numpy as np
from autograd.extend import defvjp, primitive

from .lib import fused
from .utils import TinyOraacError, atomic_write

F32 = np.float32
FUSED = os.environ.get("TINYORAAC_FUSED", "1") != "0"
STACKED = False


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
def softplus(x):
    """log(1 + eˣ), overflow-free (``np.logaddexp``); its gradient is the sigmoid σ(x) = ½(1 + tanh(x/2)), float32."""
    return np.logaddexp(np.zeros((), x.dtype), x)


defvjp(softplus, lambda ans, x: lambda g: g * (0.5 * (1 + np.tanh(0.5 * x))).astype(x.dtype))


@primitive
def tanh(x):
    """np.tanh, whose gradient is autograd's own g / cosh(x)² (the same numbers), without its overflow warning:
    cosh² overflows to inf for |x| > 44 in float32, and g / inf = 0 is the right limit of a saturated tanh."""
    return np.tanh(x)


def _tanh_vjp(ans, x):
    def vjp(g):
        with np.errstate(over="ignore"):
            return g / np.cosh(x) ** 2
    return vjp


defvjp(tanh, _tanh_vjp)


def linear(layer: dict, x, activate: bool = False):
    """The dense layer ``{"W": (n_in, n_out), "b": (n_out,)}`` on x (..., n_in) -> (..., n_out): relu?(x @ W + b).

    With ``FUSED`` this is ``lib/fused.py``'s primitive instead: the same function, one autograd node."""
    if FUSED:
        return fused.linear(layer, x, activate)
    out = x @ layer["W"] + layer["b"]                               # (..., n_in) @ (n_in, n_out) + (n_out,)
    return relu(out) if activate else out


def mlp(params: list[dict], x, activate_last: bool = False):
    """ReLU hidden layers, linear output (ReLU on the output too if ``activate_last``)."""
    for layer in params[:-1]:
        x = linear(layer, x, activate=True)
    return linear(params[-1], x, activate=activate_last)


def mean(x):
    """The mean of x's entries: ``np.mean`` whose gradient stays float32 (sum / size)."""
    if STACKED:                  # a population's (P, ...) array: each agent's mean, (P,) (population.py)
        return anp.sum(x, axis=tuple(range(1, x.ndim))) / int(np.prod(x.shape[1:]))
    return anp.sum(x) / x.size


# ---------------------------------------------------------------------------------------------------------------
# Optimiser and target networks (not differentiated: in place)
# ---------------------------------------------------------------------------------------------------------------
class Adam:
    """Adam (Kingma & Ba 2015, their Algorithm 1) with its own moment state for one network; ``step`` updates the
    parameters in place, one leaf at a time. The moments m, v are pytrees shaped like the parameters.

    The agents train with ``lib/chunked_adam.py``'s ``ChunkedAdam``, a subclass that gives these numbers bit for
    bit, faster on large networks (``tests/math/test_nn.py`` compares the two).
    """

    def __init__(self, params, lr: float, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8):
        if not lr > 0:
            raise TinyOraacError(f"learning rate must be positive, got {lr}")
        self.lr, self.b1, self.b2, self.eps, self.t = lr, b1, b2, eps, 0
        self.m = tree_map(np.zeros_like, params)    # first moments, E[g]
        self.v = tree_map(np.zeros_like, params)    # second moments, E[g²]

    def step(self, params, grads):
        """One update of every leaf θ with gradient g, in place; returns ``params``:

            m ← β₁ m + (1 − β₁) g,   v ← β₂ v + (1 − β₂) g²,   θ ← θ − lr · m̂ / (√v̂ + ε),
            with the bias corrections m̂ = m / (1 − β₁ᵗ), v̂ = v / (1 − β₂ᵗ).

        The corrections are folded into the step size and ε, as Kingma & Ba suggest (end of their Section 2):
        lr · m̂ / (√v̂ + ε) = lr_t · m / (√v + ε_t) with lr_t = lr √(1 − β₂ᵗ) / (1 − β₁ᵗ) and ε_t = ε √(1 − β₂ᵗ).

        Raises :class:`FloatingPointError`, before changing anything, if a gradient has NaN or inf values."""
        leaves = list(zip((p for _, p in tree_leaves(params)), (m for _, m in tree_leaves(self.m)),
                          (v for _, v in tree_leaves(self.v)), (g for _, g in tree_leaves(grads))))
        gs = [np.asarray(g).astype(m.dtype, copy=False) for _, m, _, g in leaves]     # in the moments' dtype
        if not all(np.isfinite(g).all() for g in gs):
            raise FloatingPointError("the gradient has NaN or inf values")
        self.t += 1
        lr_t = F32(self.lr * np.sqrt(1.0 - self.b2 ** self.t) / (1.0 - self.b1 ** self.t))
        eps_t = F32(self.eps * np.sqrt(1.0 - self.b2 ** self.t))
        for (p, m, v, _), g in zip(leaves, gs):
            m *= self.b1
            m += (1.0 - self.b1) * g
            v *= self.b2
            v += (1.0 - self.b2) * (g * g)
            p -= lr_t * m / (np.sqrt(v) + eps_t)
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


def adam_step(opt: Adam, params, loss_fn, *args, name: str = "network"):
    """One step of ``opt`` on ``loss_fn(params, *args)``, ``params`` changed in place; returns the loss before it.

    Raises FloatingPointError, changing nothing, if the loss or its gradient has NaN or inf values. The gradient
    is the loss's vjp pulled back from ones: ``value_and_grad`` for a scalar loss, and for a population's loss
    (one value per agent, ``STACKED``) each agent's own gradient in its slice."""
    vjp, loss = autograd.make_vjp(loss_fn)(params, *args)
    if not np.all(np.isfinite(loss)):
        raise FloatingPointError(f"the {name} loss is {loss}")
    try:
        opt.step(params, vjp(np.ones_like(loss)))                   # checks the gradient first
    except FloatingPointError:
        raise FloatingPointError(f"the {name} gradient has NaN or inf values") from None
    return loss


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
