"""One offline MuJoCo run of Section 4.2: train on a dataset, select a checkpoint, evaluate, write results.

The command is ``python -m tinyoraac.offline`` (``tinyoraac/offline.py``).

The evaluation protocol (Appendix "MuJoCo"), stated once here and tested in ``tests/end_to_end/test_offline.py``:
  * every ``eval_every`` gradient steps the deterministic policy runs ``eval_episodes`` (20) episodes of the
    stochastic-reward environment, batched (``evaluate.rollouts``: one policy call per time step for all of
    them), on the same episode seeds at every checkpoint, so that checkpoints are compared on equal terms;
  * like the paper, the checkpoint with the best CVaR_0.1 of those 20 episodes is **selected**;
  * the selected and the **final** policies are then evaluated on ``final_episodes`` (100) *fresh* episodes
    (other seeds: the selection's luck does not carry into the reported numbers), so the reader sees what
    the selection adds;
  * metrics: CVaR_0.1 (empirical Acerbi, ``metrics.cvar``: defined for any number of episodes), mean return,
    duration (steps per episode), risky steps per episode and the fraction of risky steps.

The algorithms, their agents and their configs are ``experiments/algorithms.py`` (an open registry, ``register``).
The run writes ``OUT/results.json`` (config, history, metrics), ``OUT/selected.npz`` and ``OUT/final.npz``.
``run_population`` does the same for several seeds trained as one population, each with exactly its own numbers.
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import data, nn
from ..agent import AgentConfig
from ..envs.mujoco import dataset_spec, make_env
from ..lib import fields
from ..lib.fields import setting
from ..training import checkpoint, evaluate, loop, population, population_offline
from ..training.evaluate import EVAL_SEED, FINAL_SEED, risk_histogram  # the episode seeds of the protocol
from ..utils import DivergenceError, TinyOraacError, write_json
from . import algorithms
from .algorithms import ALGORITHMS, agent_config, register  # noqa: F401  (register: for other files' algorithms)


PRESETS = tuple(AgentConfig.presets())   # the presets every agent has: "cpu", "cpu-6k", "paper"


@dataclass
class OfflineConfig:
    """One (dataset, algorithm, seed) run: the experiment's own settings, and the agent's config ``agent``, made
    from the agent's preset and the run's ``settings`` (``algorithms.agent_config``; None for the behaviour)."""
    dataset: str = setting("hopper-medium", "dataset name (python -m tinyoraac.data list)")
    algo: str = setting("oraac", "algorithm (see ALGORITHMS)")
    seed: int = setting(0, "seed of training and evaluation", at_least=0)
    preset: str = setting("cpu", "the agent's preset: \"cpu\" (Table 1's recipe, minutes), \"cpu-6k\" (the previous "
                                 "one) or \"paper\" (the Appendix's, hours)", choices=PRESETS)
    eval_episodes: int = setting(20, "episodes per training-time evaluation (paper: 20)", at_least=1)
    final_episodes: int = setting(100, "episodes of the final evaluation (paper: 100)", at_least=1)
    data_size: int = setting(data.DEFAULT_SIZE, "transitions of the dataset", at_least=1)
    data_seed: int = setting(0, "seed the dataset was made with", at_least=0)
    settings: dict = setting(help="the agent's settings that differ from its preset, e.g. {\"steps\": 12000}",
                             factory=dict)
    agent: object = dataclasses.field(init=False, repr=False, compare=False)   # the agent's Config (or None)

    def __post_init__(self):
        fields.check(self)
        dataset_spec(self.dataset)  # raises with the list of names
        if self.algo not in ALGORITHMS:
            raise TinyOraacError(f"unknown algorithm {self.algo!r}; choose one of {sorted(ALGORITHMS)}")
        self.agent = agent_config(self.algo, self.dataset, self.seed, self.preset, self.settings)  # checks them all
        if self.agent is not None and self.agent.batch_size > self.data_size:  # known before the data are made
            raise TinyOraacError(f"batch_size {self.agent.batch_size} is larger than the dataset ({self.data_size} "
                                 f"transitions); lower batch_size to at most {self.data_size} or raise data_size")

    def to_dict(self) -> dict:
        """What results.json and run.json record: the run's settings, the agent's whole config (or None), and the
        dataset's design (risk spec, behaviour policies): a run on a redesigned dataset of the same name is
        another run. Two runs are the same run when their ``to_dict`` are equal (``table.is_done``)."""
        spec = dataset_spec(self.dataset)
        design = {"risk": spec.risk.to_dict(), "policies": [list(p) for p in spec.policies],
                  "switch": spec.switch, "speeds": list(spec.speeds)}
        own = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("settings", "agent")}
        return {**own, "agent": None if self.agent is None else self.agent.to_dict(), "design": design}

    @property
    def label(self) -> str:
        """The run's Table 1 row: ``O-RAAC_0.1``, ``O-D4PG``, ``VAE``, ..."""
        return algorithms.label(self.algo, self.agent)


def saved_config(folder) -> OfflineConfig:
    """The settings a run saved in ``folder/run.json``; an error if its dataset has been redesigned since."""
    try:
        saved = json.loads((Path(folder) / "run.json").read_text())
    except OSError:
        raise TinyOraacError(f"{folder}: no run.json there; is it a run folder?") from None
    design, agent = saved.pop("design", None), saved.pop("agent", None)
    try:
        cfg = OfflineConfig(**saved, settings=agent or {})
    except TypeError:
        raise TinyOraacError(f"{folder}/run.json was written by an earlier version of tinyoraac (its settings are "
                             f"not today's fields); run it again in another folder") from None
    if design is not None and json.loads(json.dumps(cfg.to_dict()["design"])) != design:
        raise TinyOraacError(f"{folder} was trained on an earlier design of {cfg.dataset} (risk or behaviour "
                             f"policies differ from the registry's); start a new run in another folder")
    return cfg


# ---------------------------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------------------------
def evaluate_policy(dataset: str, act: Callable, episodes: int, seed: int, record: bool = False) -> dict:
    """Batched episodes of the dataset's stochastic-reward env; the metrics of the protocol (and the rollouts)."""
    res = evaluate.evaluate(lambda: make_env(dataset), act, episodes=episodes, seed=seed, record=record)
    out = evaluate.summary(res)
    out["risky_fraction"] = float(res["risky"].sum() / max(res["lengths"].sum(), 1))
    return (out, res) if record else out


def run(cfg: OfflineConfig, out: str | Path | None = None, dataset: dict | None = None,
        checkpoint_every: int = 1000, resume: str | bool = "auto") -> dict:
    """Train, select, evaluate; write ``out/results.json`` and parameters if ``out`` is given. Returns results.

    With ``out``, the settings go to ``out/run.json`` and the training state to ``out/checkpoint.npz`` every
    ``checkpoint_every`` steps (and on Ctrl-C). A folder holding a checkpoint of the same settings continues
    from it with identical results; with ``resume="auto"`` a checkpoint of other settings is replaced (with a
    message), with ``resume=True`` it is an error.
    """
    t0 = time.time()
    ds = dataset if dataset is not None else data.load(cfg.dataset, size=cfg.data_size, seed=cfg.data_seed)
    algo = ALGORITHMS[cfg.algo]
    results = _results(cfg, ds)
    if algo.agent is None:  # the behaviour policy: the dataset's own estimate
        est = data.behavior_estimate(ds, np.random.default_rng(cfg.seed))
        horizon = ds["metadata"]["horizon"]
        results["selected"] = results["final"] = {"cvar_0.1": est["cvar_0.1"]["mean"], "mean": est["mean"]["mean"],
                                                  "duration": float(horizon), "estimate": est}
    else:
        history = training_run(cfg, out, ds, checkpoint_every, resume).train(name=algo.label)
        _select_and_evaluate(cfg, out, ds, history, results)
    results["runtime_s"] = time.time() - t0
    if out is not None:
        write_json(Path(out) / "results.json", results)
    return results


def run_population(cfgs: list, outs: list, dataset: dict | None = None, checkpoint_every: int = 1000,
                   resume: str | bool = "auto") -> list:
    """``run`` for each of ``cfgs`` (one dataset; seeds of one agent whose configs differ only in seed and
    distortion, e.g. a Table 1 row's seeds, or O-RAAC_0.1 beside O-D4PG) trained as one population
    (``training.population_offline``); ``outs``: their folders (or Nones). Each seed's results, files and
    checkpoints are exactly those of ``run(cfgs[p], outs[p])`` but ``runtime_s`` (the population's training time
    divided by its size, plus the seed's own final evaluations) and ``population`` (its size).

    A seed that diverges stops as it would alone (no results, its last good checkpoint kept); the others train
    to the end and are written, then a ``DivergenceError`` names the diverged seeds."""
    t0 = time.time()
    first = cfgs[0]
    if len({(c.dataset, c.data_size, c.data_seed, ALGORITHMS[c.algo].agent) for c in cfgs}) > 1:
        raise TinyOraacError("the runs of a population need one dataset and one agent")
    ds = dataset if dataset is not None else data.load(first.dataset, size=first.data_size, seed=first.data_seed)
    runs = [training_run(c, o, ds, checkpoint_every, resume) for c, o in zip(cfgs, outs)]
    histories = population_offline.train(runs, name="/".join(dict.fromkeys(c.label for c in cfgs)))
    share, out_list, failed = (time.time() - t0) / len(cfgs), [], []
    for cfg, out, history in zip(cfgs, outs, histories):
        if isinstance(history, DivergenceError):
            failed.append(f"{cfg.label} seed {cfg.seed}: {history}")
            continue
        t1, results = time.time(), _results(cfg, ds)
        _select_and_evaluate(cfg, out, ds, history, results)
        results.update(runtime_s=share + time.time() - t1, population=len(cfgs))
        if out is not None:
            write_json(Path(out) / "results.json", results)
        out_list.append(results)
    if failed:
        raise DivergenceError(f"{len(failed)} of {len(cfgs)} runs diverged (the others finished): " + "; ".join(failed))
    return out_list


def population_ok(cfg: OfflineConfig) -> bool:
    """Can this run train in a population (``run_population``)? Agents of oraac and wcpg (not BCQ's best of n)."""
    algo = ALGORITHMS[cfg.algo]
    return algo.agent is not None and population.unsupported(cfg.agent) is None


def _results(cfg: OfflineConfig, ds: dict) -> dict:
    return {"config": cfg.to_dict(), "label": cfg.label, "dataset": {k: ds["metadata"].get(k) for k in
                                                                     ("name", "env_id", "risk", "size")}}


def training_run(cfg: OfflineConfig, out, ds: dict, checkpoint_every: int, resume) -> loop.Run:
    """The ``loop.Run`` of ``cfg``: its evaluations, checkpoints in ``out`` (``run.json`` written), resumed if
    asked; a checkpoint of other settings starts afresh (``resume="auto"``, with a message) or is an error."""
    def evaluate_fn(act_fn):
        return evaluate_policy(cfg.dataset, act_fn, cfg.eval_episodes, EVAL_SEED + 1000 * cfg.seed)
    if out is not None:
        write_json(Path(out) / "run.json", cfg.to_dict())
    agent = ALGORITHMS[cfg.algo].agent
    kw = dict(evaluate=evaluate_fn, checkpoint_dir=out, checkpoint_every=checkpoint_every if out is not None else 0)
    try:
        return loop.Run(agent, cfg.agent, ds, resume=bool(resume) and out is not None, **kw)
    except checkpoint.CheckpointMismatch as e:
        if resume != "auto":
            raise
        print(f"tinyoraac: {e}; starting this run afresh", file=sys.stderr)
        return loop.Run(agent, cfg.agent, ds, resume=False, **kw)


def _select_and_evaluate(cfg: OfflineConfig, out, ds: dict, history: dict, results: dict) -> None:
    """The protocol after training: the final and the selected policies on fresh episodes, the risk histogram,
    ``final.npz`` and ``selected.npz`` in ``out``."""
    agent = ALGORITHMS[cfg.algo].agent
    state, best = history["state"], history["best"]
    final_seed = FINAL_SEED + 1000 * cfg.seed
    results["final"] = evaluate_policy(cfg.dataset, lambda s: agent.act(state, s), cfg.final_episodes, final_seed)
    selected = dataclasses.replace(state, params=best["params"]) if best else state
    results["selected"], rollouts = evaluate_policy(cfg.dataset, lambda s: agent.act(selected, s),
                                                    cfg.final_episodes, final_seed, record=True)
    results["risk_histogram"] = risk_histogram(ds, rollouts["obs"])
    results["selected"]["step"] = best["step"] if best else state.step
    results["evals"], results["log"] = history["evals"], history["log"]
    if out is not None:
        for name, st in (("final", state), ("selected", selected)):
            nn.save(Path(out) / f"{name}.npz", {"params": st.params, "s_mean": st.s_mean, "s_std": st.s_std})
