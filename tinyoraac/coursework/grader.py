"""The grader: run a student's file in a process of its own, judge what it returns in this one.

    python -m tinyoraac.coursework grade cvar path/to/cvar.py [--fast] [--seed N] [--timeout S]

One grading run: ``sandbox.Session`` imports the file in a new process (time limit ``--timeout``), the grader
draws this run's parameter values and u arrays (``plan.py``, seed printed in the report), the process makes
those calls and sends back the τ arrays, and every verdict below is computed here from those numbers and the
grader's own formulas (``formulas.py``). Checks, in order (``assignment.json`` lists those an assignment uses):

* ``loads``       the file imports and defines the functions, with the keyword parameter the assignment names;
* ``contract``    every call: shape, range [0, 1], non-decreasing, finite, input neither modified nor returned
                  (float32 and float64 inputs; ``contract.py``);
* ``reference``   τ at the default, the stored and the fresh parameter values, on every input, against the
                  formula (``TOL``), with a diagnosis of the usual faults (stub, parameter ignored, clipped or
                  sign-flipped, upper tail; the search for the value a τ belongs to ends after a time limit);
* ``parameter``   the default is the asked one, and another value changes τ by more than ``MIN_CHANGE`` on at
                  least ``MIN_SHARE`` of the u (``solution.py``; ``design``: any numeric keyword parameter);
* ``risk_averse``, ``behaviour``, ``report``: see ``design.py`` (``behaviour``, the slow one, is not run once the
  formula has failed ``reference``: the grade of a wrong formula comes back in seconds).

``grade`` returns a :class:`Grading`; ``format_report`` prints one line per check (✓ passed, ✗ failed, – not
run, ? to be read by the teacher) and a verdict that says PASSED only when every check ran.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..utils import TinyOraacError
from . import design, formulas, load as load_assignment, plan as planning
from .contract import check_contract
from .sandbox import TIMEOUT, SandboxError, Session
from .solution import MIN_SHARE, Fail, Observed, Result, describe, label

TOL = 1e-4                      # |τ − τ_formula| allowed (float32 outputs are fine)
DIAGNOSIS_SECONDS = 10.0        # the diagnosis of a wrong τ looks for the parameter value it belongs to this long


def check_loads(a, obs, ctx) -> str:
    for fn, spec in a.meta["functions"].items():
        param, sig = spec["param"], obs.loaded["functions"][fn]["signature"]
        if param and param not in obs.params(fn):
            raise Fail(f"{fn}{sig} has no keyword parameter {param}: write def {fn}(u, {param}={spec['default']:g})")
    return "; ".join(f"{fn}{obs.loaded['functions'][fn]['signature']}" for fn in a.meta["functions"])


# ---------------------------------------------------------------------------------------------------------------
# reference: τ against the grader's formula at every setting and input
# ---------------------------------------------------------------------------------------------------------------
def _error(tau, expected) -> float:
    """Largest |τ − expected| (inf for a NaN, a missing or a misshapen τ)."""
    if tau is None or tau.shape != expected.shape:
        return np.inf
    d = np.abs(tau - expected)
    return float(np.max(np.where(np.isfinite(d), d, np.inf))) if d.size else 0.0


def _is_identity(obs, fn: str) -> bool:
    """τ = u at every call of ``fn`` the grader made (within TOL): the stub's placeholder."""
    for s in obs.plan.of(fn):
        for inp, rec in obs.records(s):
            if _error(obs.values(fn, s.kwargs, inp), rec["input"].astype(np.float64)) >= TOL:
                return False
    return True


def _match(formula, u: np.ndarray, tau: np.ndarray, value: float, deadline: float) -> float | None:
    """Another parameter value at which the formula gives ``tau`` on ``u`` (a clipped, rounded, ignored or
    sign-flipped parameter), or None; of several within TOL the closest (at a small value many are). Candidates:
    the default, −value, then ``Param.scan``, tried until one is exact or the clock passes ``deadline``."""
    p = formula.param
    probe = np.linspace(0, u.size - 1, 11).astype(int)           # screen on 11 of the points first
    best, best_error = None, TOL
    for other in dict.fromkeys([p.default, -value] + p.scan()):
        if time.monotonic() > deadline:
            break
        if other != value and _error(tau.ravel()[probe], formula(u.ravel()[probe], other)) < best_error:
            error = _error(tau, formula(u, other))
            if error < best_error:
                best, best_error = other, error
                if error < 1e-12:
                    break
    return best


def _diagnose(obs, formula, wrong: list) -> str:
    """Why τ differs from the formula at the ``wrong`` [(setting, input, value)]: the parameter ignored (every
    wrong setting gives the default's τ), of the wrong sign (every one gives −value's), another value's, the
    upper tail, else the worst point of the first. The search of other values ends after DIAGNOSIS_SECONDS."""
    deadline = time.monotonic() + DIAGNOSIS_SECONDS
    text = _diagnosis(obs, formula, wrong, deadline)
    if time.monotonic() > deadline:
        text += (f" (the search for the value of {formula.param.name} this τ belongs to stopped after "
                 f"{DIAGNOSIS_SECONDS:g} s)")
    return text


def _diagnosis(obs, formula, wrong: list, deadline: float) -> str:
    p, (s, inp, value) = formula.param, wrong[0]
    u = obs.plan.inputs[inp]
    tau = obs.values(s.fn, s.kwargs, inp)
    if tau is None:
        return f"{label(s.fn, s.kwargs)} gave no usable τ on {describe(u)} (see the contract check)"
    matches = []                                # per wrong setting: the parameter value its τ belongs to
    for w, i, v in wrong:
        t = obs.values(w.fn, w.kwargs, i)
        matches.append(None if t is None else _match(formula, obs.plan.inputs[i], t, v, deadline))
    if len(wrong) == 1 and s.origin == "default" and matches[0] is not None:
        return (f"called without {p.name} it gives the values of {p.name}={matches[0]:.4g}; the default must be "
                f"{p.name}={p.default:g}")
    if all(m == p.default for m in matches):
        return f"{p.name} ignored: {p.name}={value:.4g} gives the values of the default {p.name}={p.default:g}"
    if all(m is not None and m == -v for m, (_, _, v) in zip(matches, wrong)):
        return (f"wrong sign of {p.name}: {p.name}={value:.4g} gives the values of {p.name}={-value:.4g}; check "
                f"the sign in the formula")
    if matches[0] is not None:
        return (f"{p.name}={value:.4g} gives the values of {p.name}={matches[0]:.4g}: is {p.name} clipped, rounded "
                f"or replaced?")
    expected = formula(u, value)
    if _error(tau, 1.0 - formula(1.0 - u, value)) < TOL:
        i = int(np.argmin(u.ravel()))
        return (f"upper tail instead of lower: τ covers the best outcomes (τ near 1), it should cover the worst "
                f"({p.name}={value:.4g}: at u={u.ravel()[i]:.3g} τ should be {expected.ravel()[i]:.3g}, got "
                f"{tau.ravel()[i]:.3g})")
    err = np.where(np.isfinite(tau), np.abs(tau - expected), np.inf).ravel()
    i = int(np.argmax(err))
    where = "" if inp == "points64" else f" of {describe(u)}"
    return (f"wrong value at u={u.ravel()[i]:.4g}{where} ({p.name}={value:.4g}): τ = {tau.ravel()[i]:.6g}, expected "
            f"{expected.ravel()[i]:.6g} (largest error of {u.size} points)")


def check_reference(a, obs, ctx) -> str:
    counts = []
    for fn, formula in formulas.of(a.name).items():
        p, settings = formula.param, obs.plan.of(fn)
        if _is_identity(obs, fn):
            raise Fail(f"{fn}: returns u unchanged at every value of {p.name} tried, the risk-neutral placeholder "
                       f"of the stub: write your code under # YOUR CODE HERE")
        wrong = []                              # [(setting, its first wrong input, the parameter value)]
        for s in settings:
            value = s.kwargs.get(p.name, p.default)
            bad = [inp for inp, rec in obs.records(s)
                   if _error(obs.values(fn, s.kwargs, inp), formula(rec["input"], value)) >= TOL]
            if bad:
                wrong.append((s, "points64" if "points64" in bad else bad[0], value))
        if wrong:
            msg = f"{fn}: {_diagnose(obs, formula, wrong)}"
            values = sorted({v for _, _, v in wrong})
            msg += f"; wrong at {len(values)} of {len({s.kwargs.get(p.name, p.default) for s in settings})} values " \
                   f"of {p.name} ({', '.join(f'{v:.4g}' for v in values[:6])}{', …' if len(values) > 6 else ''})"
            if all(s.origin == "fresh" for s, _, _ in wrong):
                msg += (", right at the stored ones: the grader checks the formula at values drawn fresh for each "
                        "run, not only the numbers of reference.json")
            raise Fail(msg)
        n_fresh = len(obs.plan.of(fn, ("fresh",)))
        counts.append(f"{fn} at {len(settings)} settings of {p.name} ({len(p.stored)} stored, {n_fresh} drawn "
                      f"fresh)")
    n_points = sum(obs.plan.inputs[i].size for i in planning.CONTRACT_INPUTS)
    return f"τ matches the formula within {TOL:g} on {n_points} u per setting: {'; '.join(counts)}"


# ---------------------------------------------------------------------------------------------------------------
# parameter: the default is the asked one; another value changes τ over a range of u
# ---------------------------------------------------------------------------------------------------------------
def check_parameter(a, obs, ctx) -> str:
    reasons = []
    for fn, spec in a.meta["functions"].items():
        if spec["param"] is None:
            reasons.append(design.parameter_reason(obs, fn))
            continue
        name, want, have = spec["param"], spec["default"], obs.params(fn).get(spec["param"])
        if have is None or abs(have - want) > 1e-12:
            raise Fail(f"{fn}: the default is {name}={have}; the assignment asks for {name}={want:g}")
        shares = {s.kwargs[name]: obs.share_changed(fn, s.kwargs) for s in obs.plan.of(fn, ("stored", "fresh"))
                  if s.kwargs[name] != want}
        best = max(shares, key=lambda v: shares[v] or 0.0)
        if not (shares[best] or 0.0) >= MIN_SHARE:
            raise Fail(f"{fn}: {name} ignored: τ is the same whatever {name} is (tried {len(shares)} values, "
                       f"e.g. {name}={best:.4g}: τ changed on {100 * (shares[best] or 0):.0f}% of u)")
        reasons.append(f"{fn}: default {name}={want:g}; {name}={best:.4g} changes τ on {100 * shares[best]:.0f}% "
                       f"of u")
    return "; ".join(reasons)


CHECKS = {"loads": check_loads, "contract": check_contract, "reference": check_reference,
          "parameter": check_parameter, "risk_averse": design.check_risk_averse,
          "behaviour": design.check_behaviour, "report": design.check_report}


# ---------------------------------------------------------------------------------------------------------------
# Running and printing
# ---------------------------------------------------------------------------------------------------------------
@dataclass
class Grading:
    """One grading run: the results, and what is needed to repeat it (``seed``) or read it (``fresh``)."""
    name: str
    path: str
    results: list = field(default_factory=list)
    seed: int | None = None
    fresh: dict = field(default_factory=dict)      # fn -> the parameter values drawn fresh for this run
    seconds: float = 0.0

    def __iter__(self):
        return iter(self.results)

    def by_check(self) -> dict:
        return {r.check: r for r in self.results}


def _load_fault(a, path, loaded: dict) -> str | None:
    if "error" in loaded:
        kind, message, line = (loaded["error"].get(k) for k in ("type", "message", "line"))
        return f"importing {path} failed: {kind}: {message}" + (f" (line {line})" if line else "")
    missing = [fn for fn, rec in loaded["functions"].items() if rec is None]
    if missing:
        return (f"{path} has no function {', '.join(repr(m) for m in missing)} (the assignment asks for "
                f"{', '.join(a.meta['functions'])})")
    return None


def grade(name: str, path, fast: bool = False, seed: int | None = None, timeout: float = TIMEOUT) -> Grading:
    """Grade the student's file ``path`` for assignment ``name``; ``seed`` repeats a run's draws exactly."""
    a = load_assignment(name)
    if not isinstance(path, (str, Path)):
        raise TinyOraacError(f"grade takes the path of the student's file (e.g. hw/{a.student_file}), not "
                             f"{type(path).__name__}: the grader runs the file in a process of its own")
    if not Path(path).is_file():
        raise TinyOraacError(f"solution file {path} not found")
    if not timeout > 0:
        raise TinyOraacError(f"the time limit must be positive, got --timeout {timeout}")
    t0, checks, g = time.time(), a.meta["checks"], Grading(name, str(path))
    rest = lambda why, done: [Result(c, "skip", why) for c in checks if c not in done]   # noqa: E731
    with Session(path, list(a.meta["functions"]), timeout) as session:
        try:
            loaded = session.load()
            fault = _load_fault(a, path, loaded)
        except SandboxError as e:
            fault = str(e)
        if fault:
            g.results = [Result("loads", "fail", fault)] + rest("not run: the solution did not load", {"loads"})
            return g
        plan = planning.make(a, loaded, seed)
        g.seed = plan.seed
        g.fresh = {fn: [s.kwargs[k] for s in plan.of(fn, ("fresh",)) for k in s.kwargs] for fn in a.meta["functions"]}
        try:
            records = session.run(plan.inputs, plan.calls())
        except SandboxError as e:
            g.results = [Result("loads", "pass", check_loads(a, Observed(plan, loaded, []), {})),
                         Result("contract", "fail", str(e))] + rest("not run: the solution's process did not answer",
                                                                     {"loads", "contract"})
            return g
    obs, ctx = Observed(plan, loaded, records), {"fast": fast, "path": Path(path)}
    for check in checks:
        try:
            reason, status = CHECKS[check](a, obs, ctx), "pass"
            for prefix in ("SKIP: ", "TEACHER: "):          # a check that did not run, or left to the teacher
                if reason.startswith(prefix):
                    reason, status = reason[len(prefix):], prefix[:-2].lower()
            g.results.append(Result(check, status, reason))
        except Fail as e:
            g.results.append(Result(check, "fail", str(e)))
            ctx.setdefault("failed", []).append(check)
    g.seconds = time.time() - t0
    return g


def verdict(g: Grading) -> str:
    """"failed" (a check failed), "incomplete" (none failed, some did not run) or "passed"."""
    statuses = {r.status for r in g.results}
    return "failed" if "fail" in statuses else "incomplete" if "skip" in statuses else "passed"


def passed(g: Grading) -> bool:
    return verdict(g) == "passed"


def format_report(g: Grading) -> str:
    """The readable report: a header (with the seed that repeats the run), one line per check, a verdict."""
    marks = {"pass": "✓", "fail": "✗", "skip": "–", "teacher": "?"}
    lines = [f"assignment {g.name!r}: {g.path}"]
    if g.seed is not None:
        drawn = "; ".join(f"{fn}: {', '.join(f'{v:.4g}' for v in vs)}" for fn, vs in g.fresh.items() if vs)
        lines.append(f"  grading seed {g.seed}" + (f" (values drawn fresh: {drawn})" if drawn else "")
                     + f"; repeat this run with --seed {g.seed}")
    lines += [f"  {marks[r.status]} {r.check:<12} {r.reason}" for r in g.results]
    by = {s: [r.check for r in g.results if r.status == s] for s in marks}
    teacher = f"; to be read by the teacher: {', '.join(by['teacher'])}" if by["teacher"] else ""
    v = verdict(g)
    if v == "failed":
        lines.append(f"FAILED {len(by['fail'])} of {len(g.results)} checks: {', '.join(by['fail'])}"
                     + (f" (not run: {', '.join(by['skip'])})" if by["skip"] else ""))
    elif v == "incomplete":
        lines.append(f"NOT GRADED IN FULL: {len(by['pass'])} checks passed, not run: {', '.join(by['skip'])}"
                     f"{teacher} (run without --fast for a grade)")
    else:
        lines.append(f"PASSED: all {len(by['pass'])} automatic checks{teacher}")
    return "\n".join(lines)
