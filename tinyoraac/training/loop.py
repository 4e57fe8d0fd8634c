"""The offline training loop: Algorithm 1's loop over a fixed dataset, for any agent of ``tinyoraac.agent``.

Every agent's ``train`` is ``loop.train(AGENT, config, dataset, ...)``: batches drawn uniformly from the dataset,
one ``agent.update`` each, evaluations every ``eval_every`` steps with the checkpoint of the best CVaR_0.1 kept
(Appendix "MuJoCo"), checkpoints that resume bit for bit. The config is an ``agent.AgentConfig`` (``seed``,
``steps``, ``batch_size``, ``eval_every``, ``log_every``, ``normalize_states``). A run is a :class:`Run` (its
generator, agent state, history); Ctrl-C, divergence, progress and the checkpoints' schedule are the skeleton's
(``training.skeleton``), which drives one run here and several in lockstep elsewhere.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..nn import F32, tree_copy
from ..utils import TinyOraacError
from . import checkpoint, skeleton


def batches_from(dataset: dict, state):
    """Normalised float32 arrays of a D4RL-style dataset, and a function idx -> batch."""
    s = (np.asarray(dataset["observations"], F32) - state.s_mean) / state.s_std
    s2 = (np.asarray(dataset["next_observations"], F32) - state.s_mean) / state.s_std
    a = np.clip(np.asarray(dataset["actions"], F32), state.low, state.high)
    r = np.asarray(dataset["rewards"], F32)
    d = np.asarray(dataset["terminals"], F32)
    return lambda idx: {"s": s[idx], "a": a[idx], "r": r[idx], "s2": s2[idx], "d": d[idx]}


class Run(skeleton.Run):
    """One offline run of ``agent`` with ``config`` on ``dataset``: its generator, agent state and history.

    A step is one update: ``sample()`` (a batch, drawn with the run's generator), ``agent.update`` with ``rng``,
    ``check()``, ``record(metrics)`` (log, evaluation). Its position is the update count, ``state.step``. The
    arguments are those of :func:`train`."""

    def __init__(self, agent, config, dataset: dict, *, low=-1.0, high=1.0, evaluate=None, checkpoint_dir=None,
                 checkpoint_every: int = 0, resume: bool = False, name: str | None = None):
        self.T = T = len(dataset["rewards"])
        if config.batch_size > T:
            raise TinyOraacError(f"batch_size {config.batch_size} is larger than the dataset ({T} transitions); "
                                 f"lower batch_size or use a larger dataset")
        self.agent, self.config, self.evaluate, self.name = agent, config, evaluate, name or agent.name
        self.dir, self.every, self.total, self.metrics = checkpoint_dir, checkpoint_every, config.steps, {}
        self.rng = rng = np.random.default_rng(config.seed)
        obs = np.asarray(dataset["observations"], F32)
        S, A = obs.shape[1], np.asarray(dataset["actions"]).shape[1]
        mean_s, std_s = (obs.mean(0), obs.std(0) + F32(1e-3)) if config.normalize_states else (None, None)
        self.state = agent.init(config, S, A, low, high, rng, mean_s, std_s)
        self.history = {"config": config.to_dict(), "log": [], "evals": [], "state": self.state, "best": None}
        if resume:
            self.resume()           # before the batches: the checkpoint holds the state normaliser
        self.start = self.state.step
        self.get_batch = batches_from(dataset, self.state)

    @property
    def position(self) -> int:
        return self.state.step

    def sample(self) -> dict:
        """The next batch: ``batch_size`` transitions drawn uniformly with the run's generator."""
        return self.get_batch(self.rng.integers(0, self.T, self.config.batch_size))

    def record(self, metrics: dict) -> None:
        """After an update with ``metrics`` (floats): the log and the evaluation when due."""
        step, cfg = self.state.step, self.config
        self.metrics = metrics
        if step % cfg.log_every == 0:
            self.history["log"].append({"step": step, **metrics})
        if self.evaluate is not None and cfg.eval_every and step % cfg.eval_every == 0 and step > cfg.eval_start:
            self.run_eval()

    def run_eval(self) -> None:
        """Evaluate the deterministic policy now; keep its parameters if its CVaR_0.1 is the best so far."""
        state, history = self.state, self.history
        metrics = self.evaluate(lambda s: self.agent.act(state, s))
        history["evals"].append({"step": state.step, **metrics})
        best = history["best"]
        if best is None or metrics["cvar_0.1"] > best["metrics"]["cvar_0.1"]:
            history["best"] = {"step": state.step, "metrics": metrics, "params": tree_copy(state.params)}

    def postfix(self) -> dict:
        return {k: v for k, v in self.metrics.items() if k.endswith("loss")}

    def state_tree(self) -> tuple[dict, dict]:
        """``(tree, meta)`` of the run now: the agent's arrays and the best parameters so far (arrays); the step,
        generator, config, log, evaluations, agent extras and the best evaluation (JSON)."""
        state, history = self.state, self.history
        best = history["best"]
        tree = checkpoint.agent_tree(state)
        if best is not None:
            tree["best_params"] = best["params"]
        meta = {"version": checkpoint.VERSION, "step": state.step, "rng": self.rng.bit_generator.state,
                "config": checkpoint.jsonable(state.config.to_dict()), "log": history["log"],
                "evals": history["evals"], "extras": checkpoint.jsonable(state.extras),
                "best": None if best is None else {"step": best["step"], "metrics": best["metrics"]}}
        return tree, meta

    def restore(self, tree: dict, meta: dict) -> None:
        """Put ``state_tree``'s ``(tree, meta)`` back into this freshly made run (in place). Refuses a checkpoint
        of another version or made with another config (``checkpoint.CheckpointMismatch``, naming the fields)."""
        path = Path(self.dir) / checkpoint.FILE
        if meta.get("version") != checkpoint.VERSION:
            raise TinyOraacError(f"{path} has checkpoint version {meta.get('version')}, expected {checkpoint.VERSION}")
        checkpoint.refuse_other_settings(path, checkpoint.jsonable(self.state.config.to_dict()), meta["config"])
        checkpoint.restore_agent(self.state, tree, meta["step"])
        self.state.extras.update(meta.get("extras") or {})
        self.rng.bit_generator.state = meta["rng"]
        best = meta["best"]
        if best is not None:
            best["params"] = tree["best_params"]
        self.history.update(log=meta["log"], evals=meta["evals"], best=best)


def train(agent, config, dataset: dict, *, low=-1.0, high=1.0, evaluate=None, progress: bool = True,
          checkpoint_dir=None, checkpoint_every: int = 0, resume: bool = False, name: str | None = None) -> dict:
    """Train ``agent`` (an ``agent.Agent``) with ``config`` on ``dataset`` (D4RL keys) for ``config.steps`` updates.

    ``evaluate(act_fn) -> {metric: value}`` (optional) is called every ``config.eval_every`` steps with the
    deterministic policy on raw states; the parameters with the best ``cvar_0.1`` are kept in ``history["best"]``
    (the first of equal values). With ``checkpoint_dir`` the run is saved there every ``checkpoint_every`` steps,
    at the end and on Ctrl-C; ``resume=True`` continues it, ending with exactly the parameters of an
    uninterrupted run. ``low``, ``high``: the action bounds; ``name``: of the progress line (default the agent's).
    History: ``{"config", "log": [{step, metrics}], "evals": [{step, metrics}], "state", "best"}``.
    """
    run = Run(agent, config, dataset, low=low, high=high, evaluate=evaluate, checkpoint_dir=checkpoint_dir,
              checkpoint_every=checkpoint_every, resume=resume, name=name)
    return run.train(progress)
