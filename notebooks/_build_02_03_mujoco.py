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
from tinyoraac.data.tradeoff import per_step, reference_check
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
t = per_step(ds)
print(f"a risky step earns {t['gain']:+.2f} over a safe one and costs {t['expected_penalty']:.2f} in expectation "
      f"(ρ = {t['ratio']:.2f}): " + ("risky steps pay on average" if t["pays_on_average"] else
                                   "avoiding risk is also what the mean prefers"))
print(f"over the critic's horizon ({t['horizon']} steps, γ = 0.9): gain {t['horizon_gain']:.1f}, CVaR_0.1 of the "
      f"penalty {t['horizon_tail_penalty']:.1f}: " + ("in the tail the safe step is better" if t["heavy_tail"] else
                                                      "the tail is light"))'''

REFERENCE = '''check = reference_check(DATASET, episodes=20 if QUICK else 500)   # 2 × 500 episodes: one to two minutes
for role in ("safer", "riskier"):
    r = check[role]
    print(f"{role:>8} {r['policy']:>36}: mean {r['mean']:6.1f} ± {r['se_mean']:4.1f}   "
          f"CVaR_0.1 {r['cvar_0.1']:6.1f} ± {r['se_cvar']:4.1f}   risky steps {r['risky_steps']:5.1f}")
print(f"riskier − safer: mean {check['d_mean']:+.1f} ± {check['se_d_mean']:.1f}, "
      f"CVaR_0.1 {check['d_cvar_0.1']:+.1f} ± {check['se_d_cvar_0.1']:.1f} -> "
      + ("a real choice: the mean prefers the riskier behaviour, CVaR_0.1 the safer" if check["passes"]
         else "no clear choice on these episodes"))'''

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
good nor bad, with rewards made stochastic: R = r̄ − c·1{risky}·B_p, a large penalty c with a small probability p
whenever the state is in a risky region. Here the risky region is "faster than v̄", and the data mix a
cautious and a bold gait (HalfCheetah) or drive one policy at changing target speeds (Hopper, Walker2d), with
c, p and v̄ chosen so that **speed pays on average but costs in the tail** (docs/datasets.md, "The risk
design"). O-RAAC maximises CVaR_0.1 of the learned return distribution; O-D4PG, the same algorithm with the
neutral distortion, maximises its mean. We make the dataset ourselves (`python -m tinyoraac.data`), check that
it holds a real choice, train both agents for a few minutes, and ask where each one goes.""",
               closing="""**Reading the numbers.** This dataset holds a real choice (the reference check above: the bold
gait earns more on average and loses in the tail). On this one seed and 3,000 steps both agents' *selected*
checkpoints are cautious (no risky steps; CVaR_0.1 297 and 283, means 308 and 291): the protocol selects every
agent's checkpoint by CVaR_0.1, which pulls O-D4PG's choice towards caution too. The *final* checkpoints both
drift into the risky region (69 % and 55 % of their steps) and lose the tail (CVaR_0.1 −46 and −51). Over
seeds 0–1 at the default 6,000 steps (the sweep cell) O-RAAC_0.1 is *not* above O-D4PG on this dataset:
a CVaR_0.1 of 123 (174) against 254 (29). So the data now have the paper's trade-off, but at our CPU budget
the critics do not yet turn it into the paper's result reliably: the penalty is rare (p = 0.02), and a few
thousand updates see too few penalised transitions to learn the tail of each action apart from its mean.
The README's 'Offline MuJoCo' section has the multi-seed table and the reading of it."""),
    "03": dict(dataset="halfcheetah-expert", steps=3000, title="Offline MuJoCo, expert data: risk aversion and the mean",
               intro="""The paper's Section 5.3 turns to the *expert* datasets. They are narrow: an expert visits few states
and takes nearly one action in each, so the bootstrapped critic is trusted far from the data. The paper
argues (eq. 9) that a risk-averse criterion is a distributionally robust one, which makes O-RAAC cautious
where the critic is uncertain, so that optimising CVaR_0.1 can *help the mean* when data is not diverse.
We check that on our own expert data.""",
               closing="""**Reading the numbers.** Compare the two agents' *means*, not only their CVaRs: the paper reports
O-RAAC's mean on the expert datasets above O-D4PG's. On this seed and 3,000 steps the selected checkpoints are
close (O-RAAC_0.1 CVaR_0.1 345, mean 662; O-D4PG 354 and 646, each about half of its steps risky), but the final
ones part: O-RAAC_0.1 keeps 44 / 533 while O-D4PG falls to −23 / 369, as its mean-maximising actor leaves the
narrow data where its critic is wrong. Over seeds 0–1 at 6,000 steps (the sweep cell) O-RAAC_0.1 has the higher
CVaR_0.1 (389 against 323) at the same mean (639 and 642); the VAE, which only imitates, has the highest mean
(683). On the paper-penalty data (`halfcheetah-expert-paper`, 5 seeds, README) the gap was wider: 568 / 638
against −12 / 388. Run `DATASET = "hopper-expert"` or `"walker2d-expert"` in the first cell to see the other
expert datasets; their behaviours keep moving for the whole 500 steps, and so do the agents' selected
checkpoints."""),
}


def build(key: str) -> None:
    t = TEXT[key]
    md, code = nbf.v4.new_markdown_cell, nbf.v4.new_code_cell
    cells = [
        md(f"# {t['title']}\n\n{t['intro']}\n\nThe notebook runs top to bottom on a laptop CPU in a few minutes; "
           "set `TINYORAAC_NB_QUICK=1` for a tiny budget."),
        code(SETUP.format(dataset=t["dataset"], steps=t["steps"])),
        md("## The data and its risky region\n\n`data.load` makes the dataset on first use with the shipped "
           "behaviour policies (`tinyoraac/policies/`). Left: where the risk variable lies in the data; right: "
           "the behaviour's episode returns with and without the stochastic penalty."),
        code(DATA),
        md("## The relabelled rewards\n\n`rewards` holds one realization of the stochastic reward "
           "R = r̄ − p·1{risky}·B; `data.relabel` draws another with the same penalty function the environment "
           "uses online. The paper estimates the behaviour's return by chunks of the data (Appendix, 'Behavior "
           "policies'); the episodes give it directly."),
        code(REWARDS),
        md("## Is there a choice? The two behaviours before any learning\n\nThe data mix a safer and a "
           "riskier behaviour (`DatasetSpec.reference`). Run each in the stochastic environment, with the "
           "data's action noise, on the evaluation protocol's seeds: a real trade-off means the riskier one "
           "has the higher mean **and** the lower CVaR_0.1, each by more than twice its standard error "
           "(`python -m tinyoraac.data table` prints this for every dataset). The tail is rare (p = 0.02–0.03), "
           "so it takes a few hundred episodes to see: with 200 the CVaR_0.1 difference on halfcheetah-medium is "
           "within two standard errors."),
        code(REFERENCE),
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
