"""How a checked distortion (``distortions.Distortion``) is pickled and copied: as the spec that rebuilds it.

A distortion is checked once, by the first config that receives it, and never changes afterwards. So:

* ``copy.copy`` and ``copy.deepcopy`` give the object itself: copies of a config (``dataclasses.replace``, a
  sweep's configs) share it, and a distortion from a ``file.py`` is not run again;
* pickling, which sends it into the sweep's worker processes, sends a spec string's distortion as that string,
  rebuilt there by the class's ``rebuild`` (``distortions.get``: a file's function is loaded again in the worker),
  and a Python callable as the callable and its label.

``tests/math/test_distortions.py`` checks both; the population and sweep tests send distortions to workers.
"""
from __future__ import annotations


class BySpec:
    """What a checked distortion adds to pickling and copying. A subclass has ``beta``, ``spec`` and
    ``from_string`` attributes, takes ``(beta, spec)`` in its constructor and has a static ``rebuild(spec)``."""

    def __reduce__(self):  # a distortion given by a spec string crosses into worker processes as that string
        return (type(self).rebuild, (self.spec,)) if self.from_string else (type(self), (self.beta, self.spec))

    def __copy__(self):    # checked and never changed: copies of a config share it (a file is not run again)
        return self

    def __deepcopy__(self, memo):
        return self
