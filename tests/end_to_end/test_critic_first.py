"""The sweep's shared critic-first phase (experiments/critic_first.py): rows that differ only in their distortion
train their first ``critic_first`` updates once, and every run ends with exactly the files of its run alone."""
import json

import numpy as np
import pytest

from tinyoraac import nn
from tinyoraac.experiments import critic_first, offline, table
from tinyoraac.training import checkpoint

from conftest import hopper_dataset, sweep_of  # tests/conftest.py

# 12 updates, the first 6 critic-first, an evaluation every 3 (so two fall inside the phase)
TINY = dict(steps=12, eval_every=3, critic_first=6, eval_start=0, eval_episodes=2, final_episodes=2, data_size=400,
            agent=dict(batch_size=16, vae_hidden=[8], actor_hidden=[8], critic_width=8))
ROWS = ["O-RAAC_0.1", "O-D4PG", "O-RAAC_0.25", "VAE"]
DROP = ("runtime_s", "population")


def _files(folder):
    res = {k: v for k, v in json.loads((folder / "results.json").read_text()).items() if k not in DROP}
    arrays = {name: dict(nn.tree_leaves(nn.load(folder / name))) for name in ("selected.npz", "final.npz")}
    return res, arrays, checkpoint.load_raw(folder)[1]


@pytest.mark.parametrize("population", [False, True])
def test_the_phase_is_trained_once_and_every_run_is_its_run_alone(tmp_path, monkeypatch, population):
    monkeypatch.setattr(offline.data, "load", lambda *a, **k: hopper_dataset())
    jobs = lambda out: table.make_jobs(["hopper-medium"], ROWS, [0, 1], out, **sweep_of(**TINY))
    groups = critic_first.twins([(cfg, folder) for _, cfg, folder in jobs(tmp_path / "shared")])
    assert [[cfg.label for cfg, _ in g] for g in groups] == [["O-RAAC_0.1", "O-D4PG", "O-RAAC_0.25"]] * 2  # no VAE
    real, calls = critic_first.share, []
    monkeypatch.setattr(critic_first, "share", lambda group, **kw: calls.append([c.label for c, _ in group])
                        or real(group, **kw))
    logs = []
    table.sweep(jobs(tmp_path / "shared"), workers=1, log=logs.append, population=population)
    assert calls == [["O-RAAC_0.1", "O-D4PG", "O-RAAC_0.25"]] * 2 and "critic-first phase once for 6 of them" in logs[0]
    table.sweep(jobs(tmp_path / "alone"), workers=1, log=lambda *_: None, population=False, share_critic_first=False)
    assert len(calls) == 2                                   # the plain sweep forks nothing
    for (_, _, a), (_, _, b) in zip(jobs(tmp_path / "shared"), jobs(tmp_path / "alone")):
        (ra, xa, ma), (rb, xb, mb) = _files(a), _files(b)
        assert ra == rb, a                                   # results.json: evaluations, selection, metrics, log
        assert ma == mb, a                                   # the last checkpoint's metadata (config, generator)
        for name in xa:
            assert xa[name].keys() == xb[name].keys()
            assert all(np.array_equal(xa[name][k], xb[name][k]) for k in xa[name]), (a, name)
    evals = json.loads((jobs(tmp_path / "shared")[2][2] / "results.json").read_text())["evals"]
    assert [e["step"] for e in evals] == [3, 6, 9, 12]       # O-D4PG's evaluations inside the phase came with it


def test_only_fresh_runs_of_one_setting_but_the_distortion_are_twins(tmp_path):
    cfgs = lambda **extra: [(cfg, folder) for _, cfg, folder in table.make_jobs(
        ["hopper-medium"], ["O-RAAC_0.1", "O-D4PG"], [0, 1], tmp_path, **sweep_of(**{**TINY, **extra}))]
    assert [len(g) for g in critic_first.twins(cfgs())] == [2, 2]                  # one group per seed
    assert critic_first.twins(cfgs(critic_first=0)) == []                          # no phase: nothing to share
    assert critic_first.twins(cfgs(n_action_samples=3)) == []                      # BCQ's best of n reads β
    started = cfgs()
    checkpoint.save_raw(started[0][1], {"x": np.zeros(1, "f4")}, {"step": 3})      # seed 0's O-RAAC has begun
    assert [[c.seed for c, _ in g] for g in critic_first.twins(started)] == [[1, 1]]
