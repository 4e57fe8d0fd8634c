"""Run a student's file in a process of its own, with a time limit, and bring back plain data.

The grader never imports a solution. :class:`Session` starts ``python -m tinyoraac.coursework._child`` in a new
process group (its own session, so a solution that starts processes is stopped with it), sends it the file and
then the calls the grader chose, and reads back JSON: numbers, strings, lists. Nothing the solution does in its
process (replacing the grader's functions, patching NumPy, printing fake reports) reaches the grader's process,
and each graded file gets a new process. The time limit covers the import and all the calls; when it runs out,
the process group is killed and :class:`SandboxError` says so.

This is isolation of Python state, not a security sandbox: the process runs with the grader's user rights (it
can read and write that user's files). Grade untrusted code in a throw-away container or account.
"""
from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

TIMEOUT = 60.0              # seconds for the import and the calls together (``--timeout``)
STDERR_KEPT = 2000          # characters of the solution's stderr kept for messages


class SandboxError(Exception):
    """The student's process timed out, crashed or answered something that is not the protocol."""


def _env() -> dict:
    """The child's environment: this one, one BLAS thread, no bytecode files, and this copy of tinyoraac first
    on the path (an editable install and a worktree then agree)."""
    root = str(Path(__file__).resolve().parents[2])           # the folder that holds tinyoraac/
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYTHONDONTWRITEBYTECODE": "1", "PYTHONUNBUFFERED": "1"}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))
    return env


def _pump(stream, q: queue.Queue | None, keep: list) -> None:
    """Read ``stream`` to its end: lines into ``q`` (stdout), or the last characters into ``keep`` (stderr)."""
    for line in iter(stream.readline, ""):
        if q is not None:
            q.put(line)
        else:
            keep.append(line)
            while sum(map(len, keep)) > 4 * STDERR_KEPT and len(keep) > 1:
                keep.pop(0)
    if q is not None:
        q.put(None)                          # end of output


class Session:
    """One student's process: ``load()`` once, then ``run(inputs, calls)`` once. Use it as a context manager."""

    def __init__(self, path: str | Path, functions: list[str], timeout: float = TIMEOUT):
        self.path, self.functions, self.timeout = str(Path(path).resolve()), list(functions), float(timeout)
        self.proc = None

    def __enter__(self) -> "Session":
        self.deadline = time.monotonic() + self.timeout
        self.proc = subprocess.Popen([sys.executable, "-m", "tinyoraac.coursework._child"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8",
                                     errors="replace", env=_env(), cwd=str(Path(self.path).parent),
                                     start_new_session=True)
        self.lines, self.stderr = queue.Queue(), []
        for stream, q in ((self.proc.stdout, self.lines), (self.proc.stderr, None)):
            threading.Thread(target=_pump, args=(stream, q, self.stderr), daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        self.kill()

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                self.proc.kill()
            self.proc.wait()

    # -------------------------------------------------------------------------------------------------------
    def _send(self, message: dict) -> None:
        try:
            self.proc.stdin.write(json.dumps(message) + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass                              # the child is gone: _receive says how

    def _receive(self, what: str) -> dict:
        try:
            line = self.lines.get(timeout=max(0.0, self.deadline - time.monotonic()))
        except queue.Empty:
            self.kill()
            raise SandboxError(f"timed out after {self.timeout:g} s while {what} (an endless loop, or very slow "
                               f"code; the limit is --timeout)") from None
        if line is None:
            self.proc.wait()
            tail = "".join(self.stderr)[-STDERR_KEPT:].strip().splitlines()[-3:]
            raise SandboxError(f"the solution's process ended while {what} (exit status {self.proc.returncode}"
                               + (f"; it printed: {' | '.join(tail)}" if tail else "")
                               + "): does the file call sys.exit or os._exit, or run out of memory?")
        try:
            return json.loads(line)
        except ValueError:
            raise SandboxError(f"the solution's process answered something that is not the grader's protocol "
                               f"while {what}") from None

    def load(self) -> dict:
        """``{"error": {...}}`` or ``{"functions": {name: None | {"signature", "params"}}}``."""
        self._send({"path": self.path, "functions": self.functions})
        msg = self._receive("importing the file")
        rec = msg.get("load") if isinstance(msg, dict) else None
        try:
            return _checked_load(rec, self.functions)
        except (AttributeError, KeyError, TypeError, ValueError):
            raise SandboxError("the solution's process answered something that is not the grader's protocol "
                               "while importing the file") from None

    def run(self, inputs: dict[str, np.ndarray], calls: list[tuple[str, dict, str]]) -> list[dict]:
        """Make ``calls`` ([(function, kwargs, input id)]) on ``inputs``; one record per call, validated."""
        wire = {k: {"dtype": str(u.dtype), "shape": list(u.shape), "values": u.astype(np.float64).ravel().tolist()}
                for k, u in inputs.items()}
        self._send({"inputs": wire, "calls": [[fn, kw, key] for fn, kw, key in calls]})
        msg = self._receive(f"making the grader's {len(calls)} calls")
        records = msg.get("records") if isinstance(msg, dict) else None
        if not isinstance(records, list) or len(records) != len(calls) or not all(isinstance(r, dict) for r in records):
            raise SandboxError("the solution's process answered something that is not the grader's protocol")
        try:
            return [_checked(r, inputs[key]) for r, (_, _, key) in zip(records, calls)]
        except (AttributeError, KeyError, TypeError, ValueError):
            raise SandboxError("the solution's process answered something that is not the grader's protocol "
                               "while making the grader's calls") from None


def _checked_load(rec: dict, functions: list[str]) -> dict:
    """The load record rebuilt from plain types (a malformed one raises)."""
    if "error" in rec:
        e = rec["error"]
        return {"error": {"type": str(e["type"]), "message": str(e["message"]),
                          "line": None if e.get("line") is None else int(e["line"])}}
    out = {}
    for fn in functions:
        f = rec["functions"][fn]
        out[fn] = None if f is None else {
            "signature": str(f["signature"]),
            "params": {str(k): None if v is None else float(v) for k, v in dict(f["params"]).items()}}
    return {"functions": out}


def _checked(r: dict, u: np.ndarray) -> dict:
    """A record with its values as a float64 array of the shape it claims (or None): malformed data is refused."""
    out = {"mutated": bool(r.get("mutated")), "aliased": bool(r.get("aliased")), "input": u,
           "warnings": [str(w) for w in r.get("warnings", [])][:5]}
    if "error" in r:
        e = r["error"] if isinstance(r["error"], dict) else {}
        line = e.get("line")
        out["error"] = (str(e.get("type", "Exception")), str(e.get("message", "")), None if line is None else int(line))
        return out
    out.update(type=str(r.get("type")), dtype=None if r.get("dtype") is None else str(r["dtype"]),
               shape=None if r.get("shape") is None else tuple(int(s) for s in r["shape"]), values=None,
               note=r.get("note"))
    if r.get("values") is not None and out["shape"] is not None:
        values = np.asarray(r["values"], dtype=np.float64)
        if values.size != int(np.prod(out["shape"])):
            raise SandboxError("the solution's process sent values that do not fit their shape")
        out["values"] = values.reshape(out["shape"])
    return out
