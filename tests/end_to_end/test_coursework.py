"""Coursework: the student's path (start, the stubs fail, correct solutions pass, the design and its report, the
behaviour check on two seeds, the command line and its exit statuses) and a distortion given by path in the CLIs.
The suite of wrong and hostile solutions is ``test_coursework_wrong.py``."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from tinyoraac import coursework, distortions
from tinyoraac.experiments import table
from tinyoraac.coursework import bandit, design, grader, solution

from conftest import full_size, sweep_of

ENV = {**os.environ, "TINYORAAC_QUIET": "1", "OPENBLAS_NUM_THREADS": "1"}
CVAR = "def cvar(u, alpha=0.1):\n    return alpha * np.asarray(u, dtype=np.float64)\n"
EXAMPLE = coursework.load("design").folder / "example_mix.py"          # the worked example: p·mean + (1 − p)·CVaR
REPORT = """# My risk measure: report

## Definition
My measure mixes the mean and the CVaR at level alpha, with weight p on the mean: β is the inverse of the mixture
of the two CDFs of the quantile levels, piecewise linear with a knee at p·alpha + 1 − p, so that levels below alpha
are drawn far more often than the mean draws them. At the defaults: E_u[β(u)] = {mean:.3f} and
P_u(β(u) < 0.1) = {tail:.3f}.

## On the car
| distortion | mean | CVaR_0.1 | risky steps | total steps |
|---|---|---|---|---|
| neutral | 80.4 | 17.5 | 13 | 24 |
| cvar:0.1 | 40.0 | 40.0 | 0 | 34 |
| mine | 45.0 | 45.0 | 0 | 33 |

## What it does
It weighs the worst tenth of the outcomes most but keeps some weight on the mean, so the agent keeps below the
speed limit like the CVaR agent and reaches the goal about as fast; the fines are rare enough that the mean part
does not pull it over the limit on this seed.
"""


def write(folder: Path, name: str, body: str) -> Path:
    path = folder / name
    path.write_text("import numpy as np\n" + textwrap.dedent(body))
    return path


def reasons(graded) -> dict:
    return {r.check: (r.status, r.reason) for r in graded}


def report(folder: Path, mean=0.185, tail=0.730, **replace) -> Path:
    text = REPORT.format(mean=mean, tail=tail)
    for old, new in replace.items():
        text = text.replace(old, new)
    (folder / "design_report.md").write_text(text)
    return folder / "design_report.md"


# ------------------------------------------------------------------------------------------ the design and its report
def test_the_worked_example_passes_and_its_report_is_left_to_the_teacher(tmp_path):
    (tmp_path / "my_risk.py").write_text(EXAMPLE.read_text())
    report(tmp_path)
    g = grader.grade("design", tmp_path / "my_risk.py", fast=True, seed=3)
    got = reasons(g)
    assert {c: s for c, (s, _) in got.items()} == {"loads": "pass", "contract": "pass", "parameter": "pass",
                                                   "risk_averse": "pass", "behaviour": "skip", "report": "teacher"}
    assert "E_u[β(u)] = 0.1850 ≤ 0.45" in got["risk_averse"][1]
    text = grader.format_report(g)
    assert "? report" in text and "PASSED" not in text and "not run: behaviour" in text
    assert grader.verdict(g) == "incomplete"


@pytest.mark.parametrize("change, fault", [
    ({"## What it does": "## Notes"}, "no section ## What it does"),
    ({"It weighs the worst tenth": "Short. It"}, None),                            # still enough words
    ({"My measure mixes": "YOUR REPORT HERE"}, "report not written"),
    ({"E_u[β(u)] = 0.185": "E_u[β(u)] = 0.5"}, "it states E_u[β(u)] = 0.5, the grader measures 0.185"),
    ({"P_u(β(u) < 0.1) = 0.730": "P_u(β(u) < 0.1) = ?"}, "does not state 'P_u(β(u) < 0.1) = <number>'"),
    ({"| mine | 45.0 | 45.0 | 0 | 33 |": "| mine | | | | |"}, "the car table's row 'mine' needs four numbers"),
])
def test_the_report_check_asks_for_more_than_words(tmp_path, change, fault):
    (tmp_path / "my_risk.py").write_text(EXAMPLE.read_text())
    report(tmp_path, **change)
    status, reason = reasons(grader.grade("design", tmp_path / "my_risk.py", fast=True))["report"]
    assert (status, fault is None or fault in reason) == ("teacher" if fault is None else "fail", True), reason


def test_a_filler_report_of_many_words_is_refused(tmp_path):
    (tmp_path / "my_risk.py").write_text(EXAMPLE.read_text())
    template = (coursework.load("design").folder / "design_report.md").read_text()
    (tmp_path / "design_report.md").write_text(template.replace("YOUR REPORT HERE", "") + "word " * 200)
    status, reason = reasons(grader.grade("design", tmp_path / "my_risk.py", fast=True))["report"]
    assert status == "fail" and "section 'Definition' has 0 words of your own" in reason


def test_the_instructions_state_the_graders_numbers():
    text = (coursework.load("design").folder / "instructions.md").read_text()
    meta = coursework.load("design").meta
    for number in (f"≤ {meta['risk_averse']['max_mean']:g}", f"more than {solution.MIN_CHANGE:g}",
                   f"{100 * solution.MIN_SHARE:.0f}%", f"{design.MIN_WORDS} words", f"within {design.REPORT_TOL:g}",
                   "seeds 0 and 1"):
        assert number in text, number
    assert design.SEEDS == (0, 1)


# ------------------------------------------------------------------------------------------ the behaviour check
@pytest.mark.long(45)
def test_behaviour_check_cvar_is_safe_on_both_seeds(tmp_path):
    """The slow check end to end (about 10 s per seed): CVaR_0.1 plays safe on seeds 0 and 1."""
    good = reasons(grader.grade("cvar", write(tmp_path, "cvar.py", CVAR)))["behaviour"]
    assert good[0] == "pass" and "safe on seed 0" in good[1] and "safe on seed 1" in good[1], good


@pytest.mark.slow
@pytest.mark.skipif(not full_size(), reason="a second training (10 s), run with TINYORAAC_FULL=1 (make test-full)")
def test_behaviour_check_upper_tail_is_risky_and_stops_at_the_first_seed(tmp_path):
    """The failing side end to end (its logic is checked in the default suite with a stand-in training below), on
    the design assignment: a CVaR of the wrong tail fails its reference check, after which no training runs."""
    upper = write(tmp_path, "my_risk.py", "def my_risk(u, alpha=0.1):\n    return 1 - alpha + alpha * np.asarray(u)\n")
    bad = reasons(grader.grade("design", upper))["behaviour"]
    assert bad[0] == "fail" and "risky on seed 0" in bad[1] and "seed 1 (" not in bad[1], bad
    assert "upper tail" in bad[1]


def test_behaviour_fails_when_one_seed_is_not_safe(tmp_path, monkeypatch):
    """A β that is safe on seed 0 only does not pass; the check trains with β̂, the returned numbers."""
    seen = []

    def fake_run(beta, seed=0):
        seen.append((seed, float(beta(np.array([0.5]))[0])))
        return {"action": -0.9 if seed == 0 else 0.9, "choice": "safe" if seed == 0 else "risky", "seconds": 0.0}
    monkeypatch.setattr(bandit, "run", fake_run)
    got = reasons(grader.grade("cvar", write(tmp_path, "cvar.py", CVAR)))["behaviour"]
    assert got[0] == "fail" and "safe on seed 0" in got[1] and "risky on seed 1" in got[1], got
    assert seen == [(0, pytest.approx(0.05)), (1, pytest.approx(0.05))]
    upper = write(tmp_path, "up.py", "def my_risk(u, alpha=0.1):\n    return 1 - alpha + alpha * np.asarray(u)\n")
    seen.clear()
    got = reasons(grader.grade("design", upper))["behaviour"]
    assert "risky on seed 1" in got[1] and "upper tail" in got[1] and "weight 0.00" in got[1], got
    wrong_formula = write(tmp_path, "cvar.py", "def cvar(u, alpha=0.1):\n"
                                               "    return 1 - alpha + alpha * np.asarray(u)\n")
    seen.clear()
    graded = grader.grade("cvar", wrong_formula)          # a formula that fails reference: no training at all
    got = reasons(graded)["behaviour"]
    assert got[0] == "skip" and "the formula failed the reference check" in got[1] and seen == [], got
    assert grader.format_report(graded).splitlines()[-1] == "FAILED 1 of 5 checks: reference (not run: behaviour)"


def test_bandit_predictions_from_beta_alone():
    assert bandit.expected_choice(distortions.get("cvar:0.1")) == "safe"
    assert bandit.expected_choice(distortions.get("neutral")) == "risky"
    assert bandit.tail_weight(distortions.get("cvar:0.2")) == pytest.approx(0.5, abs=1e-3)
    u = np.linspace(0, 1, 11)
    assert bandit.from_values(u, 0.1 * u, "x")(np.array([0.05, 0.95])) == pytest.approx([0.005, 0.095])


# ------------------------------------------------------------------------------------------ the stubs fail
@pytest.mark.parametrize("name, failing", [("cvar", {"reference", "parameter"}),
                                           ("wang_cpw", {"reference", "parameter"}),
                                           ("design", {"parameter", "risk_averse", "report"})])
def test_each_stub_runs_and_fails_the_grader(tmp_path, name, failing):
    coursework.start(name, tmp_path)
    a = coursework.load(name)
    stub = tmp_path / a.student_file
    assert "# YOUR CODE HERE" in stub.read_text()
    for fn in a.meta["functions"]:      # it runs and meets the contract: the notebook runs top to bottom
        distortions.check(distortions.get(f"{stub}:{fn}"))
    g = grader.grade(name, stub, fast=True)
    assert {r.check for r in g if r.status == "fail"} == failing, grader.format_report(g)
    if name == "cvar":
        assert "placeholder of the stub" in reasons(g)["reference"][1]


@pytest.mark.parametrize("source, check, fault", [
    ("def cvar(u):\n    return 0.1 * np.asarray(u)\n", "loads", "no keyword parameter alpha"),
    ("def cvar(u, alpha=0.25):\n    return alpha * np.asarray(u)\n", "parameter", "default is alpha=0.25"),
    ("def cvar(u, alpha=0.25):\n    return alpha * np.asarray(u)\n", "reference",
     "called without alpha it gives the values of alpha=0.25; the default must be alpha=0.1"),
    ("def cvr(u, alpha=0.1):\n    return alpha * np.asarray(u)\n", "loads", "has no function 'cvar'"),
    ("import scipy_is_not_allowed\n", "loads", "importing"),
])
def test_grader_reports_missing_functions_parameters_and_imports(tmp_path, source, check, fault):
    got = reasons(grader.grade("cvar", write(tmp_path, "cvar.py", source), fast=True))
    assert got[check][0] == "fail" and fault in got[check][1], got


# ------------------------------------------------------------------------------------------ start, list, the CLI
def test_start_copies_files_and_refuses_to_overwrite(tmp_path):
    copied = coursework.start("cvar", tmp_path / "hw")
    assert sorted(p.name for p in copied) == ["cvar.md", "cvar.py"]
    (tmp_path / "hw" / "cvar.py").write_text("my work")
    with pytest.raises(coursework.TinyOraacError, match="already exist.*--force"):
        coursework.start("cvar", tmp_path / "hw")
    assert (tmp_path / "hw" / "cvar.py").read_text() == "my work"
    coursework.start("cvar", tmp_path / "hw", force=True)
    assert "# YOUR CODE HERE" in (tmp_path / "hw" / "cvar.py").read_text()
    assert sorted(p.name for p in coursework.start("design", tmp_path / "d")) == [
        "design.md", "design_report.md", "example_mix.py", "my_risk.py"]
    with pytest.raises(coursework.TinyOraacError, match="choose one of .*cvar"):
        coursework.load("cvar2")


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "tinyoraac.coursework", *map(str, args)], capture_output=True,
                          text=True, env=ENV, cwd=cwd, timeout=300)


def test_cli_list_start_grade_exit_status(tmp_path):
    assert all(n in cli("list").stdout for n in ("cvar", "wang_cpw", "design"))
    assert cli("start", "cvar", tmp_path).returncode == 0
    again = cli("start", "cvar", tmp_path)
    assert again.returncode == 2 and "already exist" in again.stderr and "Traceback" not in again.stderr
    stub = cli("grade", "cvar", tmp_path / "cvar.py", "--fast")
    assert stub.returncode == 1 and "✗ reference" in stub.stdout and "FAILED" in stub.stdout
    (tmp_path / "ok").mkdir()
    fast = cli("grade", "cvar", write(tmp_path / "ok", "cvar.py", CVAR), "--fast", "--seed", "5")
    assert fast.returncode == 3 and "– behaviour" in fast.stdout and "PASSED" not in fast.stdout, fast.stdout
    assert fast.stdout.splitlines()[-1].startswith("NOT GRADED IN FULL: 4 checks passed, not run: behaviour")
    assert "grading seed 5" in fast.stdout
    missing = cli("grade", "cvar", tmp_path / "nope.py")
    assert missing.returncode == 2 and "not found" in missing.stderr and "Traceback" not in missing.stderr


def test_bulk_grading_without_a_solution_says_what_to_set(tmp_path):
    none = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--pyargs",
                           "tinyoraac.coursework.checks"], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={k: v for k, v in ENV.items() if k != "TINYORAAC_SOLUTION"})
    assert none.returncode == 1 and "set TINYORAAC_SOLUTION" in none.stdout


# ------------------------------------------------------------------------------------------ a distortion by path, in the CLIs
COUNTING = """
import os
LOG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "calls.log")

def beta(u, alpha=0.1):
    with open(LOG, "a") as f:                # one line per call: the shape of u and alpha
        f.write(f"{np.shape(u)} {alpha}\\n")
    return alpha * np.asarray(u, dtype=np.float64)
"""


def calls(folder: Path) -> list[str]:
    return (folder / "calls.log").read_text().splitlines()


def test_car_cli_uses_a_distortion_given_by_path(tmp_path):
    spec = f"{write(tmp_path, 'mine.py', COUNTING)}:beta:alpha=0.2"
    out = subprocess.run([sys.executable, "-m", "tinyoraac.car", "--algos", "raac", "--quick", "--workers", "1",
                          "--distortion", spec, "--out", tmp_path / "run"], capture_output=True, text=True, env=ENV,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads((tmp_path / "run" / "results.json").read_text())["config"]["distortion"] == spec
    assert "(64, 8) 0.2" in calls(tmp_path)          # the actor's (B, K) levels came from the file, alpha = 0.2


def test_offline_cli_uses_a_distortion_given_by_path(tmp_path):
    spec = f"{write(tmp_path, 'mine.py', COUNTING)}:beta"
    cmd = [sys.executable, "-m", "tinyoraac.offline", "--dataset", "hopper-medium", "--data-size", "2000",
           "--steps", "10", "--eval-every", "10", "--eval-episodes", "1", "--final-episodes", "1", "--set",
           "batch_size=32", "--set", "vae_hidden=[16, 16]", "--distortion", spec, "--out", tmp_path / "run"]
    out = subprocess.run(cmd, capture_output=True, text=True, env={**ENV, "TINYORAAC_CACHE": str(tmp_path / "c")},
                         timeout=300)
    assert out.returncode == 0, out.stderr
    res = json.loads((tmp_path / "run" / "results.json").read_text())
    assert res["config"]["agent"]["distortion"] == spec and res["label"] == f"O-RAAC[{spec}]"
    assert calls(tmp_path).count("(32, 8) 0.1") == 5    # one actor step per update after the critic-first half


def test_module_spec_and_a_bad_file_in_the_car_cli(tmp_path):
    """``package.module:fn`` from the folder the command runs in; a broken β stops the CLI with check's message."""
    (tmp_path / "hw1").mkdir()
    (tmp_path / "hw1" / "__init__.py").write_text("")
    write(tmp_path / "hw1", "risk.py", COUNTING)
    out = subprocess.run([sys.executable, "-m", "tinyoraac.car", "--algos", "raac", "--quick", "--workers", "1",
                          "--distortion", "hw1.risk:beta:alpha=0.4", "--out", tmp_path / "run"], cwd=tmp_path,
                         capture_output=True, text=True, env=ENV, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "(64, 8) 0.4" in calls(tmp_path / "hw1")
    bad = write(tmp_path, "bad.py", "def beta(u):\n    return 1 - np.asarray(u)\n")
    out = subprocess.run([sys.executable, "-m", "tinyoraac.car", "--quick", "--distortion", f"{bad}:beta"],
                         capture_output=True, text=True, env=ENV, timeout=120)
    assert out.returncode != 0 and "decreasing" in out.stderr and "Traceback" not in out.stderr


def test_table_rows_take_a_distortion_given_by_path(tmp_path):
    """The sweep's Python API (``add_row``): a row with the student's file, run in-process on a tiny budget."""
    spec = f"{write(tmp_path, 'mine.py', COUNTING)}:beta:alpha=0.3"
    table.add_row("Mine", algo="oraac", distortion=spec)
    try:
        jobs = table.make_jobs(["hopper-medium"], ["Mine"], 1, tmp_path / "t", **sweep_of(
            steps=5, eval_every=5, data_size=2000, eval_episodes=1, final_episodes=1,
            agent={"batch_size": 32, "vae_hidden": (16, 16)}))
        table.sweep(jobs, workers=1, log=lambda *_: None)
    finally:
        del table.ROWS["Mine"]
    res = json.loads((jobs[0][2] / "results.json").read_text())
    assert res["config"]["agent"]["distortion"] == spec
    assert calls(tmp_path).count("(32, 8) 0.3") == 3     # updates 3-5: after the critic-first 5 // 2 = 2


def test_table_cli_accepts_a_distortion(tmp_path):
    out = subprocess.run([sys.executable, "-m", "tinyoraac.table", "--help"], capture_output=True, text=True,
                         env=ENV, timeout=60)
    assert "--distortion" in out.stdout
    from tinyoraac.experiments import table
    path = write(tmp_path, "mine.py", "def beta(u, alpha=0.3):\n    return alpha * np.asarray(u)\n")
    rows = table.distortion_rows([f"{path}:beta"])
    jobs = table.make_jobs(["hopper-medium"], rows, 1, tmp_path / "sweep")
    assert [str(cfg.agent.distortion) for _, cfg, _ in jobs] == [f"{path}:beta"]
    bad = subprocess.run([sys.executable, "-m", "tinyoraac.table", "--distortion", "cvar:2", "--report-only"],
                         capture_output=True, text=True, env=ENV, timeout=60)
    assert bad.returncode != 0 and "alpha must be in" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("name", ["cvar", "wang_cpw"])
def test_committed_reference_numbers_are_what_the_script_makes(name):
    from tinyoraac.coursework import _make_reference
    assert coursework.load(name).reference == json.loads(json.dumps(_make_reference.make(name)))
