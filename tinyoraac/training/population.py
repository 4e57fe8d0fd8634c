"""Populations: P agents of one kind trained as one network stack, each still its own run, bit for bit.

At small sizes an update is mostly autograd's bookkeeping: about 50-100 traced operations whose cost hardly
depends on the size of their arrays. A *population* stacks the parameters of P agents on a new first axis
(W (P, n_in, n_out), b (P, n_out)) and runs one update for all of them: the same traced operations on P-times
larger arrays (``benchmarks/bench_car.py`` and ``benchmarks/bench_population.py`` print the ratio). What it saves
is that fixed cost per update (about 7 ms), not the arithmetic: at the car's sizes (B = 64) 1.5-2× per agent, at
Table 1's CPU default (B = 256, VAE 256-256) about 1.1× (docs/speed.md), since there the arithmetic dominates (at
B = 128 with the paper's 16-wide critic merge, 1.5×).

Nothing else is shared. Every agent keeps its own random generator, data stream, replay buffer or dataset batches,
evaluations, checkpoints and history (an ``online.Run`` or a ``loop.Run`` each, advanced by the loops' one
skeleton, ``training.skeleton.drive``, whose updates at one step :class:`Lockstep` makes as one: ``train`` below
for online runs, ``population_offline.train`` for offline ones), and agent p's batch and random draws are the ones
it would use alone. Every stacked operation computes each agent's slice on that agent's numbers only, so agent p
of a population ends with **the same parameters, bit for bit,** as when trained alone
(``tests/components/test_population.py``, ``tests/components/test_population_offline.py``). What makes the
one-agent code of ``oraac.update`` and ``wcpg.update`` serve a stack, all of it here or named here:
* the batch arrays are stacked, (P, B, ...); the agents' code reads B from its config or from the rows of an
  array (``s.shape[-2]``) and builds new axes counted from the end (``[..., None]``, ``axis=-1``, ``out[..., :L]``),
  so a leading P passes through;
* the dense layers are ``lib/fused.py``'s, which multiply agent p's rows by agent p's weights (so ``nn.FUSED``
  must be on); elementwise operations, Adam and Polyak averaging are elementwise anyway;
* ``rng`` is a :class:`Generators`: ``rng.uniform(size=shape)`` is (P, *shape), row p drawn by agent p's generator
  (the VAE's noise too);
* the population's distortion is an :class:`AgentDistortions`: row p of the u's goes through agent p's β, so the
  agents may differ in their distortion (RAAC beside D4PG, a student's β beside the built-ins);
* while the update runs, ``nn.STACKED`` is set, so a loss's ``nn.mean`` is one mean per agent, (P,), and
  ``nn.adam_step`` pulls back ones: the gradient of their sum, which is each agent's own gradient in its slice.

How the agents stay usable: ``stack`` builds the population's ``TrainState`` and then points every agent's
parameters, targets and Adam moments at *views* of its slice of the stacked arrays, so ``act``, evaluation and
checkpoints of an agent work as before while the population trains; ``detach`` gives each agent its own arrays
again. An agent says whether its update serves a stack: its config's ``trains_alone()`` is None, or the reason it
trains alone (``agent.AgentConfig``; ``unsupported`` asks it, and this module names no agent). The agents of
``oraac`` (O-RAAC, O-D4PG, RAAC, VAE; with BCQ's best of n, ``n_action_samples`` > 1, they train alone) and of
``baselines.wcpg`` (WCPG, O-WCPG) serve one, with configs equal up to the seed and the distortion. BEAR trains
alone: its Q-ensemble is a leading axis of its own (reductions over axis 0) and its update turns batch statistics
into Python floats (the MMD, the Lagrange multiplier).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .. import distortions, nn
from ..lib.chunked_adam import ChunkedAdam
from ..nn import Adam, tree_copy, tree_leaves, tree_map
from ..utils import TinyOraacError
from . import online, skeleton

MAY_DIFFER = ("seed", "distortion")   # what the agents of a population may differ in


class Generators:
    """P generators drawing as one: ``uniform(size=shape)`` and ``standard_normal(shape)`` are (P, *shape), row p
    drawn by generator p, the numbers agent p draws alone. What ``rng`` is inside a population's update."""

    def __init__(self, generators):
        self.generators = list(generators)

    def uniform(self, size):
        return np.stack([g.uniform(size=size) for g in self.generators])

    def standard_normal(self, size):
        return np.stack([g.standard_normal(size) for g in self.generators])


class AgentAdam:
    """Agent p's view of a population's Adam: its moments are views of slice p, its step count and learning
    rate are the population's. ``state`` / ``load_state`` work as ``nn.Adam``'s (checkpoints); ``step`` is the
    population's job."""

    def __init__(self, pop: Adam, p: int):
        self.pop, self.p = pop, p
        self.m, self.v = (tree_map(lambda x: x[p], tree) for tree in (pop.m, pop.v))   # views

    lr = property(lambda self: self.pop.lr, lambda self, value: setattr(self.pop, "lr", value))
    t = property(lambda self: self.pop.t, lambda self, value: setattr(self.pop, "t", value))

    state, load_state = Adam.state, Adam.load_state     # the checkpoint format of nn.Adam, on these views

    def step(self, params, grads):
        raise TinyOraacError("this agent is trained by its population: call population.update, not its Adam")


class AgentDistortions(distortions.Distortion):
    """The distortions of a population's agents as one: β(u) of u (P, ...) is row p through agent p's β, each on
    a fresh copy of its row (the array agent p would pass alone). What a population's config holds (``stack``)."""

    def __init__(self, members):
        self.members = list(members)
        self.beta, self.from_string = self, False
        self.spec = " | ".join(m.spec for m in self.members)

    def __call__(self, u) -> np.ndarray:
        return np.stack([beta(np.array(u[p])) for p, beta in enumerate(self.members)])

    def __reduce__(self):
        return (AgentDistortions, (self.members,))


def _same_but(configs, what: str, may_differ=MAY_DIFFER) -> None:
    """Raise :class:`TinyOraacError`, naming the fields, unless ``configs`` (with ``to_dict``) are of one type and
    differ only in the fields ``may_differ``."""
    plain = [{k: v for k, v in c.to_dict().items() if k not in may_differ} for c in configs]
    diff = sorted({k for x in plain[1:] for k in x.keys() | plain[0].keys() if x.get(k) != plain[0].get(k)})
    if diff or any(type(c) is not type(configs[0]) for c in configs):
        raise TinyOraacError(f"the {what} of a population may differ only in {', '.join(may_differ)}; "
                             f"these differ: {diff or 'the type of config'}")


def unsupported(config) -> str | None:
    """Why an agent of ``config`` cannot train in a population, or None if it can (module docstring)."""
    if not nn.FUSED:
        return "populations need nn.FUSED (the fused dense layer multiplies each agent's own rows)"
    return config.trains_alone()


def stack(states: list):
    """The population TrainState of ``states`` (P agents, P ≥ 1); afterwards each agent's arrays are views of
    its slice. Raises :class:`TinyOraacError` unless the agents differ at most in their seed, distortion and
    numbers, or if their agent cannot train in a population (``unsupported``)."""
    if not states:
        raise TinyOraacError("a population needs at least one agent")
    first = states[0]
    reason = unsupported(first.config)
    if reason:
        raise TinyOraacError(reason)
    _same_but([st.config for st in states], "agents")
    for st in states[1:]:
        if st.step != first.step or any(st.opts[k].t != first.opts[k].t for k in first.opts):
            raise TinyOraacError("the agents of a population must be at the same update step")
        for k in ("low", "high", "s_mean", "s_std"):
            if not np.array_equal(getattr(st, k), getattr(first, k)):
                raise TinyOraacError(f"the agents of a population need the same {k}")
    config = first.config
    if hasattr(config, "distortion"):                 # each agent's own β on its rows
        config = dataclasses.replace(config, distortion=AgentDistortions([st.config.distortion for st in states]))
    pop = dataclasses.replace(
        first, config=config, params=tree_map(lambda *x: np.stack(x), *[st.params for st in states]),  # (P, ...)
        targets=tree_map(lambda *x: np.stack(x), *[st.targets for st in states]), opts={}, extras={})
    for k, opt in first.opts.items():
        pop.opts[k] = ChunkedAdam(pop.params[k], 1.0, opt.b1, opt.b2, opt.eps)
        pop.opts[k].lr, pop.opts[k].t = opt.lr, opt.t      # lr may be 0 (a frozen actor)
        for name in ("m", "v"):
            for (_, x), *agents in zip(tree_leaves(getattr(pop.opts[k], name)),
                                       *[tree_leaves(getattr(st.opts[k], name)) for st in states]):
                x[...] = np.stack([y for _, y in agents])
    for p, st in enumerate(states):   # from now on each agent's arrays are views of its slice
        st.params = tree_map(lambda x: x[p], pop.params)
        st.targets = tree_map(lambda x: x[p], pop.targets)
        st.opts = {k: AgentAdam(pop.opts[k], p) for k in pop.opts}
    return pop


def detach(states: list) -> None:
    """Give each agent of a population its own arrays again (copies of its slices, its own ``ChunkedAdam`` per
    network with its moments and step count), as after a run alone; the population's state is no longer theirs."""
    for st in states:
        st.params, st.targets = tree_copy(st.params), tree_copy(st.targets)
        for k, opt in st.opts.items():
            if isinstance(opt, AgentAdam):
                own = ChunkedAdam(st.params[k], 1.0, opt.pop.b1, opt.pop.b2, opt.pop.eps)
                own.load_state(opt.state())
                own.lr = opt.lr
                st.opts[k] = own


def update(agent, pop, states: list, batches: list[dict], rngs: list) -> list[dict]:
    """One ``agent.update`` for all agents: agent p's batch ``batches[p]`` and generator ``rngs[p]``; returns
    each agent's metrics (floats), and sets each agent's step to the population's."""
    if any(st.step != pop.step for st in states):
        raise TinyOraacError("an agent of the population was updated on its own; they must move together")
    batch = {k: np.stack([b[k] for b in batches]) for k in batches[0]}                 # (P, B, ...) each
    nn.STACKED = True
    try:
        _, metrics = agent.update(pop, batch, Generators(rngs))
    finally:
        nn.STACKED = False
    for st in states:
        st.step = pop.step
    return [{k: float(v[p]) for k, v in metrics.items()} for p in range(len(states))]


class Snapshot:
    """Copies of a population's arrays (parameters, targets, Adam moments), its step counts and its agents'
    generators, taken before an update so that the update can be undone (``restore``): about 1% of an update."""

    def __init__(self, pop):
        trees = {"params": pop.params, "targets": pop.targets, "m": {k: o.m for k, o in pop.opts.items()},
                 "v": {k: o.v for k, o in pop.opts.items()}}
        self.leaves = [x for _, x in tree_leaves(trees)]
        self.copies = [np.empty_like(x) for x in self.leaves]

    def take(self, pop, rngs: list) -> None:
        for copy, x in zip(self.copies, self.leaves):
            np.copyto(copy, x)
        self.step, self.t = pop.step, {k: o.t for k, o in pop.opts.items()}
        self.rngs = [g.bit_generator.state for g in rngs]

    def restore(self, pop, states: list, rngs: list) -> None:
        for copy, x in zip(self.copies, self.leaves):
            np.copyto(x, copy)
        pop.step = self.step
        for st in states:
            st.step = self.step
        for k, o in pop.opts.items():
            o.t = self.t[k]
        for g, saved in zip(rngs, self.rngs):
            g.bit_generator.state = saved


class Lockstep:
    """Runs at one step (``skeleton.Run`` s of one agent) updating as one population: the updater that
    ``skeleton.drive`` takes as ``together``. Before each update the population's arrays and generators are copied
    (``Snapshot``); when the shared update meets a NaN or inf it is undone and redone run by run, alone
    (``skeleton.update_alone``): a run whose update fails stops there, exactly as alone, and the others, one
    update further, go on as a new population. ``close`` gives every run its own arrays again (``detach``)."""

    def __init__(self, runs: list):
        self.runs = list(runs)
        self._stack()

    def _stack(self) -> None:
        self.states, self.rngs = [run.state for run in self.runs], [run.rng for run in self.runs]
        self.pop = stack(self.states)
        self.snapshot = Snapshot(self.pop)

    def update(self, failed: dict) -> list:
        """One update of every run, each on its own batch; returns the runs still training."""
        batches = [run.sample() for run in self.runs]
        self.snapshot.take(self.pop, self.rngs)
        try:
            metrics = update(self.runs[0].agent, self.pop, self.states, batches, self.rngs)
            for run in self.runs:
                run.check()
        except FloatingPointError:
            self.snapshot.restore(self.pop, self.states, self.rngs)
            detach(self.states)
            for run, batch in zip(self.runs, batches):
                skeleton.update_alone(run, batch, failed)
            self.runs = [run for run in self.runs if id(run) not in failed]
            if self.runs:
                self._stack()                        # the others go on together
            return self.runs
        for run, m in zip(self.runs, metrics):
            run.record(m)
        return self.runs

    def close(self) -> None:
        detach(self.states)


def train(agent, configs: list, make_env, s_mean=None, s_std=None, evaluate=None, progress: bool = True,
          descs: list | None = None, checkpoint_dirs: list | None = None, checkpoint_every: int = 0,
          resume: bool = False, prefix=None) -> list:
    """``online.train`` of ``agent`` for each of ``configs`` (``online.OnlineConfig`` s equal but for their agent's
    Config, whose seed and distortion may differ: one agent on several seeds or distortions, e.g. RAAC beside
    D4PG), in lockstep with one update for all; returns for each its history, exactly the one
    ``online.train(agent, configs[p], ...)`` returns alone, or the ``DivergenceError`` that stopped it (the others
    train on: :class:`Lockstep`).

    Per-run arguments are lists (``configs``, ``descs``, ``checkpoint_dirs``: one per run); the others are shared.
    The progress line is the first run's. Ctrl-C stops every run at the same step with a checkpoint, so
    ``resume=True`` continues them together (runs saved at different steps catch up first)."""
    P = len(configs)
    if P == 0:
        raise TinyOraacError("give at least one config")
    _same_but(configs, "runs", ("agent",))           # their agents' configs: by ``stack``
    descs, dirs = descs or [None] * P, checkpoint_dirs or [None] * P
    runs = [online.Run(agent, c, make_env, s_mean, s_std, evaluate=evaluate, name=descs[p], checkpoint_dir=dirs[p],
                       checkpoint_every=checkpoint_every, resume=resume, prefix=prefix)
            for p, c in enumerate(configs)]
    return skeleton.drive(runs, progress=progress, together=Lockstep)
