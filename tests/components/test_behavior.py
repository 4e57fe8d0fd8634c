"""ARS behaviour policies: learning on a short run, reproducibility, snapshot picking, the shipped files."""
import os
import signal

import numpy as np
import pytest

from tinyoraac.data import ars as behavior, ship as behavior_ship
from tinyoraac.data.ars import ARSConfig, LinearPolicy, MLPPolicy, load_policy, train
from tinyoraac.data.policies import mlp_size
from tinyoraac.data.ship import pick_snapshots
from tinyoraac.envs.mujoco import MAIN_DATASETS, PAPER_DATASETS
from tinyoraac.utils import TinyOraacError, TrainingInterrupted

TINY = ARSConfig(env="hopper", seed=0, iterations=15, n_directions=8, top=4, step_size=0.02, noise=0.025,
                 eval_every=15, eval_episodes=2, workers=1)


@pytest.fixture(scope="module")
def tiny_run():
    return train(TINY, verbose=False)


def test_ars_improves_hopper_in_a_few_iterations(tiny_run):
    first, last = tiny_run["history"][0], tiny_run["history"][-1]
    assert first["iteration"] == 0 and last["iteration"] == TINY.iterations
    assert last["eval_return"] > first["eval_return"] + 100  # 135 → 347 for this seed
    M, mean, std, _, steps = tiny_run["snapshots"][-1]
    assert M.shape == (3, 11) and np.all(std > 0) and steps > 0 and np.any(mean != 0)


def test_ars_same_seed_same_policy_with_two_workers(tiny_run):
    cfg = ARSConfig(**{**TINY.__dict__, "iterations": 3, "eval_every": 3, "workers": 2})
    two = train(cfg, verbose=False)
    one = train(ARSConfig(**{**cfg.__dict__, "workers": 1}), verbose=False)
    np.testing.assert_array_equal(two["snapshots"][-1][0], one["snapshots"][-1][0])
    assert not np.array_equal(train(ARSConfig(**{**cfg.__dict__, "seed": 1}), verbose=False)["snapshots"][-1][0],
                              one["snapshots"][-1][0])


def test_ars_rejects_bad_config():
    with pytest.raises(TinyOraacError, match="top b=5"):
        train(ARSConfig(n_directions=4, top=5), verbose=False)
    with pytest.raises(TinyOraacError, match="unknown env"):
        train(ARSConfig(env="ant"), verbose=False)


def test_pick_snapshots():
    snaps = [(None, None, None, r, 0) for r in (5.0, 300.0, 420.0, 700.0, 1000.0, 950.0)]
    assert pick_snapshots(snaps) == (2, 4)          # 0.4 × 1000 = 400 → 420; snapshot 0 (untrained) excluded
    assert pick_snapshots(snaps, medium_fraction=0.3) == (1, 4)


def test_linear_policy_roundtrip_and_clipping(tmp_path):
    rng = np.random.default_rng(0)
    pol = LinearPolicy(rng.normal(size=(3, 11)) * 10, rng.normal(size=11), rng.uniform(0.5, 2, 11), {"env": "x"})
    path = pol.save(tmp_path / "p.npz")
    back = load_policy(path)
    obs = rng.normal(size=(7, 11))
    np.testing.assert_array_equal(back.act(obs), pol.act(obs))
    assert back.metadata == {"env": "x"} and np.abs(pol.act(obs)).max() == 1.0
    np.testing.assert_allclose(pol.act(obs[0]), np.clip(pol.M @ ((obs[0] - pol.mean) / pol.std), -1, 1))
    with pytest.raises(TinyOraacError, match="no behaviour policy"):
        load_policy("hopper-random")


def test_mlp_policy_roundtrip_shapes_and_clipping(tmp_path):
    rng = np.random.default_rng(0)
    S, A, H = 11, 3, 8
    pol = MLPPolicy(rng.normal(size=mlp_size(S, A, H)) * 3, rng.normal(size=S), rng.uniform(0.5, 2, S),
                    {"env": "x"}, hidden=H)
    back = load_policy(pol.save(tmp_path / "mlp.npz"))
    assert isinstance(back, MLPPolicy) and back.hidden == H and back.metadata == {"env": "x"}
    obs = rng.normal(size=(7, S))
    acts = back.act(obs)
    assert acts.shape == (7, A) and back.act(obs[0]).shape == (A,)
    np.testing.assert_array_equal(acts, pol.act(obs))
    np.testing.assert_allclose(back.act(obs[3]), acts[3])
    assert np.abs(acts).max() == 1.0  # large weights: clipped to [-1, 1]
    W1, b1, W2, b2 = np.split(pol.M, np.cumsum([H * S, H, A * H]))
    z = (obs[0] - pol.mean) / pol.std
    np.testing.assert_allclose(acts[0], np.clip(W2.reshape(A, H) @ np.tanh(W1.reshape(H, S) @ z + b1) + b2, -1, 1))
    assert type(load_policy("hopper-expert")) is LinearPolicy  # the linear files still load


def test_ars_trains_an_mlp_policy():
    cfg = ARSConfig(**{**TINY.__dict__, "hidden": 16, "iterations": 12, "eval_every": 12})
    run = train(cfg, verbose=False)
    first, last = run["history"][0]["eval_return"], run["history"][-1]["eval_return"]
    assert last > first + 100, (first, last)  # 135 → 329 for this seed
    theta, mean, std, _, _ = run["snapshots"][-1]
    assert theta.shape == (mlp_size(11, 3, 16),) and np.all(std > 0)
    pol = MLPPolicy(theta, mean, std, {}, hidden=16)
    assert pol.act(np.zeros(11)).shape == (3,)
    with pytest.raises(TinyOraacError, match="hidden=-1"):
        train(ARSConfig(**{**cfg.__dict__, "hidden": -1}), verbose=False)


def test_mlp_training_resumes_exactly_after_ctrl_c(tmp_path, monkeypatch):
    cfg = ARSConfig(**{**TINY.__dict__, "hidden": 8, "iterations": 6, "eval_every": 3, "n_directions": 4, "top": 2})
    full = train(cfg, verbose=False)
    real_save = behavior._save

    def save_then_ctrl_c(*args):
        real_save(*args)
        os.kill(os.getpid(), signal.SIGINT)  # as if Ctrl-C were pressed during iteration 4
    monkeypatch.setattr(behavior, "_save", save_then_ctrl_c)
    with pytest.raises(TrainingInterrupted):
        train(cfg, verbose=False, checkpoint_dir=tmp_path, checkpoint_every=4)
    monkeypatch.setattr(behavior, "_save", real_save)
    resumed = train(cfg, verbose=False, checkpoint_dir=tmp_path, checkpoint_every=4, resume=True)
    assert len(resumed["snapshots"]) == len(full["snapshots"]) == 3
    for a, b in zip(full["snapshots"], resumed["snapshots"]):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[3] == b[3]


@pytest.mark.parametrize("name", sorted(s.policies[0][0] for s in PAPER_DATASETS.values()))
def test_shipped_policies(name):
    """The first session's ARS policies (the -paper datasets): medium ≈ 0.4 × expert, as D4RL's."""
    pol = load_policy(name)
    m = pol.metadata
    assert f"{m['env']}-{m['level']}" == name
    assert m["command"].startswith(f"python -m tinyoraac.behavior train {m['env']}")
    assert m["return_mean"] > 0 and m["env_steps"] > 0
    other = load_policy(name.replace("medium", "expert") if "medium" in name else name.replace("expert", "medium"))
    expert, medium = (other, pol) if "medium" in name else (pol, other)
    ratio = medium.metadata["return_mean"] / expert.metadata["return_mean"]
    assert 0.25 < ratio < 0.6, ratio


@pytest.mark.parametrize("name", sorted({p for s in MAIN_DATASETS.values() for p, _ in s.policies}))
def test_shipped_gaits_of_the_main_datasets(name):
    """Every behaviour of Table 1's datasets is shipped with the command that retrains it, trained with the data's
    action noise; a speed-knob policy records its range and needs a target speed to act."""
    pol = load_policy(name)
    m = pol.metadata
    assert m["command"].startswith(f"python -m tinyoraac.behavior train {m['env']}") and m["return_mean"] > 0
    assert name.endswith("-expert") or m["config"]["action_noise"] == 0.1   # the first session's expert: no noise
    obs = np.zeros(pol.mean.shape[0] - (pol.speed_range is not None))
    if pol.speed_range is not None:
        assert "--speed-hi" in m["command"] and pol.act(obs, speed=pol.speed_range[0]).shape == pol.act(
            obs, speed=pol.speed_range[1]).shape
        with pytest.raises(TinyOraacError, match="target speed"):
            pol.act(obs)
    else:
        assert np.all(np.abs(pol.act(obs)) <= 1)


def test_cli_show(capsys):
    assert behavior_ship.main(["show", "hopper-expert"]) == 0
    assert '"return_mean"' in capsys.readouterr().out
