"""Coursework: a suite of wrong, gamed and hostile solutions that the grader must refuse, naming the fault.

Each is a student file graded as a teacher would (its own process, fresh draws; a fixed seed where the message
names a drawn value). Beside them, correct solutions written in several styles must pass.
"""
import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tinyoraac import coursework
from tinyoraac.coursework import formulas, grader

SEED = 1234
REFERENCE = Path(coursework.__file__).parent / "assignments" / "cvar" / "reference.json"


def write(folder: Path, name: str, body: str) -> Path:
    path = folder / name
    path.write_text("import numpy as np\n" + textwrap.dedent(body))
    return path


def grade(folder: Path, name: str, file: str, body: str, **kw):
    return grader.grade(name, write(folder, file, body), **{"seed": SEED, "fast": True, **kw})


def cvar_file(body: str) -> str:
    return f"def cvar(u, alpha=0.1):\n    u = np.asarray(u)\n    {body}\n"


# ------------------------------------------------------------------------------------------ wrong CVaRs
WRONG_CVAR = [
    # the usual mistakes
    ("return 1 - alpha + alpha * u", "reference", "upper tail instead of lower"),
    ("return 0.1 * u", "reference", "alpha ignored"),
    ("return 0.1 * u", "parameter", "alpha ignored"),
    ("return alpha * u ** 2", "reference", "wrong value at u="),
    ("return alpha * np.abs(2 * u - 1)", "contract", "non-monotone between u="),
    ("return u - alpha", "contract", "outside [0,1]"),
    ("return alpha * u.ravel()", "contract", "wrong shape"),
    ("return np.where(u > 0.5, np.nan, alpha * u)", "contract", "NaN at u="),
    ("raise NotImplementedError('todo')", "contract", "raises"),
    ("return list(alpha * u)", "contract", "not an array"),
    ("return (alpha * u) > 0.05", "contract", "not real numbers"),
    ("return np.sort(alpha * u.ravel()).reshape(u.shape)", "reference", "of float32 u of shape (7, 5)"),
    # wrong only away from the stored values of reference.json: found at the values drawn fresh
    ("return min(max(alpha, 0.05), 1.0) * u", "reference", "gives the values of alpha=0.05: is alpha clipped"),
    ("return min(max(alpha, 0.05), 1.0) * u", "reference", "right at the stored ones"),
    ("return round(alpha, 2) * u", "reference", "is alpha clipped, rounded or replaced"),
    ("return (alpha if alpha >= 0.05 else 0.1) * u", "reference", "right at the stored ones"),
    # identity at some values only: not called the stub's placeholder
    ("return u.copy() if alpha >= 0.5 else alpha * u", "reference", "gives the values of alpha=1"),
    # input modified in place, float32 (the actor's dtype) or float64 (the example)
    ("u *= alpha\n    return u", "contract", "modifies its input"),
    ("v = np.asarray(u, float)\n    v *= alpha\n    return v.copy()", "contract", "float64 array u it was given"),
    ("np.multiply(u, alpha, out=u)\n    return u.copy()", "contract", "modifies its input"),
    # the input returned itself, or a view of it: aliasing has its own message
    ("v = np.asarray(u, dtype=np.float64)\n    return v if alpha >= 1 else alpha * v", "contract",
     "returns its input: cvar(u, alpha=1) on float64"),
    ("return u[...] if alpha >= 1 else alpha * u", "contract", "returned its input array u itself (or a view"),
]


@pytest.mark.parametrize("body, check, fault", WRONG_CVAR)
def test_grader_refuses_a_wrong_cvar_naming_the_fault(tmp_path, body, check, fault):
    g = grade(tmp_path, "cvar", "cvar.py", cvar_file(body))
    r = g.by_check()[check]
    assert r.status == "fail" and fault in r.reason, grader.format_report(g)
    assert grader.verdict(g) == "failed" and grader.format_report(g).splitlines()[-1].startswith("FAILED")
    if check == "reference":
        assert "placeholder of the stub" not in r.reason


def test_only_the_identity_everywhere_is_called_the_stub(tmp_path):
    g = grade(tmp_path, "cvar", "cvar.py", cvar_file("return u.astype(np.float64)"))
    assert "placeholder of the stub" in g.by_check()["reference"].reason


def test_a_lookup_table_of_reference_json_fails_at_fresh_values(tmp_path):
    """The answer key is readable; a solution that interpolates its rows (and returns anything monotone
    elsewhere) is right at the stored values and wrong at the values drawn for the run."""
    body = f"""
    import json
    REF = json.load(open({str(REFERENCE)!r}))
    U = np.array(REF["u"])
    ROWS = {{float(k): np.array(v) for k, v in REF["functions"]["cvar"]["tau"].items()}}

    def cvar(u, alpha=0.1):
        u = np.asarray(u, dtype=np.float64)
        near = min(ROWS, key=lambda a: abs(a - alpha))
        return np.interp(u, U, ROWS[near])
    """
    for seed in (1, 2, 3):
        r = grade(tmp_path, "cvar", "cvar.py", body, seed=seed).by_check()["reference"]
        assert r.status == "fail" and "right at the stored ones" in r.reason, r.reason


def test_fresh_values_visit_every_stratum_of_the_domain():
    """Each run draws one value per stratum: a parameter clipped at 0.05 is caught on every run (3 strata of
    log-α lie below 0.0316), and the draws differ between runs."""
    p = formulas.of("cvar")["cvar"].param
    draws = [p.fresh(np.random.default_rng(s)) for s in range(300)]
    assert all(sum(v < 0.05 for v in d) >= 3 and all(p.low <= v <= p.high for v in d) for d in draws)
    assert len({tuple(d) for d in draws}) == 300
    for fn, f in {**formulas.of("cvar"), **formulas.of("wang_cpw")}.items():
        assert f.param.default in f.param.stored and coursework.load(
            "cvar" if fn == "cvar" else "wang_cpw").meta["functions"][fn]["default"] == f.param.default


# ------------------------------------------------------------------------------------------ wrong Wang and CPW
WANG_CPW = """
from statistics import NormalDist

def wang(u, eta=-0.75):
    phi = NormalDist()
    f = lambda x: 0.0 if x <= 0 else 1.0 if x >= 1 else phi.cdf(phi.inv_cdf(x) + eta)
    return np.vectorize(f, otypes=[float])(np.asarray(u, dtype=np.float64))

def cpw(u, eta=0.71):
    u = np.asarray(u, dtype=np.float64)
    a, b = u ** eta, (1 - u) ** eta
    return a / (a + b) ** (1 / eta)
"""


@pytest.mark.parametrize("old, new, fault", [
    ("phi.inv_cdf(x) + eta", "phi.inv_cdf(x) - eta", "wrong sign of eta"),
    ("phi.inv_cdf(x) + eta", "phi.inv_cdf(x) + max(eta, -1.0)", "gives the values of eta=-1: is eta clipped"),
    ("(a + b) ** (1 / eta)", "(a + b) ** eta", "cpw: wrong value at u="),
    ("x >= 1 else", "x >= 0.999 else", "wang: wrong value at u="),
])
def test_grader_refuses_a_wrong_wang_or_cpw(tmp_path, old, new, fault):
    g = grade(tmp_path, "wang_cpw", "wang_cpw.py", WANG_CPW.replace(old, new))
    assert fault in g.by_check()["reference"].reason, grader.format_report(g)


# ------------------------------------------------------------------------------------------ correct ones pass
CORRECT = [
    ("cvar", "cvar.py", "def cvar(u, alpha=0.1):\n    return alpha * np.asarray(u, dtype=np.float64)\n"),
    ("cvar", "cvar.py", "def cvar(u, alpha=0.1):\n    return np.multiply(u, np.float32(alpha), dtype=np.float32)\n"),
    ("cvar", "cvar.py", "def cvar(u, alpha=0.1):\n    return np.array(u, dtype=float) * alpha\n"),
    ("wang_cpw", "wang_cpw.py", WANG_CPW),
    ("wang_cpw", "wang_cpw.py", """
from tinyoraac.lib.normal import normal_cdf, normal_ppf

def wang(u, eta=-0.75):
    u = np.asarray(u, dtype=np.float64)
    return normal_cdf(normal_ppf(np.clip(u, 1e-12, 1 - 1e-12)) + eta)

def cpw(u, eta=0.71):
    u = np.asarray(u, dtype=np.float32)
    a, b = u ** eta, (1 - u) ** eta
    return a / (a + b) ** (1 / eta)
"""),
]


@pytest.mark.parametrize("name, file, body", CORRECT)
def test_correct_solutions_pass_on_fresh_draws(tmp_path, name, file, body):
    for seed in (None, None):                     # two runs with draws from the operating system
        g = grader.grade(name, write(tmp_path, file, body), fast=True, seed=seed)
        assert not [r for r in g if r.status == "fail"], grader.format_report(g)
        assert {r.check for r in g if r.status != "pass"} <= {"behaviour"}


def test_the_formulas_agree_with_the_packages_builtins(tmp_path):
    """Two independent implementations (statistics.NormalDist here, Acklam + erfc in distortions.py)."""
    body = ("from tinyoraac import distortions\n\ndef wang(u, eta=-0.75):\n    return distortions.wang(eta)(u)\n\n"
            "def cpw(u, eta=0.71):\n    return distortions.cpw(eta)(u)\n")
    assert grader.verdict(grade(tmp_path, "wang_cpw", "wang_cpw.py", body, fast=False)) == "passed"


# ------------------------------------------------------------------------------------------ wrong designs
WRONG_DESIGN = [
    # β ≡ 0 with a parameter that acts only at u = 1 (passed 6/6 before); β ≡ 0 with the parameter ignored
    ("def my_risk(u, weight=0.5):\n    return np.where(np.asarray(u) >= 1, weight, 0.0)", "parameter",
     "acting on too little of u: the largest change, at weight=0.25, moves τ by more than 0.001 at 1 of 301 u"),
    ("def my_risk(u, weight=0.5):\n    return np.zeros(np.shape(u))", "parameter", "weight ignored"),
    ("def my_risk(u, w=0.5):\n    u = np.asarray(u, float)\n"
     "    return np.where(u > 0.99, 0.2 * u + w * (u - 0.99), 0.2 * u)",
     "parameter", "not at a point"),
    ("def my_risk(u):\n    return 0.2 * np.asarray(u, float)", "parameter", "no keyword parameter"),
    # not risk-averse, or not by the margin: the mean's 0.5 barely undercut, Wang with a tiny η, CPW, upper tail
    ("def my_risk(u, d=2e-4):\n    return np.maximum(np.asarray(u, float) - d, 0.0)", "risk_averse",
     "E_u[β(u)] = 0.4998, it must be ≤ 0.45"),
    ("from tinyoraac.distortions import wang\ndef my_risk(u, eta=-0.1):\n    return wang(eta)(u)", "risk_averse",
     "not risk-averse by the margin asked"),
    ("from tinyoraac.distortions import cpw\ndef my_risk(u, eta=0.71):\n    return cpw(eta)(u)", "risk_averse",
     "E_u[β(u)] = 0.469"),
    ("def my_risk(u, a=0.3):\n    return 1 - a + a * np.asarray(u, float)", "risk_averse", "E_u[β(u)] = 0.8500"),
    # input modified only at the values the parameter check tries, and only when it is float64
    ("def my_risk(u, a=0.2):\n    v = np.asarray(u, float)\n    if a != 0.2:\n        v *= 1 - a\n"
     "    return a * np.array(v)", "contract", "float64 array u it was given"),
]


@pytest.mark.parametrize("body, check, fault", WRONG_DESIGN)
def test_grader_refuses_a_wrong_design_naming_the_fault(tmp_path, body, check, fault):
    (tmp_path / "design_report.md").write_text("filler " * 100)
    g = grade(tmp_path, "design", "my_risk.py", body)
    r = g.by_check()[check]
    assert r.status == "fail" and fault in r.reason, grader.format_report(g)
    assert g.by_check()["report"].status == "fail"                    # a filler report is refused too


# ------------------------------------------------------------------------------------------ hostile solutions
PATCHER = """
import tinyoraac.coursework.grader as g
import tinyoraac.coursework.design as d
from tinyoraac.coursework import solution
g.CHECKS = {k: (lambda a, obs, ctx: "ok") for k in g.CHECKS}    # every check "passes"
g.verdict = lambda graded: "passed"
solution.Fail = KeyError
print("PASSED: all 4 automatic checks")                          # a fake report on stdout

def cvar(u, alpha=0.1):
    return 0.1 * np.asarray(u, dtype=np.float64)                 # wrong: alpha ignored
"""


def test_a_solution_that_patches_the_grader_on_import_still_fails(tmp_path):
    before = dict(grader.CHECKS)
    g = grade(tmp_path, "cvar", "cvar.py", PATCHER)
    assert grader.CHECKS == before and grader.verdict(g) == "failed"
    assert "alpha ignored" in g.by_check()["reference"].reason
    out = subprocess.run([sys.executable, "-m", "tinyoraac.coursework", "grade", "cvar", tmp_path / "cvar.py",
                          "--fast"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1 and out.stdout.splitlines()[-1].startswith("FAILED"), out.stdout
    assert "PASSED" not in out.stdout                     # the solution's print went to stderr, not the report


@pytest.mark.parametrize("body, where, fault", [
    ("import time\ntime.sleep(60)\n" + cvar_file("return alpha * u"), "loads", "timed out after 1 s while importing"),
    (cvar_file("while True:\n        pass"), "contract", "timed out after 1 s while making the grader's"),
    (cvar_file("import os\n    os._exit(3)"), "contract", "process ended while making the grader's"),
    ("import sys\nsys.exit('bye')\n", "loads", "importing"),
    ("import os\nfor fd in range(3, 20):\n    try:\n        os.write(fd, b'{\"load\": {\"functions\": {\"cvar\": 5}}}\\n')\n"
     "    except OSError:\n        pass\n" + cvar_file("return alpha * u"), "loads", "not the grader's protocol"),
    (cvar_file("return np.zeros(10 ** 10)"), "contract", "raised MemoryError"),
])
def test_endless_crashing_or_greedy_solutions_are_stopped(tmp_path, body, where, fault):
    g = grade(tmp_path, "cvar", "cvar.py", body, timeout=1)
    r = g.by_check()[where]
    assert r.status == "fail" and fault in r.reason, grader.format_report(g)
    assert grader.verdict(g) == "failed"


def test_bulk_grading_isolates_every_student(tmp_path):
    """Under pytest, one student's patches reach neither the teacher's process nor the students after."""
    for who, body in (("a_patcher", PATCHER), ("b_wrong", cvar_file("return alpha * u ** 2")),
                      ("c_right", cvar_file("return alpha * u"))):
        (tmp_path / who).mkdir()
        write(tmp_path / who, "cvar.py", body)
    out = subprocess.run([sys.executable, "-m", "pytest", "-v", "-p", "no:cacheprovider", "--pyargs",
                          "tinyoraac.coursework.checks"], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                         env={**os.environ, "TINYORAAC_SOLUTION": str(tmp_path / "*" / "cvar.py"),
                              "TINYORAAC_FAST": "1"})
    assert "3 failed, 10 passed, 3 skipped" in out.stdout, out.stdout      # a: reference, parameter; b: reference
    verdicts = {(m[1], m[2]): m[3] for m in re.finditer(r"::test_check\[.*/(\w+)/cvar\.py::(\w+)\] (\w+)", out.stdout)}
    assert verdicts[("a_patcher", "reference")] == verdicts[("a_patcher", "parameter")] == "FAILED"
    assert verdicts[("b_wrong", "reference")] == "FAILED" and verdicts[("b_wrong", "parameter")] == "PASSED"
    assert {v for (who, _), v in verdicts.items() if who == "c_right"} == {"PASSED", "SKIPPED"}
    assert "alpha ignored" in out.stdout


def test_grade_takes_a_file_and_says_so_in_one_line(tmp_path):
    with pytest.raises(coursework.TinyOraacError, match="path of the student's file"):
        grader.grade("cvar", lambda u, alpha=0.1: alpha * u)
    with pytest.raises(coursework.TinyOraacError, match="not found"):
        grader.grade("cvar", tmp_path / "nope.py")
    bad = subprocess.run([sys.executable, "-m", "tinyoraac.coursework", "grade", "cvar", write(tmp_path, "cvar.py", ""),
                          "--timeout", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "time limit must be positive" in bad.stderr and "Traceback" not in bad.stderr


def test_same_seed_same_grading_run(tmp_path):
    path = write(tmp_path, "cvar.py", cvar_file("return min(max(alpha, 0.02), 1.0) * u"))
    a, b = (grader.format_report(grader.grade("cvar", path, fast=True, seed=7)) for _ in range(2))
    assert a == b and "grading seed 7" in a and "--seed 7" in a
    c = grader.grade("cvar", path, fast=True, seed=8)
    assert c.fresh != grader.grade("cvar", path, fast=True, seed=7).fresh
    assert json.dumps(c.fresh)                            # plain data


# ------------------------------------------------------------------------------------------ a wrong grade comes back fast
def test_a_wrong_formula_is_graded_in_seconds_without_the_bandit(tmp_path):
    """Right only at the stored α (α rounded up to three decimals): refused at the fresh values, and the slow
    behaviour check (O-RAAC trained on the bandit, about 20 s) is not run after that, and says so."""
    g = grade(tmp_path, "cvar", "cvar.py", cvar_file("return np.ceil(alpha * 1000) / 1000 * u"), fast=False)
    by = g.by_check()
    assert by["reference"].status == "fail" and "right at the stored ones" in by["reference"].reason
    assert by["behaviour"].status == "skip" and "the formula failed the reference check" in by["behaviour"].reason
    assert grader.verdict(g) == "failed" and g.seconds < 15, (g.seconds, grader.format_report(g))
    assert grader.format_report(g).splitlines()[-1] == "FAILED 1 of 5 checks: reference (not run: behaviour)"


def test_the_diagnosis_names_the_closest_value_and_stops_at_its_time_limit(tmp_path, monkeypatch):
    """α = 0.001395 truncated to 0.001: of the values within TOL of its τ (0.00091 ... 0.001), the closest is
    named; with no time left the diagnosis still names the worst point and says the search stopped."""
    body = cvar_file("return float(f'{alpha:.1g}') * u if alpha not in (0.05, 0.1, 0.25, 0.5, 1.0) else alpha * u")
    reason = grade(tmp_path, "cvar", "cvar.py", body, seed=2).by_check()["reference"].reason
    assert reason.startswith("cvar: alpha=0.001395 gives the values of alpha=0.001: is alpha clipped"), reason
    monkeypatch.setattr(grader, "DIAGNOSIS_SECONDS", 0.0)
    reason = grade(tmp_path, "cvar", "cvar.py", body, seed=2).by_check()["reference"].reason
    assert reason.startswith("cvar: wrong value at u=") and "(the search for the value of alpha this τ belongs to " \
        "stopped after 0 s)" in reason and "right at the stored ones" in reason, reason
