"""Offline populations: the seeds of a Table 1 row (or rows that differ only in their distortion) trained on one
dataset as one network stack (``training.population``), each still exactly its run alone.

Each seed is a ``loop.Run`` of its own, made as for a run alone (its generator, its agent state, its evaluations,
its checkpoint folder, resumed from it if asked), so every step of it is what ``loop.Run.train`` would do:
``sample()`` with its generator, the update, ``check()``, ``record()`` (log, evaluation), its checkpoints when
due. Only the update is shared: ``population.update`` of all the seeds at one step (``population.Lockstep``).
Therefore a seed's parameters, targets, Adam moments, log, evaluations, selected checkpoint and checkpoint files
are bit for bit those of its run alone (``tests/components/test_population_offline.py``), and either kind of run
resumes the other's checkpoints. The loop is the skeleton every loop shares (``training.skeleton.drive``):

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

from . import population, skeleton


def train(runs: list, progress: bool = True, name: str | None = None) -> list:
    """Train ``runs`` (``loop.Run`` s of one agent whose configs differ only in seed and distortion, on one dataset)
    to their end as populations; returns for each its history, exactly that of ``runs[p].train()``, or the
    ``DivergenceError`` that stopped it (the others trained on). Ctrl-C: ``TrainingInterrupted``, every seed saved."""
    label = f"{name or runs[0].agent.name} ×{len(runs)}"
    return skeleton.drive(runs, progress=progress, name=label, together=population.Lockstep)
