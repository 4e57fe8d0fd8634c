"""The stochastic-reward MuJoCo wrappers: observation indices, hand-computed penalties, online = offline."""
import numpy as np
import pytest

from tinyoraac.data import relabel
from tinyoraac.envs.mujoco import (DATASETS, ENV_IDS, MAIN_DATASETS, PAPER_DATASETS, PITCH_INDEX, RISK_STREAM,
                                   VELOCITY_INDEX, RiskSpec, dataset_spec, make_env, paper_risk, penalty)
from tinyoraac.utils import TinyOraacError

VEL = RiskSpec(VELOCITY_INDEX["halfcheetah"], threshold=4.0, penalty=70.0, prob=0.1)
PITCH = RiskSpec(PITCH_INDEX, threshold=0.1, penalty=50.0, prob=0.1, two_sided=True)


@pytest.mark.parametrize("env,index,source", [(e, VELOCITY_INDEX[e], "qvel0") for e in sorted(VELOCITY_INDEX)]
                         + [("hopper", PITCH_INDEX, "qpos2"), ("walker2d", PITCH_INDEX, "qpos2")])
def test_risk_variable_index_matches_mujoco_state(env, index, source):
    e = make_env(env, seed=0)
    obs, _ = e.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, *_ = e.step(rng.uniform(-1, 1, e.action_space.shape))
        data = e.unwrapped.data
        expected = data.qvel[0] if source == "qvel0" else data.qpos[2]
        assert obs[index] == pytest.approx(expected, abs=1e-12)


def test_penalty_hand_computed_velocity():
    nxt = np.zeros((4, 17))
    nxt[:, 8] = [5.0, 5.0, 3.0, 4.0]           # fast, fast, slow, exactly at the threshold (not risky)
    u = np.array([0.05, 0.5, 0.05, 0.05])      # fires, does not fire, fires, fires
    pen, risky = penalty(VEL, None, None, nxt, u)
    np.testing.assert_array_equal(risky, [True, True, False, False])
    np.testing.assert_array_equal(pen, [70.0, 0.0, 0.0, 0.0])


def test_penalty_hand_computed_pitch_is_two_sided_and_judged_on_next_obs():
    obs = np.zeros((3, 11))
    obs[:, 1] = 0.5                            # the state before the step is tilted: must not matter
    nxt = np.zeros((3, 11))
    nxt[:, 1] = [-0.3, 0.05, 0.15]
    pen, risky = penalty(PITCH, obs, np.zeros((3, 3)), nxt, np.array([0.0, 0.0, 0.0999]))
    np.testing.assert_array_equal(risky, [True, False, True])
    np.testing.assert_array_equal(pen, [50.0, 0.0, 50.0])
    pen1, risky1 = penalty(PITCH, obs[0], None, nxt[0], 0.2)  # one transition: scalars
    assert bool(risky1) and float(pen1) == 0.0


def test_paper_parameters():
    assert paper_risk("halfcheetah", "medium").threshold == 4 and paper_risk("halfcheetah", "expert").threshold == 10
    assert paper_risk("halfcheetah").penalty == 70
    assert (paper_risk("hopper").threshold, paper_risk("hopper").penalty) == (0.1, 50)
    assert (paper_risk("walker2d").threshold, paper_risk("walker2d").penalty) == (0.5, 30)
    with pytest.raises(TinyOraacError, match="unknown env"):
        paper_risk("ant")


def test_wrapper_reward_is_r_bar_minus_penalty_and_info():
    risk = RiskSpec(PITCH_INDEX, threshold=0.0, penalty=50.0, prob=0.5, two_sided=True)  # every step risky
    e = make_env("hopper", risk=risk, seed=1)
    e.reset()
    fired = 0
    for _ in range(30):
        _, r, term, trunc, info = e.step(np.zeros(3))
        assert isinstance(info["risky"], bool) and isinstance(info["penalty"], float)
        assert info["risky"]
        assert info["penalty"] in (0.0, 50.0)
        assert r == pytest.approx(info["reward_bar"] - info["penalty"])
        fired += info["penalty"] > 0
        if term or trunc:
            break
    assert 0 < fired < 30


def _record(name, risk, seed, steps, rng):
    """Roll out random actions through the wrapper over several episodes (unseeded resets after the first)."""
    e = make_env(name, risk=risk, seed=seed)
    obs, _ = e.reset()
    rec = {k: [] for k in ("observations", "actions", "next_observations", "rewards_bar", "rewards", "risky")}
    for _ in range(steps):
        a = rng.uniform(-1, 1, e.action_space.shape)
        nxt, r, term, trunc, info = e.step(a)
        for k, v in zip(rec, (obs, a, nxt, info["reward_bar"], r, info["risky"])):
            rec[k].append(v)
        obs = nxt
        if term or trunc:
            obs, _ = e.reset()
    return {k: np.array(v, dtype=bool if k == "risky" else np.float32) for k, v in rec.items()}


@pytest.mark.parametrize("name,risk", [
    ("hopper", RiskSpec(PITCH_INDEX, 0.02, 50.0, prob=0.3, two_sided=True)),
    ("halfcheetah", RiskSpec(VELOCITY_INDEX["halfcheetah"], 0.0, 70.0, prob=0.3))])
def test_offline_relabelling_replays_online_rewards(name, risk):
    seed = 11
    rec = _record(name, risk, seed, 300, np.random.default_rng(0))
    assert rec["risky"].any() and not rec["risky"].all()
    ds = {k: rec[k] for k in ("observations", "actions", "next_observations", "rewards_bar")}
    ds["rewards"], ds["metadata"] = rec["rewards_bar"], {"risk": risk.to_dict()}
    out = relabel(ds, np.random.default_rng([seed, RISK_STREAM]))
    np.testing.assert_array_equal(out["risky"], rec["risky"])
    np.testing.assert_allclose(out["rewards"], rec["rewards"], atol=1e-4)
    assert (rec["rewards"] < rec["rewards_bar"] - 1).any()  # some penalties did fire
    other = relabel(ds, np.random.default_rng(123))
    assert not np.allclose(other["rewards"], rec["rewards"])  # the draws are what makes them equal


def test_hopper_falls_at_twice_the_paper_threshold():
    e = make_env("hopper", seed=0)
    e.reset()
    u = e.unwrapped
    qpos, qvel = u.init_qpos.copy(), u.init_qvel.copy()
    qpos[2] = 0.25                               # |θ| > 2 θ̄ = 0.2
    u.set_state(qpos, qvel)
    _, _, term, _, info = e.step(np.zeros(3))
    assert term and info["risky"]


def test_horizons_and_seeding():
    e = make_env("halfcheetah", seed=5)
    e.reset()
    for t in range(200):
        _, _, term, trunc, _ = e.step(np.zeros(6))
        assert not term
    assert trunc and t == 199
    a = [make_env("hopper-medium", seed=2) for _ in range(2)]
    outs = []
    for e in a:
        o, _ = e.reset()
        outs.append([o] + [e.step(np.full(3, 0.3))[0] for _ in range(5)])
    np.testing.assert_array_equal(np.array(outs[0]), np.array(outs[1]))


def test_registry():
    main = sorted(f"{e}-{l}" for e in ENV_IDS for l in ("medium", "expert"))
    assert sorted(MAIN_DATASETS) == main and sorted(PAPER_DATASETS) == [f"{n}-paper" for n in main]
    assert DATASETS == {**MAIN_DATASETS, **PAPER_DATASETS}
    for name, s in PAPER_DATASETS.items():   # the first session's data: one ARS policy, the paper's penalties
        assert s.policies == ((f"{s.env}-{s.level}", 1.0),) and s.risk.penalty == paper_risk(s.env).penalty
    for name, s in MAIN_DATASETS.items():    # Table 1's: on the forward velocity, with a safer and a riskier behaviour
        assert s.risk.index == VELOCITY_INDEX[s.env] and not s.risk.two_sided and len(s.reference) == 2
    for name, s in DATASETS.items():
        assert s.env_id == ENV_IDS[s.env] and s.horizon == (200 if s.env == "halfcheetah" else 500)
        assert make_env(name).risk == s.risk
    with pytest.raises(TinyOraacError, match="unknown dataset"):
        dataset_spec("hopper-random")
    with pytest.raises(TinyOraacError, match="unknown env"):
        make_env("ant")
