"""Datasets: making, files (checksum, version), boundaries, relabelling, validation, D4RL/Minari readers."""
import sys

import numpy as np
import pytest

from tinyoraac import data
from tinyoraac.envs.mujoco import DATASETS, HORIZONS, PITCH_INDEX, RiskSpec, dataset_spec
from tinyoraac.utils import TinyOraacError

SIZE = 2000


@pytest.fixture(scope="module")
def hopper(tmp_path_factory):
    """A 2k-transition hopper-medium-paper (one ARS policy) made once for the module (in a temporary cache)."""
    cache = tmp_path_factory.mktemp("cache")
    return data.load("hopper-medium-paper", size=SIZE, seed=3, cache=cache, verbose=False), cache


def test_made_dataset_keys_dtypes_metadata(hopper):
    ds, _ = hopper
    for k in ("observations", "actions", "rewards", "rewards_bar", "next_observations", "infos/qpos",
              "infos/qvel"):
        assert ds[k].dtype == np.float32 and len(ds[k]) == SIZE, k
    for k in ("terminals", "timeouts", "risky"):
        assert ds[k].dtype == bool, k
    assert ds["observations"].shape == (SIZE, 11) and ds["actions"].shape == (SIZE, 3)
    m = ds["metadata"]
    assert m["env_id"] == "Hopper-v5" and m["size"] == SIZE and m["seed"] == 3
    assert m["noise"] == data.NOISE and m["generator_version"] == data.GENERATOR_VERSION
    assert set(m["versions"]) >= {"gymnasium", "mujoco"} and [p["name"] for p in m["policies"]] == ["hopper-medium"]
    assert np.all(ds["infos/policy"] == 0) and ds["infos/policy"].dtype == np.int8
    assert RiskSpec.from_dict(m["risk"]).index == PITCH_INDEX
    assert m["stats"]["risky_fraction"] == pytest.approx(ds["risky"].mean())
    np.testing.assert_array_equal(ds["observations"][:, 1], ds["infos/qpos"][:, 2])  # qpos is the pre-step state


def test_episode_boundaries_exact(hopper):
    ds, _ = hopper
    term, tout = ds["terminals"], ds["timeouts"]
    assert not np.any(term & tout) and (term[-1] or tout[-1])
    ends = data.episode_ends(ds)
    lengths = np.diff(np.r_[0, ends])
    assert lengths.max() <= HORIZONS["hopper"]
    inside = ~(term | tout)[:-1]
    np.testing.assert_array_equal(ds["next_observations"][:-1][inside], ds["observations"][1:][inside])
    # a new episode starts from a reset state, never from the previous next_observation
    assert np.all(np.any(ds["next_observations"][ends[:-1] - 1] != ds["observations"][ends[:-1]], axis=1))
    for e, n in zip(ends[:-1], lengths[:-1]):  # timeouts only at the time limit (the last is cut by size)
        assert term[e - 1] or n == HORIZONS["hopper"]
    fell = np.abs(ds["next_observations"][term, 1]) > 0.2
    z_low = ds["next_observations"][term, 0] < 0.7
    assert np.all(fell | z_low | (np.abs(ds["next_observations"][term, 2:]) > 100).any(axis=1))


def test_same_seed_same_data_whatever_the_workers(hopper):
    ds, _ = hopper
    again = data.make("hopper-medium-paper", size=SIZE, seed=3, workers=1, verbose=False)
    for k in ("observations", "actions", "rewards", "terminals"):
        np.testing.assert_array_equal(again[k], ds[k])
    other = data.make("hopper-medium-paper", size=SIZE, seed=4, workers=1, verbose=False)
    assert not np.array_equal(other["actions"], ds["actions"])


def test_a_speed_knob_dataset_records_its_target_speeds():
    """hopper-medium drives one policy at target speeds v* ~ U(speeds), a new one with probability ``switch`` per
    step: every step records its v*, which stays inside the range and changes only within episodes as often
    as the switch says; the policy really follows it (faster steps where v* is higher)."""
    ds = data.make("hopper-medium", size=6000, seed=0, workers=1, verbose=False)
    spec, m = dataset_spec("hopper-medium"), ds["metadata"]
    lo, hi = spec.speeds
    v_star = ds["infos/speed"]
    assert m["speeds"] == [lo, hi] and m["switch"] == spec.switch and np.all(ds["infos/policy"] == 0)
    assert lo <= v_star.min() and v_star.max() <= hi
    starts = np.r_[0, data.episode_ends(ds)[:-1]]
    changed = np.flatnonzero(np.diff(v_star) != 0) + 1                 # steps whose v* differs from the last
    within = np.setdiff1d(changed, starts)
    assert abs(len(within) / len(v_star) - spec.switch) < 4 * np.sqrt(spec.switch / len(v_star))
    v = ds["next_observations"][:, spec.risk.index]
    assert v[v_star > np.median(v_star)].mean() > v[v_star <= np.median(v_star)].mean() + 0.1


def test_a_two_gait_dataset_hands_over_between_its_gaits():
    ds = data.make("halfcheetah-medium", size=4000, seed=0, workers=1, verbose=False)
    spec, k = dataset_spec("halfcheetah-medium"), ds["infos/policy"]
    assert [p["name"] for p in ds["metadata"]["policies"]] == [p for p, _ in spec.policies]
    assert set(np.unique(k)) == {0, 1}
    handovers = np.setdiff1d(np.flatnonzero(np.diff(k) != 0) + 1, np.r_[0, data.episode_ends(ds)[:-1]])
    assert abs(len(handovers) / len(k) - spec.switch) < 4 * np.sqrt(spec.switch / len(k))
    v = ds["next_observations"][:, spec.risk.index]                    # the bold gait is the faster one
    assert v[k == 1].mean() > v[k == 0].mean() + 0.5                   # (hand-overs blur the 1.8 m/s gap)


def test_checksum_failure_and_version_change_regenerate(hopper, capsys, monkeypatch):
    ds, cache = hopper
    path = data.dataset_path("hopper-medium-paper", SIZE, 3, cache)
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(TinyOraacError, match="corrupt"):
        data.read(path)
    again = data.load("hopper-medium-paper", size=SIZE, seed=3, cache=cache, verbose=False)
    assert "regenerating" in capsys.readouterr().err
    np.testing.assert_array_equal(again["observations"], ds["observations"])
    data.read(path)  # valid again
    monkeypatch.setattr(data.generate, "GENERATOR_VERSION", data.GENERATOR_VERSION + 1)
    with pytest.raises(TinyOraacError, match="generator version"):
        data.read(path)
    assert data.load("hopper-medium-paper", size=SIZE, seed=3, cache=cache, verbose=False)["metadata"][
        "generator_version"] == data.generate.GENERATOR_VERSION
    assert "regenerating" in capsys.readouterr().err


def test_cache_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path))
    assert data.dataset_path("walker2d-expert") == tmp_path / "datasets" / "walker2d-expert.npz"


def test_relabel_uses_the_penalty_function(hopper):
    ds, _ = hopper
    risk = RiskSpec(PITCH_INDEX, threshold=0.02, penalty=50.0, prob=0.1, two_sided=True)
    out = data.relabel(ds, np.random.default_rng(0), risk)
    u = np.random.default_rng(0).random(SIZE)
    risky = np.abs(ds["next_observations"][:, 1]) > 0.02
    np.testing.assert_array_equal(out["risky"], risky)
    np.testing.assert_allclose(out["rewards"], ds["rewards_bar"] - 50.0 * (risky & (u < 0.1)), atol=1e-4)
    assert out["metadata"]["risk"]["threshold"] == 0.02 and ds["metadata"]["risk"]["threshold"] != 0.02


def test_behavior_estimate_by_hand():
    T, S = 1000, 11
    obs = np.zeros((T, S), np.float32)
    ds = {"observations": obs, "next_observations": obs, "actions": np.zeros((T, 3), np.float32),
          "rewards": np.full(T, 2.0, np.float32), "terminals": np.zeros(T, bool), "timeouts": np.zeros(T, bool),
          "metadata": {"horizon": 500, "risk": RiskSpec(PITCH_INDEX, 0.1, 50.0, two_sided=True).to_dict()}}
    est = data.behavior_estimate(ds, np.random.default_rng(0))
    assert est["n_chunks"] == 2 and est["mean"] == {"mean": 1000.0, "std": 0.0}
    assert est["cvar_0.1"]["mean"] == 1000.0
    T = 20_000  # every step risky, chunks of 100: mean 200 − 0.1·50·100 = −300 (std of the mean ≈ 11)
    ds.update(observations=np.ones((T, S), np.float32), next_observations=np.ones((T, S), np.float32),
              actions=np.zeros((T, 3), np.float32), rewards=np.full(T, 2.0, np.float32),
              terminals=np.zeros(T, bool), timeouts=np.zeros(T, bool))
    est = data.behavior_estimate(ds, np.random.default_rng(0), n_boot=50, chunk=100)
    assert est["mean"]["mean"] == pytest.approx(200 - 500, abs=40) and est["mean"]["std"] > 0
    assert est["cvar_0.1"]["mean"] < est["mean"]["mean"]


def _tiny():
    T = 6
    obs = np.arange(T + 1, dtype=np.float32)[:, None].repeat(11, 1)
    return {"observations": obs[:-1].copy(), "next_observations": obs[1:].copy(),
            "actions": np.zeros((T, 3), np.float32), "rewards": np.ones(T, np.float32),
            "terminals": np.zeros(T, bool), "timeouts": np.eye(1, T, T - 1, dtype=bool)[0]}


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.pop("timeouts"), "'timeouts'"),
    (lambda d: d.update(rewards=d["rewards"].astype(np.float64)), "'rewards' must be float32"),
    (lambda d: d.update(terminals=d["terminals"].astype(np.float32)), "'terminals' must be bool"),
    (lambda d: d["observations"].__setitem__((2, 3), np.nan), "'observations' has 1 NaN"),
    (lambda d: d.update(actions=d["actions"][:-1]), "'actions' has 5 rows"),
    (lambda d: d.update(rewards=d["rewards"][:, None]), "'rewards' must have 1 dimensions"),
    (lambda d: d["next_observations"].__setitem__(2, 99.0), "next_observations'\\[2\\]"),
])
def test_validation_errors_name_the_key(mutate, match):
    d = _tiny()
    data.validate(d)
    mutate(d)
    with pytest.raises(TinyOraacError, match=match):
        data.validate(d)


def test_boundary_flag_allows_a_jump():
    d = _tiny()
    d["next_observations"][2] = 99.0
    d["terminals"][2] = True
    data.validate(d)


def _write_d4rl(path, ds, drop=None):
    import h5py
    with h5py.File(path, "w") as f:
        for k in ("observations", "actions", "next_observations", "terminals", "timeouts", "infos/qpos"):
            if k != drop:
                f[k] = ds[k]
        if drop != "rewards":
            f["rewards"] = ds["rewards_bar"].astype(np.float64)  # D4RL stores the env reward


def test_load_hdf5_d4rl_schema(hopper, tmp_path):
    ds, _ = hopper
    _write_d4rl(tmp_path / "h.hdf5", ds)
    got = data.load_hdf5(tmp_path / "h.hdf5", env="hopper", rng=0)
    np.testing.assert_array_equal(got["observations"], ds["observations"])
    np.testing.assert_array_equal(got["rewards_bar"], ds["rewards_bar"])
    np.testing.assert_array_equal(got["risky"], np.abs(ds["next_observations"][:, 1]) > 0.1)  # paper's θ̄
    assert got["rewards"].dtype == np.float32 and got["metadata"]["risk"]["threshold"] == 0.1
    assert data.load_hdf5(tmp_path / "h.hdf5", env="hopper", threshold=0.03)["metadata"]["risk"]["threshold"] == 0.03
    _write_d4rl(tmp_path / "bad.hdf5", ds, drop="timeouts")
    with pytest.raises(TinyOraacError, match="no key 'timeouts'"):
        data.load_hdf5(tmp_path / "bad.hdf5", env="hopper")
    with pytest.raises(TinyOraacError, match=r"'observations' has shape \(2000, 11\), expected \(T, 17\)"):
        data.load_hdf5(tmp_path / "h.hdf5", env="walker2d")


def test_missing_h5py_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(TinyOraacError, match=r"pip install 'tinyoraac\[hdf5\]'"):
        data.load_hdf5(tmp_path / "x.hdf5", env="hopper")


def _write_minari(folder, ds, bad=False):
    import h5py
    (folder / "data").mkdir(parents=True)
    ends = data.episode_ends(ds)
    with h5py.File(folder / "data" / "main_data.hdf5", "w") as f:
        for i, (a, b) in enumerate(zip(np.r_[0, ends[:-1]], ends)):
            g = f.create_group(f"episode_{i}")
            obs = np.concatenate([ds["observations"][a:b], ds["next_observations"][b - 1:b]])
            g["observations"] = obs[:-1] if bad and i == 1 else obs
            g["actions"], g["rewards"] = ds["actions"][a:b], ds["rewards_bar"][a:b]
            g["terminations"], g["truncations"] = ds["terminals"][a:b], ds["timeouts"][a:b]
    return len(ends)


def test_load_minari_schema(hopper, tmp_path):
    ds, _ = hopper
    n_ep = _write_minari(tmp_path / "hopper-medium-v0", ds)
    assert n_ep > 2
    got = data.load_minari(tmp_path / "hopper-medium-v0", env="hopper")
    for k in ("observations", "next_observations", "actions", "rewards_bar", "terminals", "timeouts"):
        np.testing.assert_array_equal(got[k], ds[k], err_msg=k)
    _write_minari(tmp_path / "bad", ds, bad=True)
    with pytest.raises(TinyOraacError, match="episode_1: 'observations' has shape"):
        data.load_minari(tmp_path / "bad", env="hopper")
    with pytest.raises(TinyOraacError, match="no Minari main_data.hdf5"):
        data.load_minari(tmp_path / "nothing", env="hopper")


def test_cli_list_and_errors(capsys):
    assert data.main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in DATASETS)
    assert data.main(["info", "hopper-random"]) == 2      # one line, a usage error, no traceback
    assert capsys.readouterr().err.startswith("python -m tinyoraac.data: error: unknown dataset 'hopper-random'")


def test_changed_reward_parameters_regenerate(hopper, capsys, monkeypatch):
    ds, cache = hopper
    from tinyoraac.envs import mujoco
    data.load("hopper-medium-paper", size=SIZE, seed=3, cache=cache, verbose=False)  # a current file first
    capsys.readouterr()
    spec = mujoco.DATASETS["hopper-medium-paper"]
    new = mujoco.DatasetSpec(**{**spec.__dict__, "risk": RiskSpec(**{**spec.risk.to_dict(), "threshold": 0.05})})
    monkeypatch.setitem(mujoco.DATASETS, "hopper-medium-paper", new)
    got = data.load("hopper-medium-paper", size=SIZE, seed=3, cache=cache, verbose=False)
    assert "other reward parameters" in capsys.readouterr().err
    assert got["metadata"]["risk"]["threshold"] == 0.05
    np.testing.assert_array_equal(got["risky"], np.abs(got["next_observations"][:, 1]) > 0.05)
    np.testing.assert_array_equal(got["observations"], ds["observations"])


def _synthetic(pitch, r_bar, env="hopper", level="medium"):
    T = len(pitch)
    nxt = np.zeros((T, 11), np.float32)
    nxt[:, 1] = pitch
    risk = data.dataset_spec(f"{env}-{level}-paper").risk
    return {"next_observations": nxt, "rewards_bar": np.asarray(r_bar, np.float32),
            "risky": np.abs(nxt[:, 1]) > risk.threshold,
            "metadata": {"env": env, "level": level, "risk": risk.to_dict()}}


def test_calibrate_threshold_rule():
    from tinyoraac.data.stats import calibrate_threshold
    rng = np.random.default_rng(0)
    calm = _synthetic(rng.uniform(-0.06, 0.06, 1000), np.ones(1000))   # paper's 0.1: 0 % risky → median |θ|
    thr, rule = calibrate_threshold(calm)
    assert thr == pytest.approx(0.03) and "median" in rule
    tilted = _synthetic(rng.uniform(-0.2, 0.2, 1000), np.ones(1000))   # paper's 0.1: 50 % risky → kept
    assert calibrate_threshold(tilted) == (0.1, "paper")


def test_cli_make_writes_the_file(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "elsewhere"))   # --cache wins, and is undone after
    assert data.main(["make", "halfcheetah-expert", "--data-size", "1000", "--cache", str(tmp_path),
                      "--workers", "1"]) == 0
    assert "1000 transitions" in capsys.readouterr().out
    ds = data.read(tmp_path / "datasets" / "halfcheetah-expert-n1000-s0.npz")   # as TINYORAAC_CACHE=tmp_path
    assert ds["metadata"]["risk"]["threshold"] == data.dataset_spec("halfcheetah-expert").risk.threshold
    assert np.all(~ds["terminals"]) and ds["timeouts"].sum() == 5  # 200-step episodes, never falling
