"""The grader under pytest, for teachers who grade in bulk: one test per (solution file, check).

    TINYORAAC_SOLUTION=hw1/cvar.py python -m pytest --pyargs tinyoraac.coursework.checks
    TINYORAAC_SOLUTION='submissions/*/cvar.py' TINYORAAC_FAST=1 python -m pytest --pyargs tinyoraac.coursework.checks

``TINYORAAC_SOLUTION``: a path or a glob (several separated by the OS path separator, ``:`` on Linux).
``TINYORAAC_ASSIGNMENT``: the assignment, needed only when the file is not named like the student file
(``cvar.py``, ``wang_cpw.py``, ``my_risk.py``). ``TINYORAAC_FAST=1`` skips the behaviour check;
``TINYORAAC_SEED=N`` gives every file the same draws (default: fresh for each file); ``TINYORAAC_TIMEOUT=S`` is
the time limit of each student's process. Every file is graded in a process of its own, as ``grade`` does, so
nothing one submission does reaches this process or the next submission. A failing test's message is the
grader's one-line reason; a check that did not run, or that is left to the teacher (the design report), is
reported as skipped with its reason; ``-rA`` lists passes too.
"""
from __future__ import annotations

import glob
import os

import pytest

from . import for_file, grader, load
from .sandbox import TIMEOUT

SOLUTIONS = sorted({p for pattern in filter(None, os.environ.get("TINYORAAC_SOLUTION", "").split(os.pathsep))
                    for p in (glob.glob(pattern) or [pattern])})
_graded: dict = {}


def _assignment(path: str):
    name = os.environ.get("TINYORAAC_ASSIGNMENT")
    return load(name) if name else for_file(path)


def _results(path: str) -> dict:
    if path not in _graded:
        seed = os.environ.get("TINYORAAC_SEED")
        graded = grader.grade(_assignment(path).name, path, fast=os.environ.get("TINYORAAC_FAST") == "1",
                              seed=int(seed) if seed else None,
                              timeout=float(os.environ.get("TINYORAAC_TIMEOUT", TIMEOUT)))
        _graded[path] = graded.by_check()
    return _graded[path]


CASES = [(p, c) for p in SOLUTIONS for c in (_assignment(p).meta["checks"] if os.path.isfile(p) else ["loads"])]


def test_a_solution_is_given():
    assert SOLUTIONS, "nothing to grade: set TINYORAAC_SOLUTION=path/to/solution.py (a glob grades many files)"
    missing = [p for p in SOLUTIONS if not os.path.isfile(p)]
    assert not missing, f"solution file(s) not found: {missing}"


@pytest.mark.parametrize("path, check", CASES, ids=[f"{p}::{c}" for p, c in CASES])
def test_check(path, check):
    if not os.path.isfile(path):
        pytest.skip("file not found")
    r = _results(path)[check]
    if r.status == "skip":
        pytest.skip(r.reason)
    if r.status == "teacher":
        pytest.skip(f"to be read by the teacher: {r.reason}")
    if r.status == "fail":
        pytest.fail(f"{path} {check}: {r.reason}", pytrace=False)    # the grader's reason, without a traceback
