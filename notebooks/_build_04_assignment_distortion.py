"""Build notebooks/04_assignment_distortion.ipynb (cells only; execute it to fill the outputs):

    python notebooks/_build_04_assignment_distortion.py
    OPENBLAS_NUM_THREADS=1 python -m jupyter nbconvert --to notebook --execute --inplace \
        notebooks/04_assignment_distortion.ipynb

Executed from ``notebooks/``, it works in ``notebooks/hw/`` (git-ignored) from start to end; it never writes
the student's ``my_risk.py`` or ``design_report.md``.
"""
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

md, code = new_markdown_cell, new_code_cell
CELLS = [
    md("""# Assignment: design your own distortion

The one thing you write in this course is the **distortion** β(u): the function that tells the O-RAAC actor
which part of the return distribution to care about. This notebook is the student's path for the `design`
assignment, top to bottom, in one folder, `hw/` next to this notebook:

1. read the contract, 2. start the assignment (copies the stub into `hw/`), 3. write β in `hw/my_risk.py` with
your editor, 4. grade the file, 5. compare β with the built-ins, 6. train the car with your β, the built-ins
beside it, 7. write the report.

From a terminal in this folder the same path is:

```
python -m tinyoraac.coursework start design hw/
python -m tinyoraac.coursework grade design hw/my_risk.py
python -m tinyoraac.car --distortion hw/my_risk.py:my_risk --algos raac --seeds 0
```

The outputs stored in this notebook come from the untouched stub (β(u) = u) and the worked example
`hw/example_mix.py`. Set `TINYORAAC_NB_QUICK=1` for a smoke run in seconds (the test suite does; its numbers
are then meaningless)."""),
    code("""import os
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")        # one BLAS thread: the machines are shared
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tinyoraac import coursework, distortions, plots
from tinyoraac.coursework import bandit, grader
from tinyoraac.experiments import car

QUICK = os.environ.get("TINYORAAC_NB_QUICK") == "1"
HW = Path("hw")                                            # your folder, next to this notebook
BUDGET = car.quick_budget() if QUICK else {}               # {}: the car's default budget
STEPS = BUDGET.get("env_steps", car.CarConfig().env_steps)
print("quick mode (numbers meaningless)" if QUICK else
      f"full budget: {STEPS} environment steps per car run (the car's default), seed 0, 4 runs in Section 6")
print(f"your folder: {HW}/, next to this notebook")"""),
    md("""## 1. The contract

It is written once, in the docstring at the top of `tinyoraac/distortions.py`; here it is, from the package.
The grader adds one rule: return a new array, never `u` itself or a view of it."""),
    code("""print(distortions.__doc__.split("Everywhere a distortion")[0])"""),
    md("""## 2. Start the assignment

`start` copies the stub `my_risk.py`, the report template `design_report.md`, the instructions `design.md` and
the worked example `example_mix.py` into `hw/`. It refuses to overwrite anything, so this cell copies only when
`hw/my_risk.py` does not exist yet: once you have started, your work is kept."""),
    code("""if (HW / "my_risk.py").exists():
    print(f"{HW / 'my_risk.py'} exists: nothing copied, your files are kept")
else:
    for path in coursework.start("design", HW):
        print("copied", path)
print()
print((HW / "design.md").read_text())"""),
    md("""## 3. Write your function in `hw/my_risk.py`

Open `hw/my_risk.py` in your editor and write β between `# YOUR CODE HERE` and `# END OF YOUR CODE`. This
notebook only reads the file: everything below (the grade, the plot, the car) uses what is in it when you run
the cell. Until you edit it, it is the stub: β(u) = u, the risk-neutral mean, which meets the contract but
ignores its parameter and is not risk-averse."""),
    code("""MINE = HW / "my_risk.py"
print(MINE.read_text())"""),
    md("""## 4. Grade it

`grader.grade("design", path)` is what `python -m tinyoraac.coursework grade design hw/my_risk.py` runs: your
file is imported in a process of its own, called at the default and at parameter values the grader draws for
this run, and judged here from the numbers it returns. One line per check: ✓ passed, ✗ failed (with the
reason), – not run, ? left to the teacher. The `behaviour` check trains O-RAAC on a one-step bandit on two
seeds (about 10 s each; it stops at the first seed that fails)."""),
    code("""t0 = time.time()
mine = grader.grade("design", MINE, fast=QUICK)
print(grader.format_report(mine))
print(f"graded in {time.time() - t0:.0f} s")"""),
    md("""### A worked example: a mixture of the mean and CVaR_α

`hw/example_mix.py` is D[Z] = p·E[Z] + (1 − p)·CVaR_α(Z). Both terms are expectations of the quantile function
over a distribution of levels τ: τ ~ U(0, 1) for the mean, τ ~ U(0, α) for CVaR_α (Acerbi, paper eq. 7). The
mixture draws τ from the mixture of the two, whose CDF is G(t) = p·t + (1 − p)·min(t/α, 1). Since the actor
draws τ = β(u) with u ~ U(0, 1) (eq. 6), β must be the **inverse** of G, a piecewise-linear function with a knee
at u = G(α) = pα + 1 − p. A tempting shortcut, β(u) = p·u + (1 − p)·α·u, is *not* the mixture: it is exactly
CVaR at level p + (1 − p)α.

It is an example to read, not your design. Graded as a file of `hw/`, its `report` check reads
`hw/design_report.md`, which is *your* report: until you write it, that check fails here too."""),
    code("""EXAMPLE = HW / "example_mix.py"
text = EXAMPLE.read_text()
print(text[text.index("import numpy"):])
print()
t0 = time.time()
example = grader.grade("design", EXAMPLE, fast=QUICK)
print(grader.format_report(example))
print(f"graded in {time.time() - t0:.0f} s")"""),
    md("""## 5. β(u) next to the built-ins

Reading a distortion: the further the curve lies **below** the diagonal, the more the actor looks at low
quantiles (bad outcomes). The columns are what the grader measures at the defaults: E_u[β(u)] (the
`risk_averse` check asks ≤ 0.45) and the weight on the worst 10% of outcomes, P_u(β(u) < 0.1): above 2/11 ≈
0.18 the bandit's safe action is the better one, and training finds it reliably only well above. Your report
states these two numbers for your β. (The stub is β(u) = u: its line lies on the diagonal, over neutral's.)"""),
    code("""SPECS = {"neutral": "neutral", "cvar:0.1": "cvar:0.1", "example (mix)": f"{EXAMPLE}:my_risk",
         "mine": f"{MINE}:my_risk"}
curves = {name: distortions.get(spec) for name, spec in SPECS.items()}
curves.update({name: distortions.get(name) for name in ("cvar:0.25", "wang:-0.75", "cpw:0.71", "power:-2")})
u = np.linspace(0, 1, 501)
fig, ax = plt.subplots(figsize=(6, 5))
for i, (name, beta) in enumerate(curves.items()):
    ours = name in ("mine", "example (mix)")
    ax.plot(u, beta(u), lw=2.5 if ours else 1.3, ls="-" if ours else "--", label=name, color=f"C{i}")
ax.set(xlabel="u ~ U(0, 1)", ylabel="τ = β(u)", title="Distortions: yours and the example (solid), built-ins (dashed)")
ax.legend(fontsize=8)
plt.show()
mid = (np.arange(10_000) + 0.5) / 10_000
print(f"{'distortion':15s} {'E_u[β(u)]':>10s} {'P(β(u) < 0.1)':>14s} {'bandit: best side':>18s}")
for name, beta in curves.items():
    print(f"{name:15s} {np.mean(beta(mid)):10.3f} {bandit.tail_weight(beta):14.3f} {bandit.expected_choice(beta):>18s}")"""),
    md("""## 6. Train the car with it

The car (Section 4.1): reaching the goal pays 370, every step costs 10, and driving faster than 1 risks a fine
of 25 with probability 0.2. In the paper (Table 2) the risk-neutral D4PG speeds (13 risky steps of 24) and RAAC
with CVaR_0.1 stays under the limit (0 risky steps of 33). `car.run` is what `python -m tinyoraac.car` calls;
RAAC takes any distortion. Below: RAAC with `neutral` (β(u) = u: this is D4PG, the same agent with the mean
actor), with `cvar:0.1` (the paper's RAAC), with the example and with **your** `hw/my_risk.py`, each for the car's
default budget (16,000 environment steps, the recipe of `docs/car.md`) on seed 0, one after the other in this
process. The cell prints each run's time; the results and figures go to `hw/runs/NAME/`.

One seed per distortion is a first look, not a study: on another seed the same distortion may drive through
the limit or never reach the goal (total steps 401: truncated, return −4000). For the report, run your measure
on several seeds from a terminal (`python -m tinyoraac.car --algos raac --distortion hw/my_risk.py:my_risk
--seeds 0 1 2 --out hw/runs/mine3`, the three seeds trained together) and compare with the per-seed table of
RAAC (cvar:0.1) and D4PG (neutral) over 5 seeds at this budget in `docs/car.md`, "What the default run
printed"."""),
    code("""runs, t_all = {}, time.time()
for name, spec in SPECS.items():
    folder = HW / "runs" / name.split()[0].replace(":", "")
    cfg = car.CarConfig(algos=("raac",), distortion=spec, workers=1, out=str(folder), checkpoint_every=0,
                        **{**BUDGET, "seeds": (0,)})
    runs[name] = car.run(cfg, progress=False)
    car.save(runs[name], folder)
    print(f"{name:14s} {cfg.env_steps} steps, trained and evaluated in {runs[name]['seconds']:.0f} s -> {folder}")
print(f"all {len(runs)} runs: {time.time() - t_all:.0f} s")"""),
    code("""print(f"{'distortion':14s} {'mean':>7s} {'CVaR_0.1':>9s} {'risky steps':>12s} {'total steps':>12s}")
for name, res in runs.items():
    s = res["algorithms"]["RAAC"]["summary"]
    print(f"{name:14s} {s['mean']['mean']:7.1f} {s['cvar_0.1']['mean']:9.1f} {s['risky_steps']['mean']:12.1f} "
          f"{s['total_steps']['mean']:12.1f}")
fig = plots.trajectories({name: [(r["obs"], r["actions"]) for r in res["runs"]] for name, res in runs.items()})
plt.show()"""),
    md("""**Reading it.** A distortion says which policy the agent should prefer; training on the car decides which
one it learns, and on one seed it may learn another (`docs/car.md`, "Reading it": RAAC with CVaR_0.1 itself
drives through the limit on one of the paper's 5 seeds). A check for your report: the value of each learned
policy under the example's own measure, D = p·mean + (1 − p)·CVaR_α with its defaults p = 0.3 and α = 0.1,
from the evaluation returns above. When the example's own policy is not the one its measure rates highest, its
training found the other side; when the margins are small, a few fines more or less on another seed change
the order."""),
    code("""p = 0.3                                                    # example_mix.py's defaults: p = 0.3, alpha = 0.1
print(f"{'policy learned with':20s} {'p·mean + (1 − p)·CVaR_0.1':>26s}")
for name, res in runs.items():
    s = res["algorithms"]["RAAC"]["summary"]
    print(f"{name:20s} {p * s['mean']['mean'] + (1 - p) * s['cvar_0.1']['mean']:26.1f}")"""),
    md("""## 7. Your turn

* Edit `hw/my_risk.py`, re-run the notebook from Section 3, and grade the file:
  `python -m tinyoraac.coursework grade design hw/my_risk.py` (exit status 0 only when every automatic check
  ran and passed; `--fast` skips the training and says so).
* Write `hw/design_report.md`: the definition of your β with its E_u[β(u)] and P_u(β(u) < 0.1) from Section 5
  (the grader checks both), the car table of Section 6 for neutral, cvar:0.1 and yours, and a few sentences on
  what your measure changed and why. The grader checks that the report is there and filled in; whether it
  explains your measure is for your teacher to read (the `report` line shows "?").
* What the grader guarantees, and what it leaves to the teacher: `docs/coursework.md`.
* Assignments `cvar` and `wang_cpw` follow the same steps with a unique answer:
  `python -m tinyoraac.coursework start cvar hw/`."""),
]


def build(path: Path) -> None:
    nb = new_notebook(cells=CELLS, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                            "language": "python"}})
    nbformat.write(nb, path)


if __name__ == "__main__":
    build(Path(__file__).with_name("04_assignment_distortion.ipynb"))
