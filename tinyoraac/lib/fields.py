"""Config fields that say what they are: a help line and a domain, read by one checker and by the command lines.

A config is a dataclass whose fields are made with :func:`setting`::

    @dataclass
    class Config:
        gamma: float = setting(0.99, "discount factor γ", within=(0, 1))
        batch_size: int = setting(256, "B, transitions per update", at_least=1)
        actor_hidden: tuple = setting((64, 64), "hidden layers of the actor", at_least=1)   # each width ≥ 1

The metadata is the one statement of a field's meaning and domain:

* :func:`check` refuses a config whose fields leave their domains, with a :class:`TinyOraacError` naming the field,
  the domain and the value (configs call it in ``__post_init__``, so a wrong setting fails before any work);
* :func:`help_of` gives each field's help line, which ``lib/cli.py`` prints with ``--help`` (and the domain);
* ``lib/cli.py`` converts ``--set KEY=VALUE`` by the field's annotation.

Domains: ``at_least=n`` (≥ n; a whole number unless the field is a float; each element of a tuple of sizes), ``above=x``
(a number > x), ``within=(a, b)`` (a ≤ value ≤ b; ``open_low=True``: a < value), ``choices=(...)``. A field whose
annotation allows None (``int | None``) also takes None, which means "the default" its help line names.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import typing

from ..utils import TinyOraacError

_KEY = "tinyoraac"


def setting(default=dataclasses.MISSING, help: str = "", *, factory=dataclasses.MISSING, at_least=None, above=None,
            within=None, open_low: bool = False, choices=None):
    """A dataclass field with a help line and a domain (the module docstring lists the domains)."""
    meta = {_KEY: dict(help=help, at_least=at_least, above=above, within=within, open_low=open_low,
                       choices=None if choices is None else tuple(choices))}
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _meta(f: dataclasses.Field) -> dict:
    return f.metadata.get(_KEY, {})


def help_of(cls) -> dict[str, str]:
    """``{field: its help line}`` of a config class (fields made without :func:`setting` are left out)."""
    return {f.name: _meta(f)["help"] for f in dataclasses.fields(cls) if _meta(f).get("help")}


def domain_of(f: dataclasses.Field, whole: bool = True) -> str | None:
    """A field's domain in words ("a whole number ≥ 1", "in (0, 1]", "one of 'a', 'b'"), or None if it has none;
    ``whole``: the field counts something (``at_least`` then asks for a whole number)."""
    m = _meta(f)
    if m.get("choices") is not None:
        return "one of " + ", ".join(repr(c) for c in m["choices"])
    if m.get("within") is not None:
        a, b = m["within"]
        return f"in {'(' if m['open_low'] else '['}{a:g}, {b:g}]"
    if m.get("above") is not None:
        return "positive" if m["above"] == 0 else f"> {m['above']:g}"
    if m.get("at_least") is not None:
        n = m["at_least"]
        return (f"a whole number ≥ {n}" if n == 0 else f"a whole number of at least {n}") if whole else f"≥ {n:g}"
    return None


def _number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _fits(m: dict, x, whole: bool) -> bool:
    """Does the single value ``x`` lie in the domain ``m`` (``whole``: and is it a whole number, for ``at_least``)?"""
    if m.get("choices") is not None:
        return x in m["choices"]
    if not _number(x) or not math.isfinite(x):
        return False
    if m.get("at_least") is not None:
        return (float(x).is_integer() or not whole) and x >= m["at_least"]
    if m.get("above") is not None:
        return x > m["above"]
    a, b = m["within"]
    return (a < x if m["open_low"] else a <= x) and x <= b


def check(config, what: str = "") -> None:
    """Refuse ``config`` unless every field made by :func:`setting` lies in its domain: a :class:`TinyOraacError`
    ``"{what}{name} must be {domain}, got {value!r}"`` for the first that does not. A tuple field (layer widths)
    checks each element (empty: no layers); None passes where the annotation allows it."""
    hints = typing.get_type_hints(type(config))
    for f in dataclasses.fields(config):
        m = _meta(f)
        hint = hints.get(f.name)
        whole = not (hint is float or float in typing.get_args(hint))
        words = domain_of(f, whole)
        if words is None:
            continue
        value = getattr(config, f.name)
        if value is None and type(None) in typing.get_args(hint):
            continue
        many = isinstance(value, (list, tuple)) and m.get("choices") is None
        if not all(_fits(m, x, whole) for x in (value if many else [value])):
            words = f"a list of layer widths, each {words}" if many else words
            raise TinyOraacError(f"{what}{f.name} must be {words}, got {value!r}")


__all__ = ["setting", "help_of", "domain_of", "check"]
