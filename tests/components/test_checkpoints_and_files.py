"""Faults inside one process, and the files that outlive them (part of the reliability catalogue,
docs/reliability.md).

A NaN or inf stops training naming the network, the step and the last good checkpoint; Ctrl-C during the
behaviour-policy training (ARS) or the car's online loop, then resuming, ends exactly as the uninterrupted run; a
stopping worker pool starts no further call; a writer killed mid-write, or a full disk, leaves the old file whole; a
checkpoint made with other settings is refused on resume naming them, and a truncated or foreign checkpoint is a
clear error. The same faults from the command line: ``tests/end_to_end/test_interruptions.py``.
"""
import errno
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tinyoraac import nn, oraac
from tinyoraac.training import checkpoint, loop
from tinyoraac.utils import DivergenceError, TinyOraacError


WRITER = """
import sys, numpy as np
from tinyoraac import nn
i = 0
while True:
    i += 1
    nn.save(sys.argv[1], {"w": np.full(2_000_000, i, np.float32), "i": np.array(i)})
"""


def test_a_killed_writer_leaves_the_old_file_or_the_new_one(tmp_path):
    target = tmp_path / "params.npz"
    nn.save(target, {"w": np.zeros(2_000_000, np.float32), "i": np.array(0)})
    rng = np.random.default_rng(0)
    for trial in range(6):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], env={**os.environ})
        time.sleep(0.3 + rng.uniform(0, 0.4))          # somewhere inside a write, most likely
        proc.kill()
        proc.wait()
        tree = nn.load(target)                         # never a half-written file that loads wrongly
        assert np.all(tree["w"] == tree["i"])
    assert not [p for p in tmp_path.iterdir() if p.name != "params.npz" and not p.name.startswith(".params")]


def _bandit(T=200, reward=1.0):
    rng = np.random.default_rng(0)
    s = rng.normal(size=(T, 2)).astype("f4")
    return {"observations": s, "actions": rng.uniform(-1, 1, (T, 1)).astype("f4"),
            "rewards": np.full(T, reward, "f4"), "next_observations": s, "terminals": np.zeros(T, bool)}


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                            "ignore:invalid value encountered:RuntimeWarning")  # the divergence this test provokes
def test_divergence_names_the_network_the_step_and_the_checkpoint(tmp_path):
    cfg = oraac.Config(steps=50, batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,), log_every=5)
    with pytest.raises(DivergenceError, match=r"critic (loss|gradient) .* step 1\b.*none saved"):
        loop.train(oraac.AGENT, cfg, _bandit(reward=3e38), progress=False)
    ds = _bandit()
    loop.train(oraac.AGENT, cfg, ds, progress=False, checkpoint_dir=tmp_path, checkpoint_every=10)   # a good run
    ds["rewards"][:] = np.inf                                                              # then it goes bad
    with pytest.raises(DivergenceError, match=f"Last good checkpoint: {tmp_path}"):
        loop.train(oraac.AGENT, oraac.Config(**{**cfg.to_dict(), "steps": 60}), ds, progress=False,
                   checkpoint_dir=tmp_path, checkpoint_every=10, resume=False)


def test_catalogue_full_disk_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "params.npz"
    nn.save(target, {"w": np.ones(3)})


    def full_disk(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(np, "savez", full_disk)
    with pytest.raises(TinyOraacError, match="No space left on device.*previous file.*unchanged"):
        nn.save(target, {"w": np.zeros(3)})
    monkeypatch.undo()
    np.testing.assert_array_equal(nn.load(target)["w"], np.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["params.npz"]                 # no temporary left behind


def test_catalogue_checkpoint_of_other_settings_is_refused_on_resume(tmp_path):
    cfg = oraac.Config(steps=10, batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,))
    loop.train(oraac.AGENT, cfg, _bandit(), progress=False, checkpoint_dir=tmp_path, checkpoint_every=5)
    other = oraac.Config(**{**cfg.to_dict(), "lr_actor": 0.5})
    with pytest.raises(checkpoint.CheckpointMismatch, match="lr_actor"):
        loop.train(oraac.AGENT, other, _bandit(), progress=False, checkpoint_dir=tmp_path, resume=True)


def test_catalogue_checkpoint_metadata_alone_and_a_truncated_checkpoint(tmp_path):
    """``load_meta`` (what the sweep reads to tell a finished run) gives ``load_raw``'s metadata without the arrays;
    a truncated or foreign file is a clear error either way."""
    cfg = oraac.Config(steps=10, batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,))
    loop.train(oraac.AGENT, cfg, _bandit(), progress=False, checkpoint_dir=tmp_path, checkpoint_every=5)
    meta = checkpoint.load_meta(tmp_path)
    assert meta == checkpoint.load_raw(tmp_path)[1] and meta["step"] == 10
    path = tmp_path / checkpoint.FILE
    path.write_bytes(path.read_bytes()[:200])
    for load in (checkpoint.load_meta, checkpoint.load_raw):
        with pytest.raises(TinyOraacError, match="truncated"):
            load(tmp_path)
    np.savez(path, w=np.zeros(2))                                      # an npz without metadata
    for load in (checkpoint.load_meta, checkpoint.load_raw):
        with pytest.raises(TinyOraacError, match="not a tinyoraac checkpoint"):
            load(tmp_path)


def test_a_stopping_pool_starts_no_call_and_one_interrupted_call_stops_it(monkeypatch):
    import threading


    from tinyoraac.lib import process
    from tinyoraac.utils import TrainingInterrupted
    monkeypatch.setattr(process, "_STOP", threading.Event())   # as in a worker of a process.Pool


    def interrupted():
        raise TrainingInterrupted(7)
    assert process.unless_stopped(sum, [1, 2]) == 3 and not process._STOP.is_set()
    with pytest.raises(TrainingInterrupted):
        process.unless_stopped(interrupted)
    assert process._STOP.is_set()
    with pytest.raises(KeyboardInterrupt, match="not started"):
        process.unless_stopped(pytest.fail, "a call started after the pool was stopped")


def test_behaviour_training_resumes_exactly_after_ctrl_c(tmp_path, monkeypatch):
    from dataclasses import replace


    from tinyoraac.data import ars as behavior
    from tinyoraac.utils import TrainingInterrupted
    cfg = replace(behavior.PRESETS["hopper"], iterations=12, eval_every=4, n_directions=4, top=2, workers=1,
                  eval_episodes=2)
    full = behavior.train(cfg, verbose=False)
    real_save = behavior._save


    def save_then_ctrl_c(*args):
        real_save(*args)
        os.kill(os.getpid(), signal.SIGINT)            # as if the user pressed Ctrl-C during iteration 5
    monkeypatch.setattr(behavior, "_save", save_then_ctrl_c)
    with pytest.raises(TrainingInterrupted, match="interrupted at step 5"):
        behavior.train(cfg, verbose=False, checkpoint_dir=tmp_path, checkpoint_every=5)
    monkeypatch.setattr(behavior, "_save", real_save)
    resumed = behavior.train(cfg, verbose=False, checkpoint_dir=tmp_path, checkpoint_every=5, resume=True)
    assert len(resumed["snapshots"]) == len(full["snapshots"]) == 4
    for a, b in zip(full["snapshots"], resumed["snapshots"]):
        np.testing.assert_array_equal(a[0], b[0])                                   # the weights M
        assert a[3] == b[3]                                                         # their evaluation
    with pytest.raises(checkpoint.CheckpointMismatch):
        behavior.train(replace(cfg, step_size=0.5), verbose=False, checkpoint_dir=tmp_path, resume=True)


@pytest.mark.parametrize("recipe", [{}, dict(warmup_mode="prefix", prefix_prob=0.5, explore_len=15, n_step=5)])
def test_the_online_car_loop_resumes_exactly_after_ctrl_c(tmp_path, monkeypatch, recipe):
    import dataclasses
    from tinyoraac.experiments import car
    from tinyoraac.training import online
    from tinyoraac.envs import car as car_env
    from tinyoraac.utils import TrainingInterrupted
    cfg = online.OnlineConfig(agent=car.agent_config("raac", settings={"batch_size": 32}), env_steps=700, warmup=300,
                              log_every=50, **recipe)
    raac = car.agent_of(cfg)
    full = online.train(raac, cfg, car_env.make, progress=False)
    real_save, saves = checkpoint.save_raw, []


    def save_then_ctrl_c(*args):
        real_save(*args)
        saves.append(1)
        if len(saves) == 2:
            os.kill(os.getpid(), signal.SIGINT)        # Ctrl-C just after the checkpoint of step 400
    monkeypatch.setattr(checkpoint, "save_raw", save_then_ctrl_c)
    with pytest.raises(TrainingInterrupted, match="interrupted at step 400"):
        online.train(raac, cfg, car_env.make, progress=False, checkpoint_dir=tmp_path, checkpoint_every=200)
    monkeypatch.setattr(checkpoint, "save_raw", real_save)
    with pytest.raises(checkpoint.CheckpointMismatch, match=r"agent\.lr_critic differ"):   # the agent's count too
        other = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, lr_critic=3e-3))
        online.train(raac, other, car_env.make, progress=False, checkpoint_dir=tmp_path, resume=True)
    resumed = online.train(raac, cfg, car_env.make, progress=False, checkpoint_dir=tmp_path, checkpoint_every=200,
                           resume=True)
    for (path, x), (_, y) in zip(nn.tree_leaves(full["state"].params), nn.tree_leaves(resumed["state"].params)):
        np.testing.assert_array_equal(x, y, err_msg=path)
    assert resumed["episodes"] == full["episodes"] and resumed["log"] == full["log"]
