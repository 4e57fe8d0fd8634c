"""The ``contract`` check, on the records of every call the grader made (``tinyoraac/distortions.py``'s contract).

Per call, in this order, the first fault found:

* ``raises``              the call raised (its type, message and the line of the student's file);
* ``modifies its input``  the array the call was given differs afterwards (float32 and float64 inputs);
* ``returns its input``   the result is the input array itself or a view of it (``np.shares_memory``): a
                          caller who writes into τ would change u; return a new array;
* ``not an array``, ``not real numbers``, ``wrong shape``, ``NaN at u=…``, ``outside [0,1]``;
* ``non-monotone between u=… and u=…``  on the sorted one-dimensional inputs (``grid32``, ``points64``,
                          ``fine64``), a fall of more than ``TOL_CONTRACT``.

At the settings a function must support (the default, the stored and the fresh parameter values) every fault
counts. At the values the design's parameter check tries around the default, which may lie outside the
student's parameter range, only the faults no parameter value excuses count: modifying or returning the input.
"""
from __future__ import annotations

import numpy as np

from .solution import Fail, describe, label

TOL_CONTRACT = 1e-6                       # the same tolerance as distortions.check
ALWAYS = ("modifies its input", "returns its input")


def fault(rec: dict, inp: str) -> tuple[str, str] | None:
    """(short name, message) of the first fault of one call's record, or None."""
    u = rec["input"]
    if "error" in rec:
        kind, message, line = rec["error"]
        where = f" (line {line})" if line else ""
        if rec["mutated"]:
            return "modifies its input", f"modified its input u in place before raising {kind}{where}"
        return "raises", f"raised {kind}: {message}{where}"
    if rec["mutated"]:
        return "modifies its input", (f"modified the {u.dtype} array u it was given, in place; work on a copy "
                                      f"(u = np.array(u, dtype=np.float64)) or compute a new array (alpha * u)")
    if rec["aliased"]:
        return "returns its input", ("returned its input array u itself (or a view of it): τ and u share memory, "
                                     "so writing into τ would change u; return a new array (np.array(u, "
                                     "dtype=np.float64) copies)")
    if rec["type"] != "ndarray":
        return "not an array", f"returned {rec['type']}, not a NumPy array"
    if rec["values"] is None:
        if rec["dtype"] is not None and rec["shape"] == tuple(u.shape):
            return "not real numbers", f"returned dtype {rec['dtype']}; it must return real numbers"
        if rec["shape"] is None:
            return "not an array", f"returned something NumPy cannot read ({rec.get('note')})"
    if rec["shape"] != tuple(u.shape):
        return "wrong shape", (f"returned shape {rec['shape']} for input shape {tuple(u.shape)}: it must return "
                               f"one τ per u, same shape (work elementwise)")
    tau = rec["values"]
    bad = ~np.isfinite(tau)
    if bad.any():
        return f"NaN at u={u[bad].ravel()[0]:.4g}", (f"returned NaN or inf at {int(bad.sum())} of {bad.size} "
                                                     f"points (first at u = {u[bad].ravel()[0]:.4g})")
    out = (tau < -TOL_CONTRACT) | (tau > 1 + TOL_CONTRACT)
    if out.any():
        i = int(np.argmax(out.ravel()))
        return "outside [0,1]", (f"returned τ = {tau.ravel()[i]:.4g} at u = {u.ravel()[i]:.4g}: quantile levels "
                                 f"must lie in [0, 1]")
    if u.ndim == 1 and np.all(np.diff(u) >= 0):
        drop = np.diff(tau)
        if drop.min() < -TOL_CONTRACT:
            i = int(np.argmin(drop))
            a, b = f"{u[i]:.4g}", f"{u[i + 1]:.4g}"
            return f"non-monotone between u={a} and u={b}", (f"decreases between u = {a} and u = {b} (τ falls by "
                                                             f"{-drop[i]:.3g}): β must be non-decreasing")
    return None


def faults(obs, settings, only=None) -> list[tuple[str, str, str]]:
    """[(short name, message, the call)] of every faulty call of ``settings`` (``only``: these names only)."""
    found = []
    for s in settings:
        for inp, rec in obs.records(s):
            f = fault(rec, inp)
            if f and (only is None or f[0] in only):
                found.append((f[0], f[1], f"{label(s.fn, s.kwargs)} on {describe(rec['input'])}"))
    return found


def check_contract(a, obs, ctx) -> str:
    """Every call of the plan, as the module docstring says; the first fault is the reason."""
    plan, found, n_calls, warned = obs.plan, [], 0, set()
    for fn in a.meta["functions"]:
        strict = [s for s in plan.of(fn) if s.origin != "tried"]
        found += faults(obs, strict)
        found += faults(obs, plan.of(fn, ("tried",)), only=ALWAYS)
        for s in plan.of(fn):
            n_calls += len(s.inputs)
            for _, rec in obs.records(s):
                warned.update(rec.get("warnings", []))
    if found:
        name, message, where = found[0]
        same = sum(f[0] == name for f in found)
        raise Fail(f"{name}: {where} {message}" + (f" ({same} of {n_calls} calls)" if same > 1 else ""))
    ctx["contract_ok"] = True
    dtypes = sorted({str(u.dtype) for u in plan.inputs.values()})
    note = f"; warnings (not a fault): {'; '.join(sorted(warned)[:2])}" if warned else ""
    return (f"{n_calls} calls on {' and '.join(dtypes)} u of {len(plan.inputs)} shapes: same shape, τ in [0, 1], "
            f"non-decreasing, finite, input neither modified nor returned{note}")
