"""Offline populations (population_offline.py): the seeds of a Table 1 row trained as one network stack end bit for
bit as their runs alone (parameters, targets, Adam moments, logs, evaluations, the selected checkpoint, checkpoint
files, results.json), whatever their distortions, across Ctrl-C, resumption from any mix of checkpoints, and the
divergence of one of them; the sweep trains a (dataset, row)'s seeds as one population by default."""
import dataclasses
import json
import os
import signal

import numpy as np
import pytest

from tinyoraac import distortions, nn, oraac
from tinyoraac.baselines import wcpg
from tinyoraac.experiments import offline, table
from tinyoraac.lib.chunked_adam import ChunkedAdam
from tinyoraac.training import checkpoint, loop, population, population_offline
from tinyoraac.utils import DivergenceError, TrainingInterrupted

from conftest import hopper_dataset, sweep_of  # tests/conftest.py

F = np.float32
S, A, T = 3, 2, 300
TINY = dict(critic_width=8, actor_hidden=(8,), vae_hidden=(8,), batch_size=16, steps=24, eval_every=6,
            log_every=4)
PROBE = np.random.default_rng(9).normal(size=(16, S)).astype(F)


@pytest.fixture(scope="module")
def tiny():
    rng = np.random.default_rng(0)
    return {"observations": rng.normal(size=(T, S)).astype(F), "actions": rng.uniform(-1, 1, (T, A)).astype(F),
            "rewards": rng.normal(size=T).astype(F), "next_observations": rng.normal(size=(T, S)).astype(F),
            "terminals": rng.random(T) < 0.05}


def score(act):
    """A deterministic evaluation of a policy, so that the selection of the best checkpoint is exercised."""
    a = act(PROBE)
    return {"cvar_0.1": float(-np.abs(a - 0.3).sum()), "mean": float(a.mean())}


def _runs(agent, cfgs, ds, dirs=None, **kw):
    dirs = dirs or [None] * len(cfgs)
    return [loop.Run(agent, c, ds, evaluate=score, checkpoint_dir=d, checkpoint_every=4 if d else 0, **kw)
            for c, d in zip(cfgs, dirs)]


def _alone(agent, cfg, ds, folder=None, **kw):
    return _runs(agent, [cfg], ds, [folder], **kw)[0].train(progress=False)


def _assert_same_run(alone, together, what):
    leaves_a = nn.tree_leaves(checkpoint.agent_tree(alone["state"]))
    leaves_b = nn.tree_leaves(checkpoint.agent_tree(together["state"]))
    assert [p for p, _ in leaves_a] == [p for p, _ in leaves_b], what
    for (path, x), (_, y) in zip(leaves_a, leaves_b):     # parameters, targets, Adam moments and counts, normaliser
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: {path}")
    assert together["state"].step == alone["state"].step
    assert together["log"] == alone["log"] and together["evals"] == alone["evals"], what
    assert together["best"]["step"] == alone["best"]["step"], what
    for (_, x), (_, y) in zip(nn.tree_leaves(alone["best"]["params"]), nn.tree_leaves(together["best"]["params"])):
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: selected")


def student_beta(u):
    """A distortion of the student's own beside the built-ins."""
    return u * u


CASES = {  # name -> (agent, the configs of a population)
    "o-raac": (oraac.AGENT, [oraac.Config(seed=s, **TINY) for s in (3, 4, 5)]),
    "o-d4pg": (oraac.AGENT, [oraac.Config.preset("cpu", "o-d4pg", seed=s, **TINY) for s in (3, 4)]),
    "raac": (oraac.AGENT, [oraac.Config.preset("cpu", "raac", seed=s, **TINY) for s in (3, 4)]),
    "vae": (oraac.AGENT, [oraac.Config.preset("cpu", "vae", seed=s, **TINY) for s in (3, 4)]),
    "o-wcpg": (wcpg.AGENT, [wcpg.Config.preset("cpu", "o-wcpg", seed=s, **TINY) for s in (3, 4)]),
    "critic-first": (oraac.AGENT, [oraac.Config(seed=s, distortion=d, critic_first=10, eval_start=12, **TINY)
                                   for s, d in ((3, "cvar:0.1"), (4, "neutral"))]),
    "distortions": (oraac.AGENT, [oraac.Config(seed=3, distortion=d, **TINY)                 # part 3 of issue 20
                                  for d in ("cvar:0.1", "neutral", "wang:-0.75", student_beta)]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_seed_of_an_offline_population_ends_with_exactly_its_own_run(case, tiny, tmp_path):
    agent, cfgs = CASES[case]
    dirs = [tmp_path / f"pop{p}" for p in range(len(cfgs))]
    together = population_offline.train(_runs(agent, cfgs, tiny, dirs), progress=False)
    for p, (cfg, h) in enumerate(zip(cfgs, together)):
        alone = _alone(agent, cfg, tiny, tmp_path / f"alone{p}")
        _assert_same_run(alone, h, f"{case} {p}")
        (tree_a, meta_a), (tree_b, meta_b) = (checkpoint.load_raw(d) for d in (tmp_path / f"alone{p}", dirs[p]))
        assert meta_a == meta_b and tree_a.keys() == tree_b.keys()                      # the checkpoint files
        assert all(np.array_equal(x, y) for (_, x), (_, y) in zip(nn.tree_leaves(tree_a), nn.tree_leaves(tree_b)))
    a, b = (nn.tree_leaves(h["state"].params["vae" if case == "vae" else "actor"])[-1][1] for h in together[:2])
    assert not np.array_equal(a, b)                          # the agents did learn different networks
    assert type(together[0]["state"].opts["critic" if case != "vae" else "vae"]) is ChunkedAdam   # detached


def test_ctrl_c_and_resuming_from_any_mix_of_checkpoints_give_the_uninterrupted_runs(tiny, tmp_path):
    cfgs = CASES["o-raac"][1]
    full = [_alone(oraac.AGENT, c, tiny) for c in cfgs]
    dirs = [tmp_path / f"seed{c.seed}" for c in cfgs]
    evals = []

    def ctrl_c_at_the_third_evaluation(act):
        evals.append(1)
        if len(evals) == 3 * len(cfgs) - 1:     # during the second agent's evaluation at step 18
            os.kill(os.getpid(), signal.SIGINT)
        return score(act)
    runs = [loop.Run(oraac.AGENT, c, tiny, evaluate=ctrl_c_at_the_third_evaluation, checkpoint_dir=d,
                     checkpoint_every=4) for c, d in zip(cfgs, dirs)]
    with pytest.raises(TrainingInterrupted, match="interrupted at step 18"):
        population_offline.train(runs, progress=False)
    assert [checkpoint.load_raw(d)[1]["step"] for d in dirs] == [18, 18, 18]   # every seed saved at that step
    # seed 3 goes on alone to the end, seed 4 alone to step 20 (a crash); then seeds 3-5 resume as a population:
    # seed 5 from 18 until it meets seed 4 at 20, both on to 24, seed 3 only finishes
    _alone(oraac.AGENT, cfgs[0], tiny, dirs[0], resume=True)
    with pytest.raises(RuntimeError):      # killed at its evaluation at step 24, before that step's checkpoint
        loop.Run(oraac.AGENT, cfgs[1], tiny, evaluate=crash, checkpoint_dir=dirs[1], checkpoint_every=4,
                 resume=True).train(progress=False)
    assert [checkpoint.load_raw(d)[1]["step"] for d in dirs] == [24, 20, 18]
    resumed = population_offline.train(_runs(oraac.AGENT, cfgs, tiny, dirs, resume=True), progress=False)
    for c, a, b in zip(cfgs, full, resumed):
        _assert_same_run(a, b, f"seed {c.seed}")


def crash(act):
    raise RuntimeError("killed")


def _rarely_nan(u):
    """A student's distortion that passes the contract check but returns NaN on rare u: its agent diverges."""
    return np.where((u > 0) & (u < 3e-4), np.nan, u).astype(F)


def test_a_diverged_seed_stops_as_alone_and_the_others_go_on(tiny, tmp_path):
    cfgs = [oraac.Config(seed=3, **TINY), oraac.Config(seed=7, distortion=_rarely_nan, **TINY),
            oraac.Config(seed=5, **TINY)]
    alone = []
    for p, c in enumerate(cfgs):
        try:
            alone.append(_alone(oraac.AGENT, c, tiny, tmp_path / f"alone{p}"))
        except DivergenceError as e:
            alone.append(e)
    assert isinstance(alone[1], DivergenceError) and "actor loss is nan" in str(alone[1])
    diverged_at = checkpoint.load_raw(tmp_path / "alone1")[1]["step"]
    assert diverged_at == 12 and "at step 16" in str(alone[1])   # it had trained and saved before it diverged
    dirs = [tmp_path / f"pop{p}" for p in range(3)]
    together = population_offline.train(_runs(oraac.AGENT, cfgs, tiny, dirs), progress=False)
    assert str(together[1]) == str(alone[1]).replace("alone1", "pop1")
    assert checkpoint.load_raw(dirs[1])[1] == checkpoint.load_raw(tmp_path / "alone1")[1]   # its last good one
    for p in (0, 2):
        _assert_same_run(alone[p], together[p], f"seed {cfgs[p].seed}")


# ------------------------------------------------------------------------------------------ runs and the sweep
SMALL = dict(steps=12, eval_every=6, eval_episodes=2, final_episodes=2, data_size=400,
             agent=dict(batch_size=16, vae_hidden=[8], actor_hidden=[8], critic_width=8))
DROP = ("runtime_s", "population")


def test_the_sweep_trains_a_rows_seeds_as_one_population_with_the_files_of_solo_runs(tmp_path, monkeypatch):
    ds = hopper_dataset()
    monkeypatch.setattr(offline.data, "load", lambda *a, **k: ds)
    jobs = lambda out, seeds=3: table.make_jobs(["hopper-medium"], ["O-RAAC_0.1", "Behavior"], seeds, out, **sweep_of(**SMALL))
    units = table.populations([(c, f, 1000) for _, c, f in jobs(tmp_path / "x")], workers=1)
    assert sorted(map(len, units)) == [1, 1, 1, 3]             # O-RAAC_0.1's seeds together, Behavior alone
    assert sorted(map(len, table.populations([(c, f, 1000) for _, c, f in jobs(tmp_path / "x")][:3], workers=2))) \
        == [1, 2]
    o_raac = [j for j in jobs(tmp_path / "solo") if j[0] == "O-RAAC_0.1"]
    table.sweep(o_raac, workers=1, log=lambda *_: None, population=False)          # every seed alone
    mixed = [j for j in jobs(tmp_path / "mixed") if j[0] == "O-RAAC_0.1"]
    offline.run(mixed[0][1], mixed[0][2])                                         # an old solo result for seed 0
    logs = []
    table.sweep(mixed, workers=1, log=logs.append)                               # seeds 1-2 as a population
    assert "1 already done, 2 to run" in logs[0] and "as 1 jobs" in logs[0]
    for (_, _, a), (_, _, b) in zip(o_raac, mixed):
        ra, rb = (json.loads((f / "results.json").read_text()) for f in (a, b))
        assert {k: v for k, v in ra.items() if k not in DROP} == {k: v for k, v in rb.items() if k not in DROP}
        for name in ("selected.npz", "final.npz"):
            x, y = dict(nn.tree_leaves(nn.load(a / name))), dict(nn.tree_leaves(nn.load(b / name)))
            assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
    assert "population" not in json.loads((mixed[0][2] / "results.json").read_text())
    assert json.loads((mixed[1][2] / "results.json").read_text())["population"] == 2
    assert table.collect(mixed) == table.collect(o_raac)
    calls = []
    monkeypatch.setattr(offline, "run_population", lambda *a, **k: calls.append(1))
    table.sweep(mixed, workers=1, log=lambda *_: None)                            # all done: nothing runs
    assert not calls


def test_run_population_writes_the_others_and_then_names_the_diverged_seed(tmp_path):
    ds = hopper_dataset()
    run = lambda seed, **settings: dataclasses.replace(sweep_of(**SMALL)["template"], seed=seed, settings={
        **sweep_of(**SMALL)["settings"], **settings})
    ok, bad = run(0), run(1, distortion=_always_nan)
    with pytest.raises(DivergenceError, match=r"1 of 2 runs diverged.*O-RAAC\[_always_nan\] seed 1"):
        offline.run_population([ok, bad], [tmp_path / "a", tmp_path / "b"], dataset=ds)
    assert (tmp_path / "a" / "results.json").exists() and not (tmp_path / "b" / "results.json").exists()


def _always_nan(u):
    """Passes the contract check (it is u on arrays of the check's shapes) but is NaN on a batch of 16 rows."""
    return np.full_like(u, np.nan) if u.shape[:1] == (16,) else np.asarray(u, F)


def test_the_population_distortion_is_each_agents_own():
    members = [distortions.get(s) for s in ("cvar:0.1", "neutral", "power:-2")]
    stacked = population.AgentDistortions(members)
    u = np.random.default_rng(0).uniform(size=(3, 5, 4)).astype(F)
    out = stacked(u)
    for p, beta in enumerate(members):
        np.testing.assert_array_equal(out[p], beta(u[p]))
