"""Peer check: d3rlpy's IQL, BCQ or BC trained on a tinyoraac dataset, evaluated with tinyoraac's env and metrics.

d3rlpy (PyTorch) stays out of the project's dependencies: run this in a venv of its own (docs/results.md, "Peers"):

    python3 -m venv ~/peer-venv && ~/peer-venv/bin/pip install torch==2.13.0 d3rlpy==2.8.1 -e .
    ~/peer-venv/bin/python benchmarks/peer_d3rlpy.py hopper-medium --algo iql --steps 6000 --seed 7

BCQ is risk-neutral and built as O-D4PG is (a VAE, a perturbation actor, twin Q's where O-D4PG has a
distributional critic), with 10 action samples; IQL learns its values by expectile regression and never evaluates
actions outside the data; BC imitates. All three train ``--steps`` gradient steps with B = 256 (γ = 0.9 for the
two with a critic, as the CPU preset) on the dataset from tinyoraac's cache (made on first use), then the final
policy runs ``--episodes`` episodes in tinyoraac's stochastic environment on the final-evaluation seeds of the
offline protocol. Prints one JSON line: CVaR_0.1, mean, duration, risky steps and the training seconds.
One thread; what the published runs cost and gave: docs/results.md, "Peers".
"""
import argparse
import json
import os
import sys
import time

for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[k] = "1"                                   # before NumPy and PyTorch are imported
import numpy as np

try:
    import d3rlpy
    import torch
except ImportError:
    sys.exit("peer_d3rlpy.py needs PyTorch and d3rlpy, in a venv of its own: python3 -m venv ~/peer-venv && "
             "~/peer-venv/bin/pip install torch==2.13.0 d3rlpy==2.8.1 -e .   (docs/results.md, \"Peers\")")

from tinyoraac import data
from tinyoraac.envs.mujoco import make_env
from tinyoraac.training import evaluate
from tinyoraac.training.evaluate import FINAL_SEED       # the episode seeds of the final evaluation (200,000 on)


def make_algo(name: str):
    """The d3rlpy algorithm ``name`` (bcq, iql or bc) with the settings of the published peer runs."""
    scaler = d3rlpy.preprocessing.StandardObservationScaler()
    if name == "bcq":
        cfg = d3rlpy.algos.BCQConfig(batch_size=256, gamma=0.9, tau=0.05, n_action_samples=10,
                                     observation_scaler=scaler)
    elif name == "bc":
        cfg = d3rlpy.algos.BCConfig(batch_size=256, observation_scaler=scaler)
    else:
        cfg = d3rlpy.algos.IQLConfig(batch_size=256, gamma=0.9, observation_scaler=scaler)
    return cfg.create(device="cpu:0")


def run(dataset: str, algo_name: str = "iql", steps: int = 12000, seed: int = 7, episodes: int = 100,
        size: int | None = None) -> dict:
    """Train ``algo_name`` on ``dataset`` for ``steps`` steps and evaluate it: the summary as a dict."""
    ds = data.load(dataset) if size is None else data.load(dataset, size=size)
    mdp = d3rlpy.dataset.MDPDataset(observations=ds["observations"], actions=ds["actions"], rewards=ds["rewards"],
                                    terminals=ds["terminals"].astype(np.float32),
                                    timeouts=ds["timeouts"].astype(np.float32))
    d3rlpy.seed(seed)
    algo = make_algo(algo_name)
    t0 = time.time()
    algo.fit(mdp, n_steps=steps, n_steps_per_epoch=steps, show_progress=False, save_interval=10**9,
             experiment_name=f"peer_{algo_name}", with_timestamp=False,
             logger_adapter=d3rlpy.logging.NoopAdapterFactory())
    train_s = time.time() - t0
    envs = [make_env(dataset) for _ in range(episodes)]
    res = evaluate.rollouts(envs, lambda obs: algo.predict(np.asarray(obs, np.float32)), seed=FINAL_SEED)
    summ = evaluate.summary(res)
    return {"dataset": dataset, "algo": algo_name, "steps": steps, "seed": seed, "train_s": round(train_s, 1),
            **{k: (round(float(v), 2) if np.isscalar(v) else v) for k, v in summ.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", help="a tinyoraac dataset name (hopper-medium, halfcheetah-expert, ...)")
    ap.add_argument("--algo", default="bcq", choices=["bcq", "iql", "bc"], help="the d3rlpy algorithm")
    ap.add_argument("--steps", type=int, default=12000, help="gradient steps (Table 1's budget: 12000)")
    ap.add_argument("--seed", type=int, default=7, help="d3rlpy's seed")
    ap.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    ap.add_argument("--data-size", type=int, default=None,
                    help="the dataset's transitions (default: the standard 200k file; 20000 is --quick's)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    print(json.dumps(run(a.dataset, a.algo, a.steps, a.seed, a.episodes, a.data_size)))


if __name__ == "__main__":
    main()
