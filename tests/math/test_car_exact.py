"""The exact car analysis (tinyoraac/car_exact.py) against hand-worked numbers and the simulated env."""
import math

import numpy as np
import pytest

from tinyoraac import car_exact as car_exact_cli
from tinyoraac.experiments import car_exact as ce
from tinyoraac.envs import car as car_env
from tinyoraac.utils import TinyOraacError


def test_full_throttle_by_hand():
    # x_t = 0.005 t², goal at T = 23; fined states s_11..s_22 (12 Bernoullis), see envs/car.py
    s = ce.stats(ce.full_throttle, gamma=1.0)
    assert (s["T"], s["fined"]) == (23, 12)
    assert s["mean"] == pytest.approx(-230 + 370 - 25 * 12 * 0.2)
    # CVaR_0.1 of 140 − 25·Bin(12, 0.2) by hand: the worst 10 % of the binomial's mass
    pmf = [math.comb(12, k) * 0.2 ** k * 0.8 ** (12 - k) for k in range(13)]
    left, acc = 0.1, 0.0
    for k in range(12, -1, -1):          # most fines first
        take = min(pmf[k], left)
        acc, left = acc + take * (140 - 25 * k), left - take
    assert s["cvar"] == pytest.approx(acc / 0.1, abs=1e-9)
    assert s["cvar"] == pytest.approx(15.9, abs=0.05)


def test_saturating_policy_is_riskless_and_a_fixed_point():
    s = ce.stats(ce.saturate, gamma=1.0)
    assert (s["T"], s["fined"], s["mean"], s["cvar"]) == (30, 0, 70.0, 70.0)
    rows = ce.improvement(ce.saturate, actions=np.linspace(-1, 1, 5))
    assert max(r["gain"] for r in rows) < 1e-9


def test_full_throttle_is_not_a_fixed_point_of_exact_cvar_improvement():
    rows = ce.improvement(ce.full_throttle, actions=np.array([0.0, 0.5, 1.0]))
    better = {round(r["v"], 2): r for r in rows if r["gain"] > 1e-6}
    assert set(better) == {0.9, 1.0}                       # only just below the limit
    assert all(r["best_a"] == 0.0 and 7.0 < r["gain"] < 9.0 for r in better.values())


def test_distribution_matches_the_simulated_env():
    rng = np.random.default_rng(0)
    vals, probs = ce.distribution(*ce.path(ce.full_throttle, gamma=1.0)[:2])
    assert probs.sum() == pytest.approx(1.0)
    env, returns = car_env.make(), []
    for i in range(400):
        env.reset(seed=int(rng.integers(2 ** 31)))
        total, done = 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(np.ones(1, np.float32))
            total, done = total + r, term or trunc
        returns.append(total)
    assert set(np.round(returns, 6)) <= set(np.round(vals, 6))
    mean, sd = float(np.dot(vals, probs)), float(np.sqrt(np.dot((vals - np.dot(vals, probs)) ** 2, probs)))
    assert abs(np.mean(returns) - mean) < 4 * sd / np.sqrt(len(returns))


def test_cvar_of_a_two_point_distribution():
    assert ce.cvar(np.array([-10.0, 5.0]), np.array([0.05, 0.95]), 0.1) == pytest.approx((-10 * 0.05 + 5 * 0.05) / 0.1)


@pytest.mark.parametrize("alpha", [0.1, 0.25, 0.37, 1.0])
def test_the_cvar_of_atoms_of_equal_mass_is_the_samples_empirical_cvar(alpha):
    """metrics.distribution_cvar (car_exact's, plots.car's) against metrics.cvar of the same sample."""
    from tinyoraac import metrics
    x = np.sort(np.random.default_rng(3).normal(size=37))
    assert metrics.distribution_cvar(x, np.full(37, 1 / 37), alpha) == pytest.approx(metrics.cvar(x, alpha), abs=1e-12)


def test_too_many_fines_is_a_clear_error():
    with pytest.raises(TinyOraacError, match="fined steps"):
        ce.distribution(0.0, np.ones(30))


def test_policy_families_by_hand():
    # hold(1) is the saturating policy; constant(1) is full throttle
    assert ce.stats(ce.hold(1.0), gamma=1.0) == ce.stats(ce.saturate, gamma=1.0)
    assert ce.stats(ce.constant(1.0), gamma=1.0) == ce.stats(ce.full_throttle, gamma=1.0)
    # constant throttle 0.6: x_t = 0.003 t², goal at t = ⌈√833.3⌉ = 29; v_t = 0.06 t > 1 from t = 17,
    # so s_17..s_28 are fined: 12 Bernoullis (v is tested before each step)
    s = ce.stats(ce.constant(0.6), gamma=1.0)
    assert (s["T"], s["fined"]) == (29, 12)
    assert s["mean"] == pytest.approx(-290 + 370 - 25 * 12 * 0.2)
    fam = ce.families(gamma=1.0)
    assert fam["hold"][1.0]["cvar"] == 70.0 and fam["hold"][1.1]["fined"] > 0


def test_exact_action_value_is_a_step_function_of_the_action():
    # Z^π(s, a) depends on a only through integers (arrival step, fined steps): ∂/∂a = 0 almost everywhere.
    # At (0.5, 0.95) under the saturating policy: a ≤ 0.5 keeps v' ≤ 1 (no fine), a > 0.5 crosses the limit
    # for one step (one Bernoulli(0.2) fine of 25: CVaR_0.1 falls by the whole fine, discounted once).
    actions = np.linspace(-1, 1, 201)
    prof = ce.action_profile(ce.saturate, 0.5, 0.95, actions, gamma=1.0)
    assert len(np.unique(prof.round(6))) <= 4
    assert np.mean(np.diff(prof) == 0) > 0.95
    below, above = prof[actions <= 0.5].max(), prof[actions > 0.55].max()
    assert below - above == pytest.approx(25.0, abs=10.0 + 1e-9)


def test_the_saturating_policy_is_a_fixed_point_for_the_mean_too():
    # what separates RAAC from D4PG in Table 2 is not the fixed points of exact per-state improvement
    assert max(r["gain"] for r in ce.improvement(ce.saturate, np.linspace(-1, 1, 5), key="mean")) < 1e-9
    rows = ce.improvement(ce.full_throttle, np.array([0.0, 0.5, 1.0]), key="mean")
    better = {round(r["v"], 2): r["gain"] for r in rows if r["gain"] > 1e-6}
    assert set(better) == {0.9, 1.0} and all(0 < g < 8.0 for g in better.values())   # one fine's mean is 5


@pytest.mark.long(55)
def test_cli_prints_both_objectives_and_the_families(capsys):
    car_exact_cli.main([])
    out = capsys.readouterr().out
    assert out.count("0 of 30 states improve") == 2            # saturating policy: CVaR and mean
    assert out.count("2 of 23 states improve") == 2            # full throttle: CVaR and mean
    assert "constant(c)" in out and "hold(c)" in out and "3 distinct CVaR values" in out
