"""The offline training loop: Algorithm 1's loop over a fixed dataset, for any agent of ``tinyoraac.agent``.

Every agent's ``train`` is ``loop.train(AGENT, config, dataset, ...)``: batches drawn uniformly from the dataset,
one ``agent.update`` each, evaluations every ``eval_every`` steps with the checkpoint of the best CVaR_0.1 kept
(Appendix "MuJoCo"), checkpoints that resume bit for bit, Ctrl-C between steps, divergence errors. The config is
an ``agent.AgentConfig`` (``seed``, ``steps``, ``batch_size``, ``eval_every``, ``log_every``, ``normalize_states``).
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
    T = len(dataset["rewards"])
    if config.batch_size > T:
        raise TinyOraacError(f"batch_size {config.batch_size} is larger than the dataset ({T} transitions); "
                             f"lower batch_size or use a larger dataset")
    rng = np.random.default_rng(config.seed)
    obs = np.asarray(dataset["observations"], F32)
    S, A = obs.shape[1], np.asarray(dataset["actions"]).shape[1]
    mean_s, std_s = (obs.mean(0), obs.std(0) + F32(1e-3)) if config.normalize_states else (None, None)
    state = agent.init(config, S, A, low, high, rng, mean_s, std_s)
    history = {"config": config.to_dict(), "log": [], "evals": [], "state": state, "best": None}
    if resume and checkpoint.exists(checkpoint_dir):
        history.update(checkpoint.load(checkpoint_dir, state, rng))
    get_batch = batches_from(dataset, state)

    def run_eval():
        metrics = evaluate(lambda s: agent.act(state, s))
        history["evals"].append({"step": state.step, **metrics})
        best = history["best"]
        if best is None or metrics["cvar_0.1"] > best["metrics"]["cvar_0.1"]:
            history["best"] = {"step": state.step, "metrics": metrics, "params": tree_copy(state.params)}

    def save():
        if checkpoint_dir is not None:
            checkpoint.save(checkpoint_dir, state, rng, history)

    with Progress(config.steps, name or agent.name, enabled=progress) as bar, interrupt_between_steps() as ctrl_c:
        bar.update(state.step)
        while state.step < config.steps:
            if ctrl_c.requested:  # Ctrl-C arrived during the last step: save between steps, then stop
                save()
                raise TrainingInterrupted(state.step, checkpoint_dir)
            try:
                _, m = agent.update(state, get_batch(rng.integers(0, T, config.batch_size)), rng)
                m = {k: float(v) for k, v in m.items()}
                if state.step % config.log_every == 0:  # a cheap pass over the parameters now and then
                    check_finite(state.params, f"parameters after step {state.step}")
            except FloatingPointError as e:
                where = checkpoint_dir if checkpoint.exists(checkpoint_dir) else "none saved"
                raise DivergenceError(f"training diverged: {e}. Last good checkpoint: {where}; lower the "
                                      f"learning rates or the reward scale") from None
            if state.step % config.log_every == 0:
                history["log"].append({"step": state.step, **m})
            if evaluate is not None and config.eval_every and state.step % config.eval_every == 0:
                run_eval()
            if checkpoint_every and state.step % checkpoint_every == 0:
                save()
            bar.update(1, **{k: v for k, v in m.items() if k.endswith("loss")})
    try:
        check_finite(state.params, f"parameters after step {state.step}")
    except FloatingPointError as e:
        raise DivergenceError(f"training diverged: {e}") from None
    save()
    return history
