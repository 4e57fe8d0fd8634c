"""Offline populations: the seeds of a Table 1 row (or rows that differ only in their distortion) trained on one
dataset as one network stack (``training.population``), each still exactly its run alone.

Each seed is a ``loop.Run`` of its own, made as for a run alone (its generator, its agent state, its evaluations,
its checkpoint folder, resumed from it if asked), so every step of it is what ``loop.Run.train`` would do:
``sample()`` with its generator, the update, ``check()``, ``record()`` (log, evaluation, checkpoint). Only the
update is shared: ``population.update`` of all the seeds at one step. Therefore a seed's parameters, targets, Adam
moments, log, evaluations, selected checkpoint and checkpoint files are bit for bit those of its run alone
(``tests/test_population_offline.py``), and either kind of run resumes the other's checkpoints.

* **Resume.** Seeds saved at different steps (a sweep interrupted in a solo run, or a new seed beside finished
  ones) train in waves: the seeds furthest behind as a population of their own until they reach the next, then
  together; seeds already done only finish.
* **Ctrl-C** stops the population between two updates; every training seed saves its checkpoint at that step.
* **Divergence.** A run alone stops with a ``DivergenceError`` when an update meets a NaN or inf. In a population
  the other seeds go on: before each update the population's arrays and generators are copied (about 1% of an
  update); when the shared update fails, it is undone and redone seed by seed, alone; the seeds whose update
  fails stop there, exactly as alone (their folder keeps its last good checkpoint), and the others, now one
  update further, go on as a new population. ``train`` returns the ``DivergenceError`` in place of their history.
"""
from __future__ import annotations

from ..utils import DivergenceError, Progress, TrainingInterrupted, interrupt_between_steps
from . import population


def _one_by_one(runs: list, batches: list, outcome: dict) -> None:
    """The update each of ``runs`` (restored, detached) makes alone on its batch; a run whose update fails ends with
    its ``DivergenceError`` in ``outcome``, as it would alone."""
    for run, batch in zip(runs, batches):
        try:
            _, m = run.agent.update(run.state, batch, run.rng)
            m = {k: float(v) for k, v in m.items()}
            run.check()
        except FloatingPointError as e:
            outcome[id(run)] = run.diverged(e)
            continue
        run.record(m)


def _lockstep(runs: list, until: int, ctrl_c, bar, outcome: dict) -> None:
    """Train ``runs`` (all at one step) as one population up to step ``until``, or to the first divergence."""
    states, rngs, agent = [r.state for r in runs], [r.rng for r in runs], runs[0].agent
    pop = population.stack(states)
    snapshot = population.Snapshot(pop)
    try:
        while pop.step < until:
            if ctrl_c.requested:  # Ctrl-C arrived during the last step: every seed saves at this step, then stop
                for run in runs:
                    run.save()
                raise TrainingInterrupted(pop.step, runs[0].dir)
            batches = [run.sample() for run in runs]
            snapshot.take(pop, rngs)
            try:
                metrics = population.update(agent, pop, states, batches, rngs)
                for run in runs:
                    run.check()
            except FloatingPointError:
                snapshot.restore(pop, states, rngs)
                population.detach(states)
                _one_by_one(runs, batches, outcome)
                bar.update(1)
                return
            for run, m in zip(runs, metrics):
                run.record(m)
            bar.update(1, **{k: v for k, v in metrics[0].items() if k.endswith("loss")})
    finally:
        population.detach(states)


def train(runs: list, progress: bool = True, name: str | None = None) -> list:
    """Train ``runs`` (``loop.Run`` s of one agent whose configs differ only in seed and distortion, on one dataset)
    to their end as populations; returns for each its history, exactly that of ``runs[p].train()``, or the
    ``DivergenceError`` that stopped it (the others trained on). Ctrl-C: ``TrainingInterrupted``, every seed saved."""
    outcome: dict = {}
    steps = max(run.config.steps for run in runs)
    label = f"{name or runs[0].agent.name} ×{len(runs)}"
    with Progress(steps, label, enabled=progress) as bar, interrupt_between_steps() as ctrl_c:
        bar.update(min(run.state.step for run in runs))
        while True:
            active = [run for run in runs if not run.done and id(run) not in outcome]
            if not active:
                break
            step = min(run.state.step for run in active)
            behind = [run for run in active if run.state.step == step]
            until = min([run.state.step for run in active if run.state.step > step] + [behind[0].config.steps])
            _lockstep(behind, until, ctrl_c, bar, outcome)
    for run in runs:
        if id(run) not in outcome:
            try:
                outcome[id(run)] = run.finish()
            except DivergenceError as e:
                outcome[id(run)] = e
    return [outcome[id(run)] for run in runs]
