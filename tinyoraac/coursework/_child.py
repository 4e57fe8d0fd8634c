"""The student's process: import the solution file, make the grader's calls, send back what they returned.

    python -m tinyoraac.coursework._child          (started by ``sandbox.py``; it talks JSON lines on stdin/out)

This process holds no verdict and imports nothing of the grader: it only records. The protocol, one JSON line
each way:

1. grader → ``{"path": file, "functions": [names]}``;  child → ``{"load": ...}``: the import error, or for each
   function its signature and its keyword parameters with numeric defaults;
2. grader → ``{"inputs": {id: {"dtype", "shape", "values"}}, "calls": [[fn, {kwarg: value}, id], ...]}``;
   child → ``{"records": [...]}``, one per call: what came back (type, dtype, shape, the values as float64
   when they are real numbers), whether the input array was modified (``mutated``) or returned itself or as a
   view (``aliased``), the exception if one was raised, the warnings emitted.

Whatever the solution prints goes to stderr: the protocol has a file descriptor of its own. Every call gets a
fresh copy of its input, so one call's in-place change cannot leak into the next.
"""
from __future__ import annotations

import importlib.util
import inspect
import json
import os
import sys
import traceback
import warnings

MAX_VALUES = 200_000                         # results larger than this are described, not sent back
MEMORY_LIMIT = 4 * 2 ** 30                   # bytes of address space the student's process may use (POSIX)


def _limit_memory() -> None:
    try:
        import resource
        soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = MEMORY_LIMIT if hard == resource.RLIM_INFINITY else min(MEMORY_LIMIT, hard)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    except (ImportError, ValueError, OSError):   # not POSIX, or not allowed: the time limit still holds
        pass


def _error(e: BaseException, path: str) -> dict:
    """An exception as plain data, with the line of the student's file it came from."""
    line = None
    for frame in traceback.extract_tb(e.__traceback__):
        if os.path.abspath(frame.filename) == path:
            line = frame.lineno
    return {"type": type(e).__name__, "message": str(e)[:300], "line": line}


def load(path: str, functions: list[str]) -> tuple[dict, dict]:
    """Import ``path``; returns (the load record, {name: callable})."""
    path = os.path.abspath(path)
    spec = importlib.util.spec_from_file_location("tinyoraac_student_" + os.path.basename(path)[:-3], path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except BaseException as e:              # SystemExit included: an import that exits is a finding too
        return {"error": _error(e, path)}, {}
    record, found = {"functions": {}}, {}
    for name in functions:
        fn = getattr(module, name, None)
        if not callable(fn):
            record["functions"][name] = None
            continue
        found[name] = fn
        try:
            sig = inspect.signature(fn)
            params = {k: (float(p.default) if isinstance(p.default, (int, float)) and not isinstance(p.default, bool)
                          else None) for k, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
            text = str(sig)
        except (TypeError, ValueError):
            params, text = {}, "(...)"
        record["functions"][name] = {"signature": text, "params": params}
    return record, found


def call(np, fn, kwargs: dict, spec: dict, path: str) -> dict:
    """One call of the solution on a fresh copy of the input described by ``spec``."""
    u = np.asarray(spec["values"], dtype=spec["dtype"]).reshape(spec["shape"])
    before = u.copy()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            out = fn(u, **kwargs)
        except BaseException as e:
            return {"error": _error(e, path), "mutated": not np.array_equal(u, before), "aliased": False}
    rec = {"type": type(out).__name__, "mutated": not np.array_equal(u, before),
           "aliased": isinstance(out, np.ndarray) and np.shares_memory(out, u),
           "warnings": sorted({f"{w.category.__name__}: {w.message}"[:160] for w in caught})}
    try:
        arr = np.asarray(out)
    except Exception as e:                    # an object NumPy cannot read
        rec.update(dtype=None, shape=None, values=None, note=f"np.asarray failed: {type(e).__name__}: {e}"[:200])
        return rec
    rec.update(dtype=str(arr.dtype), shape=list(arr.shape), values=None)
    real = np.issubdtype(arr.dtype, np.number) and not np.iscomplexobj(arr)
    if real and arr.size <= MAX_VALUES:
        rec["values"] = [float(x) for x in arr.astype(np.float64).ravel()]
    return rec


def main() -> None:
    proto = os.fdopen(os.dup(1), "w", encoding="utf-8")   # the protocol's own descriptor ...
    os.dup2(2, 1)                                         # ... and the solution's prints go to stderr
    sys.stdout = sys.stderr
    _limit_memory()
    request = json.loads(sys.stdin.readline())
    path = os.path.abspath(request["path"])
    record, fns = load(path, request["functions"])
    proto.write(json.dumps({"load": record}) + "\n")
    proto.flush()
    if not fns or len(fns) < len(request["functions"]):
        return
    line = sys.stdin.readline()
    if not line:
        return
    import numpy as np                        # after the import of the solution: its own numpy is this one
    request = json.loads(line)
    records = [call(np, fns[fn], kwargs, request["inputs"][key], path) for fn, kwargs, key in request["calls"]]
    proto.write(json.dumps({"records": records}) + "\n")
    proto.flush()


if __name__ == "__main__":
    main()
