"""The offline training loop: Algorithm 1's loop over a fixed dataset, for any agent of ``tinyoraac.agent``.

Every agent's ``train`` is ``loop.train(AGENT, config, dataset, ...)``: batches drawn uniformly from the dataset,
one ``agent.update`` each, evaluations every ``eval_every`` steps with the checkpoint of the best CVaR_0.1 kept
(Appendix "MuJoCo"), checkpoints that resume bit for bit, Ctrl-C between steps, divergence errors. The config is
an ``agent.AgentConfig`` (``seed``, ``steps``, ``batch_size``, ``eval_every``, ``log_every``, ``normalize_states``).
A run is a :class:`Run` (its generator, agent state, history, checkpoints); ``Run.train`` drives it step by step
(``training.population_offline`` drives several in lockstep).
"""
from __future__ import annotations

import numpy as np

from . import checkpoint
from ..nn import F32, check_finite, tree_copy
from ..utils import DivergenceError, Progress, TinyOraacError, TrainingInterrupted, interrupt_between_steps


def batches_from(dataset: dict, state):
    """Normalised float32 arrays of a D4RL-style dataset, and a function idx -> batch."""
    s = (np.asarray(dataset["observations"], F32) - state.s_mean) / state.s_std
    s2 = (np.asarray(dataset["next_observations"], F32) - state.s_mean) / state.s_std
    a = np.clip(np.asarray(dataset["actions"], F32), state.low, state.high)
    r = np.asarray(dataset["rewards"], F32)
    d = np.asarray(dataset["terminals"], F32)
    return lambda idx: {"s": s[idx], "a": a[idx], "r": r[idx], "s2": s2[idx], "d": d[idx]}


class Run:
    """One offline run of ``agent`` with ``config`` on ``dataset``: its generator, agent state and history.

    A step is ``sample()`` (a batch, drawn with the run's generator), one ``agent.update`` with ``rng``, ``check()``
    (a cheap pass over the parameters now and then) and ``record(metrics)`` (log, evaluation, checkpoint); ``train``
    below does exactly that. The arguments are those of :func:`train`."""

    def __init__(self, agent, config, dataset: dict, *, low=-1.0, high=1.0, evaluate=None, checkpoint_dir=None,
                 checkpoint_every: int = 0, resume: bool = False):
        self.T = T = len(dataset["rewards"])
        if config.batch_size > T:
            raise TinyOraacError(f"batch_size {config.batch_size} is larger than the dataset ({T} transitions); "
                                 f"lower batch_size or use a larger dataset")
        self.agent, self.config, self.evaluate = agent, config, evaluate
        self.dir, self.every = checkpoint_dir, checkpoint_every
        self.rng = rng = np.random.default_rng(config.seed)
        obs = np.asarray(dataset["observations"], F32)
        S, A = obs.shape[1], np.asarray(dataset["actions"]).shape[1]
        mean_s, std_s = (obs.mean(0), obs.std(0) + F32(1e-3)) if config.normalize_states else (None, None)
        self.state = agent.init(config, S, A, low, high, rng, mean_s, std_s)
        self.history = {"config": config.to_dict(), "log": [], "evals": [], "state": self.state, "best": None}
        if resume and checkpoint.exists(checkpoint_dir):
            self.history.update(checkpoint.load(checkpoint_dir, self.state, rng))
        self.get_batch = batches_from(dataset, self.state)

    @property
    def done(self) -> bool:
        return self.state.step >= self.config.steps

    def sample(self) -> dict:
        """The next batch: ``batch_size`` transitions drawn uniformly with the run's generator."""
        return self.get_batch(self.rng.integers(0, self.T, self.config.batch_size))

    def check(self) -> None:
        """After an update: every ``log_every`` steps, FloatingPointError if a parameter is NaN or inf."""
        if self.state.step % self.config.log_every == 0:
            check_finite(self.state.params, f"parameters after step {self.state.step}")

    def record(self, metrics: dict) -> None:
        """After an update with ``metrics`` (floats): the log, the evaluation and the checkpoint when due."""
        step, cfg = self.state.step, self.config
        if step % cfg.log_every == 0:
            self.history["log"].append({"step": step, **metrics})
        if self.evaluate is not None and cfg.eval_every and step % cfg.eval_every == 0 and step > cfg.eval_start:
            self.run_eval()
        if self.every and step % self.every == 0:
            self.save()

    def run_eval(self) -> None:
        """Evaluate the deterministic policy now; keep its parameters if its CVaR_0.1 is the best so far."""
        state, history = self.state, self.history
        metrics = self.evaluate(lambda s: self.agent.act(state, s))
        history["evals"].append({"step": state.step, **metrics})
        best = history["best"]
        if best is None or metrics["cvar_0.1"] > best["metrics"]["cvar_0.1"]:
            history["best"] = {"step": state.step, "metrics": metrics, "params": tree_copy(state.params)}

    def save(self) -> None:
        if self.dir is not None:
            checkpoint.save(self.dir, self.state, self.rng, self.history)

    def diverged(self, error) -> DivergenceError:
        """The error of an update that failed with ``error`` (naming the last good checkpoint)."""
        where = self.dir if checkpoint.exists(self.dir) else "none saved"
        return DivergenceError(f"training diverged: {error}. Last good checkpoint: {where}; lower the "
                               f"learning rates or the reward scale")

    def finish(self) -> dict:
        """Check the parameters, save the last checkpoint; the history (with the final ``state``)."""
        try:
            check_finite(self.state.params, f"parameters after step {self.state.step}")
        except FloatingPointError as e:
            raise DivergenceError(f"training diverged: {e}") from None
        self.save()
        self.history["state"] = self.state
        return self.history

    def train(self, progress: bool = True, name: str | None = None) -> dict:
        """Run the steps left, one ``agent.update`` each; returns :meth:`finish`'s history."""
        agent, state = self.agent, self.state
        with Progress(self.config.steps, name or agent.name, enabled=progress) as bar, \
                interrupt_between_steps() as ctrl_c:
            bar.update(state.step)
            while not self.done:
                if ctrl_c.requested:  # Ctrl-C arrived during the last step: save between steps, then stop
                    self.save()
                    raise TrainingInterrupted(state.step, self.dir)
                try:
                    _, m = agent.update(state, self.sample(), self.rng)
                    m = {k: float(v) for k, v in m.items()}
                    self.check()
                except FloatingPointError as e:
                    raise self.diverged(e) from None
                self.record(m)
                bar.update(1, **{k: v for k, v in m.items() if k.endswith("loss")})
        return self.finish()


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
              checkpoint_every=checkpoint_every, resume=resume)
    return run.train(progress, name)
