"""The online loop (online.py): configuration, replay buffer, determinism, and a short learning run on the car."""
import dataclasses

import numpy as np
import pytest

from tinyoraac import distortions, nn, oraac
from tinyoraac.baselines import wcpg
from tinyoraac.experiments import car
from tinyoraac.training import online
from tinyoraac.envs import car as car_env
from tinyoraac.utils import TinyOraacError

from conftest import full_size

S_MEAN, S_STD = np.array([1.25, 1.0], np.float32), np.array([1.25, 1.0], np.float32)


def _config(algo="raac", seed=0, agent=None, **loop):
    """An online run of the car's ``algo``: its agent's Config (the "car" preset, ``agent`` settings) and ``loop``."""
    return online.OnlineConfig(agent=car.agent_config(algo, seed, settings=agent), **loop)


def _train(cfg, **kw):
    return online.train(car.agent_of(cfg), cfg, car_env.make, S_MEAN, S_STD, progress=False, **kw)


def test_unknown_algorithm_lists_the_valid_ones():
    """The car's table of algorithms (experiments/car.py) refuses a name it does not hold; the loop names none."""
    with pytest.raises(TinyOraacError, match=r"d4pg.*raac.*wcpg"):
        car.agent_config("ddpg")


def test_the_loop_takes_the_agent_it_is_given_and_its_config():
    cfg = _config("wcpg", env_steps=100, warmup=99)
    with pytest.raises(TinyOraacError, match="O-RAAC takes a tinyoraac.oraac.Config, got a tinyoraac.baselines.wcpg"):
        online.Run(oraac.AGENT, cfg, car_env.make)
    run = online.Run(car.agent_of(cfg), cfg, car_env.make)
    assert run.agent is wcpg.AGENT and run.state.config is cfg.agent and run.state.config.alpha == 0.1
    with pytest.raises(TinyOraacError, match="OnlineConfig.agent is the agent's Config"):
        online.OnlineConfig(agent={"gamma": 0.9})


@pytest.mark.parametrize("kw, message", [(dict(warmup=10, env_steps=10), "warmup"),
                                         (dict(warmup_mode="ou"), "warmup_mode"),
                                         (dict(agent={"batch_size": 10}, buffer_size=5), "buffer_size")])
def test_bad_configurations_are_refused(kw, message):
    with pytest.raises(TinyOraacError, match=message):
        _config(**kw)


def test_agent_configs_of_the_three_algorithms():
    """Each from its agent's "car" preset: the loop's config holds it (``OnlineConfig.agent``) and re-declares none
    of its fields."""
    raac = car.agent_config("raac", distortion="wang:-0.75")
    d4pg = car.agent_config("d4pg", distortion="wang:-0.75")
    w = car.agent_config("wcpg", settings={"alpha": 0.25})
    assert raac.to_dict() == oraac.Config.preset("car", "raac", distortion="wang:-0.75").to_dict()
    assert not {f.name for f in dataclasses.fields(online.OnlineConfig)} & {"gamma", "batch_size", "lr_actor", "seed"}
    assert isinstance(raac, oraac.Config) and not raac.use_vae and raac.lam == 1.0
    assert raac.distortion.spec == "wang:-0.75"
    assert d4pg.distortion.spec == "neutral"                    # --distortion applies to RAAC only
    assert isinstance(w, wcpg.Config) and not w.use_vae and w.alpha == 0.25
    u = np.linspace(0, 1, 11, dtype=np.float32)
    np.testing.assert_allclose(d4pg.distortion(u), u)           # D4PG's actor maximises the mean
    assert raac.critic_width == 64 and raac.actor_hidden == (64, 64)  # Appendix "Architectures", car


def test_the_cars_settings_go_to_the_loop_or_to_the_agents_that_have_them():
    """``CarConfig.online`` (``--set``): a loop field by its name, an agent's field by its name or as agent.NAME
    (also where the loop has a field of that name), each to the runs whose agent has it; a key of nobody's, or of
    none of the algorithms run, is refused."""
    cfg = car.CarConfig(online={"noise": 0.1, "kappa": 0.05, "alpha": 0.3, "log_every": 9, "agent.log_every": 7,
                                "agent.lr_critic": 3e-3})
    raac, w = cfg.run_config("raac", 4), cfg.run_config("wcpg", 4)
    assert (raac.noise, raac.log_every, w.noise, w.log_every) == (0.1, 9, 0.1, 9)
    assert (raac.agent.kappa, raac.agent.log_every, raac.agent.lr_critic, raac.agent.seed) == (0.05, 7, 3e-3, 4)
    assert (w.agent.alpha, w.agent.lr_critic) == (0.3, 3e-3) and raac.agent.batch_size == w.agent.batch_size == 64
    assert cfg.run_config("d4pg", 0).agent.distortion.spec == "neutral"
    with pytest.raises(TinyOraacError, match="'bogus' is not a setting of the online loop or of the car's agents"):
        car.CarConfig(online={"bogus": 1}).check()
    with pytest.raises(TinyOraacError, match="kappa: not a setting of WCPG"):
        car.CarConfig(algos=("wcpg",), online={"kappa": 0.05}).check()
    with pytest.raises(TinyOraacError, match="'seed' is not a setting"):
        car.CarConfig(online={"seed": 3}).check()              # the run's own: CarConfig.seeds


def test_replay_buffer_overwrites_the_oldest_and_normalises_samples():
    buf = online.ReplayBuffer(S=2, A=1, size=3)
    for i in range(5):
        buf.add([i, 10 * i], [0.1 * i], -i, [i + 1, 0], i == 4)
    assert buf.n == 3 and sorted(buf.s[:, 0]) == [2, 3, 4]      # 0 and 1 were overwritten
    b = buf.sample(np.random.default_rng(0), 50, np.array([1.0, 0.0], np.float32), np.array([2.0, 10.0], np.float32))
    assert b["s"].dtype == np.float32 and b["s"].shape == (50, 2)
    np.testing.assert_allclose(b["s"][:, 0] * 2 + 1, -b["r"])   # state i stored with reward −i
    assert set(np.unique(b["d"])) <= {0.0, 1.0}


def _chain_buffer(n_step, gamma=0.5):
    """Transitions t = 0..5 of two episodes: rewards 1, 2, 4, 8 (episode 1, truncated), 16, 32 (episode 2, whose
    transition 4 is a prefix action and 5 terminates); state t stored as (t, 0), s' as (t + 1, 0)."""
    buf = online.ReplayBuffer(S=2, A=1, size=10, n_step=n_step, gamma=gamma)
    for t, (r, agent, end, d) in enumerate([(1, True, False, 0), (2, False, False, 0), (4, True, False, 0),
                                           (8, True, True, 0), (16, False, False, 0), (32, True, True, 1)]):
        buf.add([t, 0], [0.0], r, [t + 1, 0], d, agent, end)
    return buf


def test_n_step_returns_by_hand():
    """γ = 1/2, n = 3. From t = 0: r_0, then a_1 is a prefix action, so m = 1 (the return stops before it).
    From t = 1 (its own action may be anything): 2 + 4/2 + 8/4 = 6 with m = 3, bootstrapped at s_4 (a truncation
    is bootstrapped). From t = 2: 4 + 8/2, m = 2 (the episode ends). From t = 4: 16 + 32/2 and no bootstrap (d)."""
    buf = _chain_buffer(3)
    rng = np.random.default_rng(0)
    b = buf.sample(rng, 400, np.zeros(2, np.float32), np.ones(2, np.float32))
    expect = {0: (1.0, 0.5, 1), 1: (6.0, 0.125, 4), 2: (8.0, 0.25, 4), 3: (8.0, 0.5, 4), 4: (32.0, 0.0, 6),
              5: (32.0, 0.0, 6)}                                             # t: (R, γ^m (1 − d), s' of the last)
    for t, (R, g, s2) in expect.items():
        rows = b["s"][:, 0] == t
        assert rows.any(), t
        np.testing.assert_allclose(b["r"][rows], R)
        np.testing.assert_allclose(b["g"][rows], g)
        np.testing.assert_allclose(b["s2"][rows, 0], s2)


def test_n_step_stops_at_the_write_head_and_n_1_is_the_paper_target():
    buf = online.ReplayBuffer(S=2, A=1, size=10, n_step=4, gamma=0.5)
    for t in range(2):                                                   # an episode still running
        buf.add([t, 0], [0.0], 1.0, [t + 1, 0], 0, True, False)
    b = buf.sample(np.random.default_rng(0), 100, np.zeros(2, np.float32), np.ones(2, np.float32))
    first = b["s"][:, 0] == 0
    np.testing.assert_allclose(b["r"][first], 1.5)                      # 1 + 1/2: transition 2 does not exist yet
    np.testing.assert_allclose(b["s2"][first, 0], 2)
    one = _chain_buffer(1).sample(np.random.default_rng(0), 50, np.zeros(2, np.float32), np.ones(2, np.float32))
    assert "g" not in one                                                # the update uses γ(1 − d) itself
    np.testing.assert_allclose(one["r"], 2.0 ** one["s"][:, 0])


def _n_step_by_a_plain_loop(buf, idx):
    """The n-step return of each sampled row, one row and one step at a time: the reference for ``sample``."""
    R, g, last = [], [], []
    for t in idx:
        ret, disc, j = float(buf.r[t]), buf.gamma, t
        if not buf.end[t]:
            for k in range(1, buf.n_step):
                nxt = (t + k) % buf.size
                if nxt == buf.i or not buf.agent[nxt]:
                    break
                ret, disc, j = ret + disc * buf.r[nxt], disc * buf.gamma, nxt
                if buf.end[nxt]:
                    break
        R.append(ret), g.append(disc * (1 - buf.d[j])), last.append(j)
    return np.array(R), np.array(g), np.array(last)


@pytest.mark.parametrize("seed", range(6))
def test_n_step_sample_equals_a_plain_loop_on_random_buffers(seed):
    """Random flags, sizes, n and a buffer that has wrapped round (or not): ``sample``'s vectorised returns are
    the plain loop's."""
    rng = np.random.default_rng(seed)
    size, n = int(rng.integers(20, 200)), int(rng.integers(2, 25))
    buf = online.ReplayBuffer(S=2, A=1, size=size, n_step=n, gamma=0.9)
    for t in range(int(rng.integers(size // 2, 3 * size))):
        buf.add(rng.normal(size=2), [0.0], float(rng.normal()), [t, 0], float(rng.random() < 0.05),
                bool(rng.random() < 0.8), bool(rng.random() < 0.1))
    b = buf.sample(np.random.default_rng(seed), 256, np.zeros(2, np.float32), np.ones(2, np.float32))
    idx = np.random.default_rng(seed).integers(0, buf.n, 256)                 # the rows ``sample`` drew
    R, g, last = _n_step_by_a_plain_loop(buf, idx)
    np.testing.assert_allclose(b["r"], R, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(b["g"], g, rtol=1e-6)
    np.testing.assert_array_equal(b["s2"][:, 0], buf.s2[last, 0])
    np.testing.assert_array_equal(b["d"], buf.d[last])


def test_update_with_the_one_step_discount_given_equals_the_default():
    """``g`` = γ(1 − d) in the batch must give bit-identical updates (RAAC and WCPG)."""
    rng = np.random.default_rng(0)
    B, F = 16, np.float32
    batch = {"s": rng.standard_normal((B, 2)).astype(F), "a": rng.uniform(-1, 1, (B, 1)).astype(F),
             "r": rng.standard_normal(B).astype(F), "s2": rng.standard_normal((B, 2)).astype(F),
             "d": (rng.random(B) < 0.3).astype(F)}
    for algo in ("raac", "wcpg"):
        cfg = car.agent_config(algo, settings={"batch_size": B})
        module = car.ALGOS[algo][0]
        states = [module.init(cfg, 2, 1, np.full(1, -1, F), np.ones(1, F), np.random.default_rng(1)) for _ in range(2)]
        g = (F(cfg.gamma) * (1 - batch["d"])).astype(F)
        module.update(states[0], batch, np.random.default_rng(2))
        module.update(states[1], {**batch, "g": g}, np.random.default_rng(2))
        for (path, x), (_, y) in zip(nn.tree_leaves(states[0].params), nn.tree_leaves(states[1].params)):
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-7, err_msg=f"{algo} {path}")


def test_wcpg_n_step_moment_targets_by_hand():
    """R + g Q' and R² + 2 g R Q' + g² M' for an n-step sample (R = 3, g = 1/4, Q' = 2, M' = 5)."""
    y_q, y_m = wcpg.bellman_targets(np.array([3.0]), np.array([0.0]), np.array([2.0]), np.array([5.0]), 0.5,
                                    g=np.array([0.25]))
    np.testing.assert_allclose([y_q[0], y_m[0]], [3.5, 9 + 2 * 0.25 * 3 * 2 + 0.0625 * 5])


def test_prefix_episodes_hold_the_prefix_then_the_agent_and_end_after_explore_len():
    steps = []
    cfg = _config("d4pg", env_steps=400, warmup=399, noise=0.0, warmup_mode="prefix", explore_len=7)
    hist = _train(cfg, prefix=lambda g: (np.array([0.5], np.float32), steps.append(int(g.integers(0, 5))) or steps[-1]))
    lengths = [e["length"] for e in hist["episodes"]]
    assert lengths == [k + 7 for k in steps[:len(lengths)]]             # each episode: its prefix, then 7 steps
    ep = hist["episodes"][0]
    assert ep["return"] == -10 * ep["length"]                           # slow: no goal, no fine


def test_prefix_mode_records_which_actions_were_the_agents(monkeypatch):
    cfg = _config("d4pg", env_steps=100, warmup=99, noise=0.0, warmup_mode="prefix", explore_len=5)
    rows, add = [], online.ReplayBuffer.add

    def spy(self, s, a, r, s2, d, agent=True, end=False):
        rows.append((round(float(a[0]), 6), agent, end))
        return add(self, s, a, r, s2, d, agent, end)
    monkeypatch.setattr(online.ReplayBuffer, "add", spy)
    _train(cfg, prefix=lambda g: (np.array([0.7], np.float32), 3))
    # 3 prefix steps at 0.7, then the zero-initialised actor (a ≡ 0) for 5 steps, the last one ending the episode
    assert rows[:8] == [(0.7, False, False)] * 3 + [(0.0, True, False)] * 4 + [(0.0, True, True)]
    assert rows[8] == (0.7, False, False)


@pytest.mark.parametrize("kw, message", [(dict(n_step=0), "n_step must be a whole number of at least 1, got 0"),
                                         (dict(prefix_prob=1.5), r"prefix_prob must be in \[0, 1\], got 1.5"),
                                         (dict(explore_len=-1), "explore_len"),
                                         (dict(noise=-0.1), "noise must be ≥ 0, got -0.1"),
                                         (dict(agent={"kappa": 0.0}), "kappa must be positive, got 0.0"),
                                         (dict(agent={"gamma": 1.5}), r"gamma must be in \[0, 1\]"),
                                         (dict(agent={"mu": 0.0}), r"mu must be in \(0, 1\]"),
                                         (dict(agent={"n_quantiles": 0}), "n_quantiles must be a whole number of at "
                                                                          "least 1"),
                                         (dict(agent={"actor_hidden": (64, 0)}), "actor_hidden must be a list of "
                                                                                 "layer widths, each"),
                                         (dict(warmup=40), "start at step 40.*batch of 64"),
                                         (dict(warmup=10, learning_starts=20, agent={"batch_size": 32}),
                                          "start at step 20")])
def test_bad_recipe_settings_are_refused(kw, message):
    """Every online run is checked where its config is made (not only the car's command), before any work: the
    loop's settings by OnlineConfig, the agent's by its Config (the "car" preset's B is 64)."""
    with pytest.raises(TinyOraacError, match=message):
        _config(**kw)


@pytest.mark.parametrize("algo", ["raac", "wcpg"])
def test_same_seed_same_numbers(algo):
    cfg = _config(algo, seed=3, env_steps=260, warmup=200, warmup_low=0.0, warmup_high=1.0)
    h1, h2 = (_train(cfg) for _ in range(2))
    assert h1["state"].step == 60
    for (_, x), (_, y) in zip(nn.tree_leaves(h1["state"].params), nn.tree_leaves(h2["state"].params)):
        np.testing.assert_array_equal(x, y)
    assert [e["return"] for e in h1["episodes"]] == [e["return"] for e in h2["episodes"]]


def test_warm_up_holds_one_throttle_per_episode_and_evaluate_hook_runs():
    seen = []
    cfg = _config("d4pg", env_steps=300, warmup=250, noise=0.0, warmup_low=0.2, warmup_high=0.9, eval_every=100)
    hist = _train(cfg, evaluate=lambda pi: seen.append(pi(np.zeros((3, 2), np.float32)).shape) or {"ok": 1.0})
    assert seen == [(3, 1)] * 3 and [e["env_step"] for e in hist["evals"]] == [100, 200, 300]
    ep = hist["episodes"][0]                                     # constant throttle a: x = 0.005·a·t² ≥ 2.5
    assert 23 <= ep["length"] <= int(np.ceil(np.sqrt(500 / 0.2)))


def test_custom_distortion_from_a_file_reaches_the_actor(tmp_path):
    f = tmp_path / "my_risk.py"
    f.write_text("import numpy as np\ndef beta(u, alpha=0.3):\n    return alpha * np.asarray(u)\n")
    cfg = car.agent_config("raac", distortion=f"{f}:beta:alpha=0.2")
    np.testing.assert_allclose(cfg.distortion(np.array([0.5], np.float32)), [0.1], rtol=1e-6)
    with pytest.raises(distortions.DistortionError):
        car.agent_config("raac", distortion=f"{f}:nope")


# ------------------------------------------------------------------------------------------ learning
def _chain_quantiles(kappa, updates=1200, n=6, seed=0):
    """Policy evaluation on an n-step chain with a fine −25 w.p. 0.2 at every step (reward_scale 0.01)."""
    cfg = oraac.Config.preset("cpu", "raac", critic_width=64, batch_size=64, n_quantiles=16, n_target_quantiles=16,
                              reward_scale=0.01, kappa=kappa, lr_actor=1e-12, gamma=1.0)
    rng = np.random.default_rng(seed)
    st = oraac.init(cfg, 2, 1, -1, 1, rng)
    F = np.float32
    for _ in range(updates):
        k = rng.integers(0, n, 64)
        s, s2 = np.stack([k / n, 0 * k], 1).astype(F), np.stack([(k + 1) / n, 0 * k], 1).astype(F)
        batch = {"s": s, "a": np.zeros((64, 1), F), "r": (-10.0 - 25.0 * (rng.random(64) < 0.2)).astype(F),
                 "s2": s2, "d": (k == n - 1).astype(F)}
        oraac.update(st, batch, rng)
    tau = np.array([[0.05, 0.5, 0.95]], F)
    return oraac.quantiles(st, np.zeros((1, 2), F), np.zeros((1, 1), F), tau)[0]


def test_small_kappa_learns_the_binomial_tail_that_kappa_1_flattens():
    """Return from the chain's start: −60 − 25·Bin(6, 0.2): 5% quantile −135 (3 fines), median −85, 95% −60.

    The learned quantile function is smooth across the jumps, so the checks are on the tail's reach: with
    κ = 0.01 it goes past two fines (< −100) and stays above at the top; κ = 1 (expectiles) is much narrower."""
    z_small, z_one = _chain_quantiles(kappa=0.01), _chain_quantiles(kappa=1.0)
    assert z_small[0] < -100 and -100 < z_small[1] < -65 and z_small[2] > -75, z_small
    assert (z_small[2] - z_small[0]) > 1.5 * (z_one[2] - z_one[0]), (z_small, z_one)  # κ = 1: expectile-like


def _final(algo, seed):
    """One run of the default car recipe (``car.CarConfig``, 16,000 steps, 30,000 updates), its greedy policy
    evaluated."""
    from tinyoraac.training import evaluate
    rc = car.CarConfig().run_config(algo, seed)
    hist = online.train(car.agent_of(rc), rc, car_env.make, car.S_MEAN, car.S_STD, progress=False,
                        prefix=car.drive_to_random_speed)
    return evaluate.summary(evaluate.evaluate(car_env.make, online.act_fn(hist), 50, seed=99))


@pytest.mark.long(400)   # seconds on a loaded 2-core machine (conftest: the longest start first)
def test_raac_keeps_the_car_under_the_speed_limit_where_d4pg_drives_through_it(tmp_path):
    """Table 2's split, end to end, at the default recipe's full size on seeds 0 and 2 (``python -m tinyoraac.car
    --seeds 0 2``, RAAC and D4PG, each algorithm's seeds as one population in a worker of its own): RAAC saturates
    the speed below 1 (0 risky steps; the paper: 0 risky in 33 time points), D4PG accelerates through the limit on
    every seed (13 risky, 24 time points, as in the paper), and over the seeds RAAC has the higher CVaR_0.1 and
    D4PG the higher mean. Which seeds RAAC keeps safe depends on the machine's floating-point kernels (docs/car.md:
    seed 3 of 0–4 drives through on one machine, seed 1 on another; 0 and 2 hold on both), so one of the two may
    fail without failing the test. Two seeds, not the default run's three, keep the suite within its budget; the
    five-seed study is ``test_raac_keeps_the_car_under_the_speed_limit_on_most_seeds`` (``make test-full``)."""
    from tinyoraac.experiments import car
    res = car.run(car.CarConfig(algos=("raac", "d4pg"), seeds=(0, 2), eval_episodes=50, workers=2,
                                checkpoint_every=0, out=str(tmp_path)), progress=False)["algorithms"]
    raac, d4pg = res["RAAC"], res["D4PG"]
    safe = [s["risky_steps"] == 0 and s["total_steps"] < 41 for s in raac["per_seed"]]
    assert len(safe) == 2 and sum(safe) >= 1, raac["per_seed"]
    assert all(s["risky_steps"] >= 10 and s["mean"] > 60 and s["total_steps"] <= 26 for s in d4pg["per_seed"]), d4pg
    cvar, mean = ({k: v["summary"][m]["mean"] for k, v in res.items()} for m in ("cvar_0.1", "mean"))
    assert cvar["RAAC"] > cvar["D4PG"] and mean["D4PG"] > mean["RAAC"], (cvar, mean)


@pytest.mark.slow
@pytest.mark.skipif(not full_size(), reason="the full-size study, run with TINYORAAC_FULL=1 (make test-full)")
def test_raac_keeps_the_car_under_the_speed_limit_on_most_seeds():
    """The paper's five seeds, 0–4 (about 8 minutes on one core): 0 risky steps on 4 of them."""
    safe = [_final("raac", seed)["risky_steps"] == 0 for seed in range(5)]
    assert sum(safe) >= 3, safe
