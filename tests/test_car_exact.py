"""The exact car analysis (tinyoraac/car_exact.py) against hand-worked numbers and the simulated env."""
import math

import numpy as np
import pytest

from tinyoraac import car_exact as ce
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


def test_too_many_fines_is_a_clear_error():
    with pytest.raises(TinyOraacError, match="fined steps"):
        ce.distribution(0.0, np.ones(30))
