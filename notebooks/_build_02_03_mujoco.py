"""Builds notebooks/02_mujoco_medium.ipynb and 03_mujoco_expert.ipynb (one template, two datasets).

    python notebooks/_build_02_03_mujoco.py [02 | 03]  # write both, or one (no outputs)
    make notebooks                                     # execute every notebook in place
"""
from pathlib import Path

import nbformat as nbf

HERE = Path(__file__).resolve().parent

SETUP = '''import os, json
from pathlib import Path
import numpy as np
from tinyoraac import data, offline, plots_offline, table
from tinyoraac.data_stats import tradeoff
from tinyoraac.metrics import cvar

QUICK = os.environ.get("TINYORAAC_NB_QUICK") == "1"   # the test suite runs this notebook with a tiny budget
DATASET = "{dataset}"
SIZE = 20_000 if QUICK else 200_000                   # transitions (made on first use, a minute or two)
STEPS = 200 if QUICK else {steps}                     # gradient steps per agent
print(f"{{DATASET}}: {{SIZE}} transitions, {{STEPS}} gradient steps per agent")'''

DATA = '''ds = data.load(DATASET, size=SIZE)
risk = ds["metadata"]["risk"]
print(f"risk event: {risk['name']} {'|x|' if risk['two_sided'] else 'x'} > {risk['threshold']:g} "
      f"({ds['metadata']['threshold_rule']}); penalty {risk['penalty']:g} with probability {risk['prob']:g}")
print(f"{len(ds['rewards'])} transitions in {len(data.episode_ends(ds))} episodes; "
      f"{np.mean(ds['risky']):.0%} of them end in the risky region")
plots_offline.dataset_risk(ds);'''

REWARDS = '''pen = ds["rewards_bar"] - ds["rewards"]                       # the penalty each transition drew
print(f"penalised: {np.mean(pen[ds['risky']] > 0):.3f} of risky transitions (Bernoulli p = {risk['prob']}), "
      f"{np.mean(pen[~ds['risky']] > 0):.3f} of safe ones")
other = data.relabel(ds, np.random.default_rng(1))           # another realization of the same rewards
print(f"a second realization differs on {np.mean(other['rewards'] != ds['rewards']):.1%} of transitions")
G = data.episode_returns(ds)
print(f"behaviour episodes: mean {G.mean():.1f}, CVaR_0.1 {cvar(G, 0.1):.1f}")
est = data.behavior_estimate(ds, np.random.default_rng(0))
print(f"appendix estimate (chunks of {est['chunk']} steps, {est['n_boot']} bootstraps): "
      f"mean {est['mean']['mean']:.1f} ± {est['mean']['std']:.1f}, CVaR_0.1 {est['cvar_0.1']['mean']:.1f} ± {est['cvar_0.1']['std']:.1f}")
t = tradeoff(ds)
print(f"a risky step earns {t['reward_per_risky_step'] - t['reward_per_safe_step']:+.2f} over a safe one and costs "
      f"{t['expected_penalty_per_risky_step']:.1f} in expectation: "
      + ("risky steps pay on average" if t["tradeoff"] else "avoiding risk is also what the mean prefers"))'''

TRAIN = '''runs = {}
for algo in ("oraac", "o-d4pg"):
    cfg = offline.OfflineConfig(dataset=DATASET, algo=algo, steps=STEPS, eval_every=max(STEPS // 10, 1),
                                eval_episodes=5 if QUICK else 20, final_episodes=10 if QUICK else 100, data_size=SIZE)
    res = offline.run(cfg, dataset=ds)
    runs[res["label"]] = [res]
    for key in ("selected", "final"):
        m = res[key]
        print(f"{res['label']:>10} {key:>8}: CVaR_0.1 {m['cvar_0.1']:7.1f}  mean {m['mean']:7.1f}  "
              f"duration {m['duration']:5.1f}  risky steps {m['risky_fraction']:.1%}")'''

FIGS = '''plots_offline.learning_curves({DATASET: runs});
plots_offline.risk_histograms({DATASET: runs});'''

SWEEP = '''# Results of the full sweep, if it has been run: python -m tinyoraac.table --datasets DATASET_NAME --out runs/table
# (read from each finished run's results.json, whatever sweep command made it)
root = Path.cwd().parent if Path.cwd().name == "notebooks" else Path.cwd()
jobs = table.make_jobs([DATASET], list(table.ROWS), 5, root / "runs" / "table")
cells = table.collect(jobs).get(DATASET, {})
for row, cell in cells.items():
    s = cell["summary"]
    print(f"{row:>12}  CVaR_0.1 {s['cvar_0.1']['mean']:7.1f} ({s['cvar_0.1']['std']:.1f})  "
          f"mean {s['mean']['mean']:7.1f} ({s['mean']['std']:.1f})  n = {len(cell['per_seed'])}")
if not cells:
    print(f"no sweep results under {root / 'runs' / 'table'}: run the command above (README, 'Offline MuJoCo')")'''

TEXT = {
    "02": dict(dataset="halfcheetah-medium", steps=3000, title="Offline MuJoCo, medium data: O-RAAC against O-D4PG",
               intro="""The paper's Section 5.2 trains on D4RL's *medium* datasets, collected by a policy that is neither
good nor bad, with rewards made stochastic: every step in a risky region (too fast for HalfCheetah, too
tilted for Hopper and Walker2d) costs a large penalty with probability 0.1. O-RAAC maximises CVaR_0.1 of the
learned return distribution; O-D4PG, the same algorithm with the neutral distortion, maximises its mean.
We make the datasets ourselves (`python -m tinyoraac.data`), train both agents for a few minutes, and ask
where the risk goes.""",
               closing="""**Reading the numbers.** The paper's claim is that O-RAAC gets the highest CVaR_0.1 with a mean
comparable to the risk-neutral agents, by moving the risk variable into the safe region (the histogram
above). That needs a trade-off: risky behaviour that *pays* on average, so that the mean-maximiser keeps it.
The cell on rewards says whether this dataset has one; where it does not, both agents learn to avoid the risk
and their CVaRs are close. The README's 'Offline MuJoCo' section has the multi-seed figures."""),
    "03": dict(dataset="halfcheetah-expert", steps=3000, title="Offline MuJoCo, expert data: risk aversion and the mean",
               intro="""The paper's Section 5.3 turns to the *expert* datasets. They are narrow: an expert visits few states
and takes nearly one action in each, so the bootstrapped critic is trusted far from the data. The paper
argues (eq. 9) that a risk-averse criterion is a distributionally robust one, which makes O-RAAC cautious
where the critic is uncertain, so that optimising CVaR_0.1 can *help the mean* when data is not diverse.
We check that on our own expert data.""",
               closing="""**Reading the numbers.** Compare the two agents' *means*, not only their CVaRs: the paper reports
O-RAAC's mean on the expert datasets above O-D4PG's. On halfcheetah-expert our sweep agrees (5 seeds, default
budget: O-RAAC_0.1 CVaR_0.1 568, mean 638; O-D4PG −12 and 388; the cell above prints the current numbers):
O-D4PG's mean-maximising actor leaves the narrow data and its critic is wrong there, while the CVaR actor
stays where the critic's lower quantiles are high, which is also where the data is. One seed of a few
minutes can still land anywhere; the README's 'Offline MuJoCo' section has the table, and says where our
data departs from the paper's (hopper-expert: both agents learn to fall early, which avoids the penalties).
Run `DATASET = "hopper-expert"` or `"walker2d-expert"` in the first cell to see the other expert datasets."""),
}


def build(key: str) -> None:
    t = TEXT[key]
    md, code = nbf.v4.new_markdown_cell, nbf.v4.new_code_cell
    cells = [
        md(f"# {t['title']}\n\n{t['intro']}\n\nThe notebook runs top to bottom on a laptop CPU in a few minutes; "
           "set `TINYORAAC_NB_QUICK=1` for a tiny budget."),
        code(SETUP.format(dataset=t["dataset"], steps=t["steps"])),
        md("## The data and its risky region\n\n`data.load` makes the dataset on first use with the shipped "
           "behaviour policy (`tinyoraac/policies/`). Left: where the risk variable lies in the data; right: "
           "the behaviour's episode returns with and without the stochastic penalty."),
        code(DATA),
        md("## The relabelled rewards\n\n`rewards` holds one realization of the stochastic reward "
           "R = r̄ − p·1{risky}·B; `data.relabel` draws another with the same penalty function the environment "
           "uses online. The paper estimates the behaviour's return by chunks of the data (Appendix, 'Behavior "
           "policies'); the episodes give it directly."),
        code(REWARDS),
        md("## Training O-RAAC (CVaR_0.1) and O-D4PG (mean)\n\n`offline.run` is what "
           "`python -m tinyoraac.offline` runs: train, evaluate every k steps on 20 episodes, select the "
           "checkpoint with the best CVaR_0.1, and evaluate the selected and the final policies on 100 fresh "
           "episodes."),
        code(TRAIN),
        md("## Learning curves and where the risk goes\n\nThe second figure is the paper's 'medium_hist': the "
           "risk variable under the data and under each agent's selected policy, the safe region shaded."),
        code(FIGS),
        md("## The multi-seed sweep\n\nOne seed and a few minutes of training are a demonstration, not a "
           "result: seeds differ by hundreds. The table command runs five seeds per agent in parallel."),
        code(SWEEP.replace("DATASET_NAME", t["dataset"])),
        md(t["closing"]),
    ]
    nb = nbf.v4.new_notebook(cells=cells, metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                                   "language": "python"}})
    name = {"02": "02_mujoco_medium.ipynb", "03": "03_mujoco_expert.ipynb"}[key]
    nbf.write(nb, HERE / name)
    print("wrote", HERE / name)


if __name__ == "__main__":
    import sys
    for k in sys.argv[1:] or TEXT:     # e.g. `python notebooks/_build_02_03_mujoco.py 03` rebuilds one
        build(k)
