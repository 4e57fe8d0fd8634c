"""The agents' Adam: ``nn.Adam``'s numbers bit for bit, with temporaries that stay small on large networks.

``nn.Adam`` steps each leaf as a whole, and each of its lines makes a temporary the size of the leaf. On a large
network (the paper's VAE has 1.2M weights) such network-sized temporaries cost page faults: glibc's default
allocator hands big blocks back to the system when they are freed and faults them in again at the next step. A
step of ``ChunkedAdam`` runs leaf by leaf and, in a large leaf, ``CHUNK`` elements at a time, so that its
temporaries stay small (a step on the 1.2M-weight VAE took 13.7 ms with whole-array temporaries, 4.4 ms so, with
glibc's default allocator settings; ``benchmarks/profile_oraac.py``). Its moments m, v are pytrees of views into
two flat vectors (``_m``, ``_v``), so that a chunk is a slice of one array.

Every element gets the same operations in the same order as in ``nn.Adam``, so parameters and moments are those of
``nn.Adam`` bit for bit (``tests/math/test_nn.py``, over several steps and leaves smaller than, equal to and larger than
a chunk). ``agent.new_state`` gives every agent one per network, and the populations stack them
(``training/population.py``); ``state`` and ``load_state`` (checkpoints) are ``nn.Adam``'s.
"""
from __future__ import annotations

import numpy as np

from ..nn import F32, Adam, tree_leaves, tree_map
from ..utils import TinyOraacError


class ChunkedAdam(Adam):
    """``nn.Adam`` with its moments as views of two flat vectors and its step taken in chunks (module docstring)."""
    CHUNK = 1 << 16   # elements per pass: 256 KiB of float32

    def __init__(self, params, lr: float, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8):
        super().__init__({}, lr, b1, b2, eps)        # checks lr; the moments are made here instead
        leaves = [x for _, x in tree_leaves(params)]
        dtype = np.result_type(*leaves) if leaves else F32
        self._m, self._v = (np.zeros(sum(np.size(x) for x in leaves), dtype) for _ in range(2))   # (n,) each
        self.m, self.v = _views(params, self._m), _views(params, self._v)

    def step(self, params, grads):
        """``nn.Adam.step`` (the same update, checks and errors), ``CHUNK`` elements at a time."""
        gs = [np.ravel(x).astype(self._m.dtype, copy=False) for _, x in tree_leaves(grads)]
        # every entry checked: one pass of np.isfinite, 3.5× faster than the float64 sum once used for this
        if not all(np.isfinite(g).all() for g in gs):
            raise FloatingPointError("the gradient has NaN or inf values")
        self.t += 1
        lr_t = F32(self.lr * np.sqrt(1.0 - self.b2 ** self.t) / (1.0 - self.b1 ** self.t))
        eps_t = F32(self.eps * np.sqrt(1.0 - self.b2 ** self.t))
        i = 0
        for (_, p), g in zip(tree_leaves(params), gs):
            if not p.flags.c_contiguous:              # then reshape(-1) would copy, and the step be lost
                raise TinyOraacError("Adam.step needs contiguous parameter arrays (np.ascontiguousarray)")
            flat = p.reshape(-1)                      # a view
            for a in range(0, p.size, self.CHUNK):
                b = min(a + self.CHUNK, p.size)
                m, v, gc = self._m[i + a:i + b], self._v[i + a:i + b], g[a:b]
                m *= self.b1
                m += (1.0 - self.b1) * gc
                v *= self.b2
                v += (1.0 - self.b2) * (gc * gc)
                flat[a:b] -= lr_t * m / (np.sqrt(v) + eps_t)
            i += p.size
        return params


def _views(tree, flat):
    """A pytree shaped like ``tree`` whose leaves are consecutive views into the vector ``flat``."""
    end = [0]

    def view(x):
        end[0] += np.size(x)
        return flat[end[0] - np.size(x):end[0]].reshape(np.shape(x))
    return tree_map(view, tree)
