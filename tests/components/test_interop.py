"""Other tools' view of tinyoraac: gymnasium ids and the env checker, D4RL and Minari exports that round-trip."""
import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tinyoraac import data
from tinyoraac.data import cli, export
from tinyoraac.envs import car, mujoco
from tinyoraac.utils import TinyOraacError

SIZE = 1500


@pytest.fixture(scope="module")
def ds():
    return data.make("hopper-medium", size=SIZE, seed=3, workers=1, verbose=False)


def assert_same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    assert a["metadata"] == b["metadata"]
    for k in a:
        if k != "metadata":
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape and np.array_equal(a[k], b[k]), k


# --- gymnasium ---------------------------------------------------------------------------------------------------
def test_every_task_has_an_id_after_import_tinyoraac_in_either_order():
    """``import tinyoraac`` loads no NumPy (the commands pin BLAS first) and still registers every id, whether
    gymnasium is imported before or after it."""
    ids = sorted([car.ENV_ID] + [mujoco.task_id(n) for n in mujoco.DATASETS])
    for first, second in (("tinyoraac", "gymnasium"), ("gymnasium", "tinyoraac")):
        code = (f"import sys, json\nimport {first}\nnumpy_first = 'numpy' in sys.modules\nimport {second}\n"
                f"import gymnasium as gym\nprint(json.dumps([numpy_first, sorted(k for k in gym.registry "
                f"if k.startswith('tinyoraac/'))]))")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        numpy_first, got = json.loads(out.stdout.strip().splitlines()[-1])
        assert got == ids, out.stderr
        assert numpy_first == (first == "gymnasium")
    assert len(ids) == 13 and mujoco.task_id("hopper-medium-paper") == "tinyoraac/HopperMediumPaperRisky-v5"


@pytest.mark.parametrize("name", ["hopper-medium", "halfcheetah-expert", "walker2d-medium-paper"])
def test_a_task_made_by_id_steps_as_make_env_and_rebuilds_from_its_spec(name):
    rng = np.random.default_rng(0)
    envs = [gym.make(mujoco.task_id(name)), mujoco.make_env(name)]
    envs.append(gym.make(envs[0].spec))              # the spec alone (what Minari stores) rebuilds the task
    envs.append(gym.make(envs[1].spec))              # make_env's spec, too
    firsts = [e.reset(seed=11)[0] for e in envs]
    assert all(np.array_equal(firsts[0], f) for f in firsts)
    risky = 0
    for t in range(600):
        a = rng.uniform(-1, 1, envs[0].action_space.shape)
        steps = [e.step(a) for e in envs]
        obs, r, term, trunc, info = steps[0]
        for o, r2, term2, trunc2, info2 in steps[1:]:
            assert np.array_equal(obs, o) and (r, term, trunc) == (r2, term2, trunc2) and info["risky"] == info2["risky"]
        risky += info["risky"]
        if term or trunc:
            break
    assert envs[0].spec.max_episode_steps == mujoco.dataset_spec(name).horizon
    assert envs[0].spec.additional_wrappers[0].kwargs["risk"] == mujoco.dataset_spec(name).risk.to_dict()


@pytest.mark.filterwarnings("ignore:.*(different from the unwrapped|observation space m)")   # the checker's notes
@pytest.mark.parametrize("env_id", [car.ENV_ID] + [mujoco.task_id(n) for n in mujoco.DATASETS])
def test_gymnasium_env_checker_passes(env_id):
    """On the wrapped env, where the stochastic reward is; the notes filtered are that it is wrapped and that
    MuJoCo's observation bounds are infinite."""
    env = gym.make(env_id)
    check_env(env, skip_render_check=True)   # no display here: rendering is gymnasium's, not ours
    assert env.spec.make().spec == env.spec


def test_the_car_by_id_truncates_at_400_steps():
    env = gym.make(car.ENV_ID)
    assert env.spec.max_episode_steps == car.MAX_STEPS == 400
    env.reset(seed=0)
    for t in range(400):
        *_, term, trunc, _ = env.step(np.array([0.0], np.float32))   # standing still never reaches the goal
        assert not term and trunc == (t == 399)


@pytest.mark.filterwarnings("ignore:.*(not in the possible render_modes|observation space m)")
def test_the_car_renders_an_image_or_a_line_and_refuses_another_mode_in_one_line():
    frames = {}
    for mode in ("rgb_array", "ansi", "rgb_array_list"):
        env = gym.make(car.ENV_ID, render_mode=mode)
        env.reset(seed=0)
        shown = [env.render()]
        for _ in range(15):                                      # full throttle: over the limit from v_11 on
            env.step(np.ones(1, np.float32))
        frames[mode] = shown + [env.render()]
    first, fast = frames["rgb_array"]
    assert first.shape == (64, 256, 3) and first.dtype == np.uint8 and not np.array_equal(first, fast)
    assert (first == (40, 80, 220)).all(-1).any() and (fast == (220, 40, 40)).all(-1).any()   # blue, then red
    assert frames["ansi"][0].startswith("t=  0  x=+0.000  v=+0.000") and "over the limit" in frames["ansi"][1]
    assert len(frames["rgb_array_list"][1]) == 15     # gymnasium's frames of the 15 steps since the last render()
    check_env(gym.make(car.ENV_ID, render_mode="rgb_array").unwrapped)    # with its render check
    plain = gym.make(car.ENV_ID)
    plain.reset(seed=0)
    assert plain.render() is None                                # no render_mode: nothing drawn
    with pytest.raises(gym.error.UnsupportedMode) as e:
        gym.make(car.ENV_ID, render_mode="depth_array")
    assert str(e.value) == "tinyoraac/Car-v0 renders rgb_array or ansi, not render_mode='depth_array'"


def test_stochastic_reward_records_its_risk_as_plain_data():
    env = mujoco.make_env("hopper-expert", seed=3)
    kwargs = env.spec.additional_wrappers[-1].kwargs
    assert kwargs == {"risk": mujoco.dataset_spec("hopper-expert").risk.to_dict(), "seed": 3}
    json.dumps(kwargs)                                           # what EnvSpec.to_json needs
    assert gym.make(gym.envs.registration.EnvSpec.from_json(env.spec.to_json())).unwrapped.__class__.__name__ \
        == "HopperEnv"


# --- exports -----------------------------------------------------------------------------------------------------
def test_d4rl_export_round_trips_exactly(ds, tmp_path):
    path = export.to_d4rl(ds, tmp_path / "hopper-medium.hdf5")
    assert_same(data.load_hdf5(path), ds)
    import h5py
    with h5py.File(path, "r") as f:   # what a D4RL user reads: the stochastic reward under "rewards", r̄ beside it
        np.testing.assert_array_equal(f["rewards"][()], ds["rewards"])
        np.testing.assert_array_equal(f["rewards_bar"][()], ds["rewards_bar"])
        assert f.attrs["tinyoraac_task_id"] == "tinyoraac/HopperMediumRisky-v5"
        assert ds["risky"].any() and not np.array_equal(f["rewards"][()], f["rewards_bar"][()])


def test_a_d4rl_export_is_not_penalised_twice(ds, tmp_path):
    """The bug this replaces: the file's stochastic rewards read as r̄ and fined again."""
    back = data.load_hdf5(export.to_d4rl(ds, tmp_path / "x.hdf5"), "hopper")
    assert (back["rewards"] != back["rewards_bar"]).sum() == (ds["rewards"] != ds["rewards_bar"]).sum()
    with pytest.raises(TinyOraacError, match="not walker2d"):
        data.load_hdf5(tmp_path / "x.hdf5", "walker2d")
    with pytest.raises(TinyOraacError, match="relabel"):
        data.load_hdf5(tmp_path / "x.hdf5", threshold=1.0)


def test_minari_export_round_trips_and_recovers_the_stochastic_env(ds, tmp_path):
    minari = pytest.importorskip("minari")
    folder = export.to_minari(ds, tmp_path)
    assert_same(data.load_minari(folder), ds)
    os.environ["MINARI_DATASETS_PATH"] = str(tmp_path)
    try:
        m = minari.load_dataset(export.minari_id(ds))
        assert m.total_steps == SIZE and m.total_episodes == len(data.episode_ends(ds))
        env = m.recover_environment()
        ep = next(m.iterate_episodes())
        np.testing.assert_array_equal(ep.rewards, ds["rewards"][:len(ep.rewards)])
    finally:
        del os.environ["MINARI_DATASETS_PATH"]
    ref = mujoco.make_env("hopper-medium")
    assert np.array_equal(env.reset(seed=4)[0], ref.reset(seed=4)[0])
    for _ in range(50):
        (o, r, term, trunc, _), (o2, r2, term2, trunc2, _) = env.step(np.full(3, 0.5)), ref.step(np.full(3, 0.5))
        assert np.array_equal(o, o2) and (r, term, trunc) == (r2, term2, trunc2)
    assert type(env).__name__ == "StochasticReward" and env.risk == mujoco.dataset_spec("hopper-medium").risk
    with pytest.raises(TinyOraacError, match="already exists"):
        export.to_minari(ds, tmp_path)


def test_minari_export_over_an_existing_dataset_is_refused_before_the_data_is_made(ds, tmp_path, capsys,
                                                                                     monkeypatch):
    pytest.importorskip("minari")
    size = len(ds["rewards"])
    assert export.dataset_id("hopper-medium", "hopper", size, 3) == export.minari_id(ds)   # known before making it
    export.to_minari(ds, tmp_path)
    monkeypatch.setattr(cli, "load", lambda *a, **k: pytest.fail("the dataset was loaded or made"))
    argv = ["export", "hopper-medium", "--format", "minari", "--out", str(tmp_path), "--data-size", str(size), "--data-seed", "3"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "already exists" in err and export.minari_id(ds) in err and "Traceback" not in err
    assert export.existing_minari(export.minari_id(ds), tmp_path) is not None
    assert export.existing_minari(export.dataset_id("hopper-expert", "hopper", size, 3), tmp_path) is None


def test_export_command(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "h.hdf5"
    assert cli.main(["export", "halfcheetah-expert", "--data-size", "400", "--workers", "1", "--out", str(out)]) == 0
    assert "d4rl ->" in capsys.readouterr().out
    back = data.load_hdf5(out)
    assert back["metadata"]["name"] == "halfcheetah-expert" and len(back["rewards"]) == 400
    assert cli.main(["export", "halfcheetah-expret", "--out", str(tmp_path / "y.hdf5")]) == 2
    assert "unknown dataset 'halfcheetah-expret'" in capsys.readouterr().err
    assert not (tmp_path / "y.hdf5").exists()
    assert cli.main(["export", "halfcheetah-expert", "--data-size", "400", "--workers", "1", "--out",
                     str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_minari_export_says_how_to_load_it_and_force_replaces_it(ds, tmp_path, capsys, monkeypatch):
    """After writing, the command prints the MINARI_DATASETS_PATH to set and the minari.load_dataset call; an
    existing dataset is refused without --force and replaced with it (the old one put back if writing fails)."""
    minari = pytest.importorskip("minari")
    size, dataset_id = len(ds["rewards"]), export.minari_id(ds)
    monkeypatch.setattr(cli, "load", lambda *a, **k: ds)
    argv = ["export", "hopper-medium", "--format", "minari", "--out", str(tmp_path), "--data-size", str(size),
            "--data-seed", "3"]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert f"to load it: export MINARI_DATASETS_PATH={tmp_path.resolve()}\n" in out
    assert f"import minari; dataset = minari.load_dataset('{dataset_id}')" in out
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path.resolve()))      # what the message says works
    assert minari.load_dataset(dataset_id).total_steps == size
    assert cli.main(argv) == 2                                          # refused without --force, in one line
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already exists" in err and "add --force to replace it" in err
    folder = export.existing_minari(dataset_id, tmp_path)
    (folder / "mark").write_text("the old dataset")

    def broken(*a, **k):
        raise OSError("disk full")
    monkeypatch.setattr(minari, "create_dataset_from_buffers", broken)
    with pytest.raises(OSError, match="disk full"):
        export.to_minari(ds, tmp_path, force=True)
    assert (folder / "mark").read_text() == "the old dataset"                # put back, nothing half-written
    assert not [p for p in folder.parent.iterdir() if p.name.startswith(".")]   # and no copy left aside
    monkeypatch.undo()
    monkeypatch.setattr(cli, "load", lambda *a, **k: ds)
    assert cli.main(argv + ["--force"]) == 0 and "minari ->" in capsys.readouterr().out
    assert not (folder / "mark").exists() and not [p for p in folder.parent.iterdir() if p.name.startswith(".")]
    assert_same(data.load_minari(folder), ds)
