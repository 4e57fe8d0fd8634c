"""What every training loop shares, written once: Ctrl-C between steps, divergence, progress and checkpoints.

A loop is a kind of :class:`Run`: ``loop.Run`` is Algorithm 1's loop over a fixed dataset (one update per step),
``online.Run`` the off-policy loop of Section 4.1 (one environment step, then the updates due). :func:`drive`
advances runs to their end, one step at a time:

    1. between two steps: a checkpoint when one is due (every ``checkpoint_every`` steps); on Ctrl-C every
       run saves its checkpoint there and ``TrainingInterrupted`` stops them (``resume`` continues exactly);
    2. ``run.begin()``: what comes before the updates (online: act in the environment, store the transition);
       it returns how many updates are due;
    3. each update: ``run.sample()`` (a batch, drawn with the run's generator), ``agent.update``, ``run.check()``
       (now and then: every parameter finite) and ``run.record(metrics)`` (log, offline evaluation); a
       FloatingPointError ends the run with its ``DivergenceError``, naming its last good checkpoint;
    4. ``run.end()``: what comes after them (online: evaluation, the episode's end); the progress line moves.

With ``together`` (``training.population``) the runs at one step update as one stack of networks; the runs
furthest behind (resumed from checkpoints of different steps) go first, on their own, until they reach the others.
Without it each run updates alone, as ``Run.train`` does for one run. Either way a run's numbers are its own.

A checkpoint is what the run itself gives (``state_tree() -> (tree of arrays, JSON-able meta)``) and takes back
(``restore(tree, meta)``); ``checkpoint.py`` only writes and reads the file.
"""
from __future__ import annotations

from ..nn import check_finite
from ..utils import DivergenceError, Progress, TinyOraacError, TrainingInterrupted, interrupt_between_steps
from . import checkpoint


class Run:
    """One training run as :func:`drive` sees it. A loop's run sets, in its ``__init__``: ``agent`` (an
    ``agent.Agent``), ``state`` (its TrainState), ``config`` (the loop's settings, with ``log_every``), ``rng`` (the
    run's one generator), ``history``, ``dir`` and ``every`` (checkpoint folder and interval, in steps), ``name``
    (of its progress line), ``total`` (the step at which it is done) and ``start`` (the step it was made or resumed
    at); and it defines ``position`` (its step), ``begin``, ``sample``, ``record``, ``end``, ``state_tree`` and
    ``restore``."""

    @property
    def done(self) -> bool:
        return self.position >= self.total

    def begin(self) -> int:
        """Before this step's updates; returns how many updates are due (the offline loop: one)."""
        return 1

    def end(self) -> None:
        """After this step's updates."""

    def postfix(self) -> dict:
        """The values the progress line shows after this step."""
        return {}

    def check(self) -> None:
        """After an update: every ``log_every`` updates, FloatingPointError if a parameter is NaN or inf."""
        if self.state.step % self.config.log_every == 0:
            check_finite(self.state.params, f"parameters after step {self.state.step}")

    def due(self) -> bool:
        """Is a checkpoint due before this step? Every ``every`` steps, not where the run started."""
        return bool(self.every) and self.position > self.start and self.position % self.every == 0

    def save(self) -> None:
        """Write the run's checkpoint (``state_tree``) to its folder, if it has one."""
        if self.dir is not None:
            checkpoint.save_raw(self.dir, *self.state_tree())

    def resume(self) -> None:
        """Continue from the checkpoint in the run's folder, if there is one (``restore``, in place)."""
        if checkpoint.exists(self.dir):
            self.restore(*checkpoint.load_raw(self.dir))

    def diverged(self, error) -> DivergenceError:
        """The error of an update that failed with ``error``, naming the last good checkpoint."""
        where = self.dir if checkpoint.exists(self.dir) else "none saved"
        return DivergenceError(f"training diverged: {error}. Last good checkpoint: {where}; lower the "
                               f"learning rates or the reward scale")

    def finish(self) -> dict:
        """At the end: every parameter finite (else its ``DivergenceError``), the last checkpoint; the history."""
        try:
            check_finite(self.state.params, f"parameters after step {self.state.step}")
        except FloatingPointError as e:
            raise self.diverged(e) from None
        if self.position > self.start or not checkpoint.exists(self.dir):
            self.save()
        return self.history

    def train(self, progress: bool = True, name: str | None = None) -> dict:
        """Drive this run alone to its end; its history. Raises the ``DivergenceError`` that stopped it."""
        result, = drive([self], progress=progress, name=name)
        if isinstance(result, DivergenceError):
            raise result
        return result


def update_alone(run: Run, batch: dict, failed: dict) -> None:
    """One ``agent.update`` of ``run`` on ``batch``, checked and recorded; if it meets a NaN or inf the run stops
    with its ``DivergenceError`` in ``failed`` (by ``id``)."""
    try:
        _, metrics = run.agent.update(run.state, batch, run.rng)
        metrics = {k: float(v) for k, v in metrics.items()}
        run.check()
    except FloatingPointError as e:
        failed[id(run)] = run.diverged(e)
        return
    run.record(metrics)


class Alone:
    """Runs at one step that update one after the other, each on its own (what a run alone does)."""

    def __init__(self, runs: list):
        self.runs = runs

    def update(self, failed: dict) -> list:
        """One update of each run; returns the runs still training."""
        for run in self.runs:
            update_alone(run, run.sample(), failed)
        self.runs = [run for run in self.runs if id(run) not in failed]
        return self.runs

    def close(self) -> None:
        pass


def drive(runs: list, *, progress: bool = True, name: str | None = None, together=None) -> list:
    """Train ``runs`` to their end; returns for each its history (``finish``), or the ``DivergenceError`` that
    stopped it (the others train on). ``together(runs)`` makes the updater of runs at one step (default
    :class:`Alone`; ``population.Lockstep``: one stack of networks); ``name``: of the progress line (default the
    first run's). Ctrl-C: ``TrainingInterrupted``, every run that was training saved at that step."""
    failed: dict = {}                                   # id(run) -> the DivergenceError that stopped it
    with Progress(max(run.total for run in runs), name or runs[0].name, enabled=progress) as bar, \
            interrupt_between_steps() as ctrl_c:
        bar.update(min(run.position for run in runs))
        while True:
            active = [run for run in runs if not run.done and id(run) not in failed]
            if not active:
                break
            at = min(run.position for run in active)
            group = [run for run in active if run.position == at]     # the runs furthest behind
            until = min([run.position for run in active if run.position > at] + [run.total for run in group])
            _advance(group, until, (together or Alone)(group), ctrl_c, bar, failed)
    results = []
    for run in runs:
        if id(run) not in failed:
            try:
                results.append(run.finish())
            except DivergenceError as e:                 # non-finite parameters at the end
                results.append(e)
        else:
            results.append(failed[id(run)])
    return results


def _advance(group: list, until: int, updater, ctrl_c, bar, failed: dict) -> None:
    """Steps of ``group`` (runs at one step, updated by ``updater``) up to step ``until``."""
    try:
        while group and group[0].position < until:
            saved = [run for run in group if run.due()]
            for run in saved:
                run.save()
            if ctrl_c.requested:    # Ctrl-C arrived during the last step (or this checkpoint): save, then stop
                for run in group:
                    if run not in saved:
                        run.save()
                raise TrainingInterrupted(group[0].position, group[0].dir)
            due = {run.begin() for run in group}
            if len(due) > 1:
                raise TinyOraacError("the runs of a population fell out of step (their update schedules differ)")
            for _ in range(due.pop()):
                group = updater.update(failed)
                if not group:
                    break
            for run in group:
                run.end()
            bar.update(1, **(group[0].postfix() if group else {}))
    finally:
        updater.close()
