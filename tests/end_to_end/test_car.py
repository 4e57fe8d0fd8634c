"""The car (envs/car.py), batched evaluation on it (evaluate.py), and the ``python -m tinyoraac.car`` CLI."""
import json

import gymnasium as gym
import numpy as np
import pytest

from tinyoraac import car as car_cli
from tinyoraac.experiments import car
from tinyoraac.training import evaluate
from tinyoraac.envs import car as car_env


def run_actions(actions, seed=0):
    env = car_env.make()
    env.reset(seed=seed)
    out = []
    for a in actions:
        out.append(env.step(np.array([a], np.float32)))
        if out[-1][2] or out[-1][3]:
            break
    return env, out


# ------------------------------------------------------------------------------------------ dynamics
def test_dynamics_follow_the_formulas_for_hand_chosen_actions():
    actions = [1.0, 0.5, -0.3, 0.0, -1.0, 2.0]                   # the last one is clipped to 1
    _, out = run_actions(actions)
    x = v = 0.0
    for a, (obs, *_rest) in zip(actions, out):
        a = min(max(a, -1.0), 1.0)
        x, v = x + v * 0.1 + 0.5 * a * 0.01, v + a * 0.1        # Section 4.1
        np.testing.assert_allclose(obs, [x, v], rtol=1e-6, atol=1e-7)
    # by hand: after a = 1, 0.5: x = 0.005 + 0.1·0.1 + 0.5·0.5·0.01 = 0.0175, v = 0.15
    np.testing.assert_allclose(out[1][0], [0.0175, 0.15], rtol=1e-6)


def test_full_throttle_reaches_the_goal_in_23_steps_with_13_risky_states():
    env, out = run_actions([1.0] * 30)
    assert len(out) == 23 and out[-1][2] and not out[-1][3]     # terminated at x_23 = 2.645 ≥ 2.5
    np.testing.assert_allclose(out[-1][0], [2.645, 2.3], rtol=1e-6)
    assert sum(o[4]["risky"] for o in out) == 13                # v_11 .. v_23 > 1 (Table 2: 13)
    assert sum(o[4]["speeding"] for o in out) == 12             # fined states v_11 .. v_22
    assert out[-1][1] in (360.0, 335.0)                         # −10 + 370 (− 25 if fined)


def test_saturating_policy_takes_30_steps_without_risk():
    res = evaluate.evaluate(car_env.make, lambda s: np.clip((1.0 - s[:, 1:]) / 0.1, -1, 1), 5, seed=0)
    assert (res["lengths"] == 30).all() and (res["risky"] == 0).all()
    np.testing.assert_allclose(res["returns"], 70.0)           # 370 − 30·10


def test_truncation_at_400_steps_is_not_termination():
    _, out = run_actions([0.0] * 500)
    assert len(out) == 400
    assert out[-1][3] and not out[-1][2]
    assert all(o[1] == -10.0 for o in out)


# ------------------------------------------------------------------------------------------ reward distribution
def test_penalty_frequency_is_0_2_within_binomial_tolerance():
    env = car_env.make(max_steps=10 ** 6)
    env.reset(seed=123)
    env.v = 1.5                                                  # above the limit; hold the speed
    env.x = -1e9                                                 # far from the goal: never terminates
    n = 20_000
    pens = np.array([env.step(np.array([0.0]))[4]["penalty"] for _ in range(n)])
    assert set(np.unique(pens)) == {0.0, 25.0}
    p_hat = np.mean(pens > 0)
    assert abs(p_hat - 0.2) < 4 * np.sqrt(0.2 * 0.8 / n), p_hat  # 4 binomial std: fails with prob < 1e-4


def test_no_penalty_at_or_below_the_limit_and_seeded_bernoulli():
    env = car_env.make(max_steps=10 ** 6)
    env.reset(seed=0)
    env.x, env.v = -1e9, 1.0                                     # exactly at the limit: v > 1 is false
    assert all(env.step(np.array([0.0]))[4]["penalty"] == 0.0 for _ in range(1000))
    runs = [evaluate.evaluate(car_env.make, lambda s: np.ones((len(s), 1)), 50, seed=s)["returns"] for s in (3, 3, 4)]
    np.testing.assert_array_equal(runs[0], runs[1])              # same seed, same fines
    assert not np.array_equal(runs[0], runs[2])


def test_full_throttle_return_distribution_is_the_paper_binomial():
    res = evaluate.evaluate(car_env.make, lambda s: np.ones((len(s), 1)), 4000, seed=0)
    fines = (140.0 - res["returns"]) / 25.0                      # −230 + 370 − 25 K
    np.testing.assert_allclose(fines, np.round(fines))
    assert fines.max() <= 12
    assert abs(fines.mean() - 2.4) < 4 * np.sqrt(12 * 0.16 / 4000)
    s = evaluate.summary(res)                                    # paper: mean 79.8, CVaR 15.6
    assert abs(s["mean"] - 80.0) < 2.5 and abs(s["cvar_0.1"] - 15.9) < 6


def test_gymnasium_registration_and_spaces():
    env = gym.make(car_env.ENV_ID, disable_env_checker=True)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert env.action_space.shape == (1,) and env.action_space.low[0] == -1.0
    env.close()


def test_batched_rollouts_equal_one_by_one_and_record_trajectories():
    policy = lambda s: np.where(s[:, 1:] < 0.8 + 0.1 * np.sin(7 * s[:, :1]), 1.0, 0.3)
    batched = evaluate.rollouts([car_env.make() for _ in range(4)], policy, seed=11, record=True, gamma=0.9)
    for i in range(4):
        alone = evaluate.rollouts([car_env.make()], policy, seed=11 + i)
        for key in ("returns", "lengths", "risky", "penalties"):
            np.testing.assert_array_equal(batched[key][i], alone[key][0], err_msg=key)
    L = batched["lengths"]
    assert batched["obs"].shape == (4, L.max() + 1, 2) and batched["actions"].shape == (4, L.max(), 1)
    assert np.isfinite(batched["obs"][0, : L[0] + 1]).all()
    assert batched["obs"][0, L[0]:, 0].max() >= 2.5           # the last recorded state is at the goal
    assert (batched["discounted"] < batched["returns"]).all()


# ------------------------------------------------------------------------------------------ the CLI
def test_cli_quick_writes_results_json_and_figures(tmp_path, capsys):
    assert car_cli.main(["--quick", "--workers", "1", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["algorithms"]) == {"RAAC", "D4PG", "WCPG"}
    for entry in res["algorithms"].values():
        assert len(entry["per_seed"]) == 1
        assert set(entry["summary"]) == {"cvar_0.1", "mean", "risky_steps", "total_steps"}
        assert entry["summary"]["total_steps"]["mean"] >= 2
    for png in ("car_trajs.png", "returns.png", "quantiles.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    assert "traces" not in res and not (tmp_path / "policy_trace.png").exists()   # off by default
    out = capsys.readouterr().out
    assert "CVaR_0.1" in out and "79.8 (2)" in out                # the paper's D4PG mean beside ours
    assert "--quick is a pipeline check" in out and "not the paper's numbers" in out
    assert res["config"]["online_defaults"]["actor_delay"] < res["algorithms"]["RAAC"]["per_seed"][0]["updates"]


def test_trace_of_full_throttle_by_hand():
    t = car.trace(lambda s: np.ones(np.shape(s)[:-1] + (1,), np.float32))
    assert (t["total_steps"], t["risky_steps"], t["reached"]) == (24, 13, True)   # Table 2's D4PG counts
    assert t["policy"] == [1.0] * len(car.TRACE_V)


def test_cli_trace_records_the_policy_during_training(tmp_path):
    assert car_cli.main(["--quick", "--algos", "d4pg", "--workers", "1", "--out", str(tmp_path),
                     "--trace-every", "100"]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    tr = res["traces"]
    assert tr["x"] == 1.0 and len(tr["v"]) == len(car.TRACE_V)
    rows = tr["algorithms"]["D4PG"]["0"]
    assert [r["env_step"] for r in rows] == list(range(100, car.CarConfig.QUICK["env_steps"] + 1, 100))
    assert all(len(r["policy"]) == len(tr["v"]) and all(-1 <= a <= 1 for a in r["policy"]) for r in rows)
    # at step 100 (72 updates) the zero-initialised actor is still frozen: it coasts and never leaves rest ...
    assert rows[0]["policy"] == [0.0] * len(tr["v"]) and rows[0]["total_steps"] == 401 and not rows[0]["reached"]
    assert rows[-1]["policy"] != [0.0] * len(tr["v"])                # ... and by the end it has moved
    # the last trace is the final policy: its greedy episode has the evaluation's length (deterministic dynamics)
    assert rows[-1]["total_steps"] == res["algorithms"]["D4PG"]["per_seed"][0]["total_steps"]
    assert (tmp_path / "policy_trace.png").stat().st_size > 10_000
    # tracing draws nothing from the run's generator: the same run untraced ends with the same numbers
    assert car_cli.main(["--quick", "--algos", "d4pg", "--workers", "1", "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "results.json").read_text())
    assert plain["algorithms"]["D4PG"]["per_seed"][0] == {**res["algorithms"]["D4PG"]["per_seed"][0],
                                                          "train_seconds": plain["algorithms"]["D4PG"]
                                                          ["per_seed"][0]["train_seconds"]}


def test_cli_a_diverged_seed_lets_the_others_finish_and_names_it(tmp_path, monkeypatch, capsys):
    """One seed of a population diverges (NaN rewards in its batches): the other runs train to the end with the
    numbers they have without it and are written; then one line names the diverged run, exit status 1."""
    from tinyoraac.training import online
    argv = ["--algos", "raac", "d4pg", "--seeds", "0", "1", "--steps", "400", "--warmup", "200", "--episodes", "5",
            "--workers", "1"]
    assert car_cli.main(argv + ["--out", str(tmp_path / "clean")]) == 0
    clean = json.loads((tmp_path / "clean" / "results.json").read_text())
    real_sample = online.Run.sample

    def sample(run):          # RAAC seed 1's batches turn NaN after 100 updates: its critic loss is NaN
        batch = real_sample(run)
        raac = run.config.agent.distortion.spec == "cvar:0.1"      # not D4PG (oraac's agent too, neutral)
        if raac and run.config.agent.seed == 1 and run.state.step >= 100:
            batch = {**batch, "r": np.full_like(batch["r"], np.nan)}
        return batch
    monkeypatch.setattr(online.Run, "sample", sample)
    capsys.readouterr()
    assert car_cli.main(argv + ["--out", str(tmp_path / "nan")]) == 1
    out, err = capsys.readouterr()
    assert err.strip().count("\n") == 0 and "Traceback" not in err, err
    assert "error: 1 of 4 runs diverged" in err and "RAAC seed 1: training diverged" in err and "nan" in err, err
    assert "Table 2" in out                                            # the others' table is printed ...
    res = json.loads((tmp_path / "nan" / "results.json").read_text())   # ... and written
    assert [(d["algo"], d["seed"]) for d in res["diverged"]] == [("raac", 1)] and "diverged" not in clean
    strip = lambda rows: [{k: v for k, v in r.items() if k != "train_seconds"} for r in rows]
    assert strip(res["algorithms"]["RAAC"]["per_seed"]) == strip(clean["algorithms"]["RAAC"]["per_seed"][:1])
    assert strip(res["algorithms"]["D4PG"]["per_seed"]) == strip(clean["algorithms"]["D4PG"]["per_seed"])
    assert (tmp_path / "nan" / "car_trajs.png").stat().st_size > 10_000


def test_cli_rejects_unknown_algorithm_with_the_valid_ones(capsys):
    assert car_cli.main(["--algos", "ddpg", "--quick"]) == 2
    err = capsys.readouterr().err
    assert "ddpg" in err and "raac" in err and "wcpg" in err


def test_cli_set_overrides_reach_every_run(tmp_path):
    assert car_cli.main(["--quick", "--algos", "d4pg", "--workers", "1", "--out", str(tmp_path),
                     "--set", "mu=0.05", "--set", "actor_hidden=[16, 16]"]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["config"]["online"] == {"mu": 0.05, "actor_hidden": [16, 16]}
    assert res["config"]["online_defaults"]["agent"]["mu"] == 0.05             # the agent's settings, by name
    assert res["config"]["online_defaults"]["agent"]["actor_hidden"] == [16, 16]


@pytest.mark.parametrize("item, words", [("bogus=1", ["bogus", "noise", "mu"]),
                                         ("noise=fast", ["noise", "a number"]),
                                         ("actor_zero_init=3", ["actor_zero_init", "true or false"]),
                                         ("mu", ["KEY=VALUE"])])
def test_cli_set_rejects_bad_overrides_by_name(item, words, capsys):
    assert car_cli.main(["--quick", "--set", item]) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err


def test_critic_probe_targets_match_the_exact_returns():
    """benchmarks/car_critic_probe.py: its n-step targets are the car's; with n = 400 they are the full return."""
    import importlib.util
    from pathlib import Path
    from tinyoraac.experiments import car_exact
    path = Path(__file__).parents[2] / "benchmarks" / "car_critic_probe.py"
    spec = importlib.util.spec_from_file_location("car_critic_probe", path)
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    rng = np.random.default_rng(3)
    full, one = probe.transitions(np.random.default_rng(3), 40, 400), probe.transitions(rng, 40, 1)
    x, v = full["s"][:, 0] * probe.S_STD[0] + probe.S_MEAN[0], full["s"][:, 1] * probe.S_STD[1] + probe.S_MEAN[1]
    for i in range(40):   # the Monte-Carlo target = car_exact's own path of (first action, then coasting)
        base, weights, T = car_exact.path(probe.coast, float(x[i]), float(v[i]), first=float(full["a"][i, 0]))
        assert full["base"][i] == pytest.approx(base, abs=1e-3) and full["fined"][i] == pytest.approx(weights)
        assert full["disc"][i] == (0.0 if T < 400 else pytest.approx(0.99 ** 400))   # goal: no bootstrap
    assert np.all((one["disc"] == 0.99) | (one["disc"] == 0.0))      # 1 step: γ, or 0 at the goal
    assert np.allclose(one["base"][one["disc"] > 0], -10.0)
    rows = probe.report(probe.train(rng, one, updates=3))
    assert rows[0.95]["exact_cvar"] - rows[1.05]["exact_cvar"] == pytest.approx(150, abs=1)


def test_bench_car_prints_a_row_per_agent():
    """benchmarks/bench_car.py --quick runs and prints positive milliseconds for the three agents."""
    import subprocess
    import sys
    from pathlib import Path
    path = Path(__file__).parents[2] / "benchmarks" / "bench_car.py"
    out = subprocess.run([sys.executable, str(path), "--quick"], capture_output=True, text=True, check=True).stdout
    rows = {line.split()[0]: [float(x) for x in line.split()[1:4]] for line in out.splitlines()
            if line.split() and line.split()[0] in ("raac", "d4pg", "wcpg")}
    assert set(rows) == {"raac", "d4pg", "wcpg"}, out
    assert all(x > 0 for r in rows.values() for x in r), out
    assert "BLAS threads: " in out and "load average" in out
