"""The trade-off checks of the datasets (data/tradeoff.py): hand-worked tails, per-step gains, the reference policies."""
import numpy as np
import pytest

from tinyoraac.data import tradeoff
from tinyoraac.envs.mujoco import MAIN_DATASETS, PAPER_DATASETS, RiskSpec
from tinyoraac.utils import TinyOraacError


def test_tail_penalty_by_hand():
    """γ = 0.5: H = 2 steps, penalties 0, c (first), c/2 (second), 3c/2 (both) with probabilities .81, .09, .09,
    .01 for p = 0.1. The worst 10 %: 3c/2 (mass .01) and c (mass .09), so CVaR_0.1 = (.015 + .09) c / .1."""
    risk = RiskSpec(0, 0.0, penalty=40.0, prob=0.1)
    assert tradeoff.tail_penalty(risk, gamma=0.5) == pytest.approx(1.05 * 40.0)
    # a fractional boundary: α = 0.05 takes .01 of 3c/2 and .04 of c
    assert tradeoff.tail_penalty(risk, gamma=0.5, alpha=0.05) == pytest.approx((0.01 * 60 + 0.04 * 40) / 0.05)


def test_tail_penalty_matches_monte_carlo_at_gamma_0_9():
    risk = RiskSpec(0, 0.0, penalty=70.0, prob=0.02)
    rng = np.random.default_rng(0)
    pen = 70.0 * (rng.random((400_000, 10)) < 0.02) @ 0.9 ** np.arange(10)      # (n,) discounted penalties
    worst = np.sort(pen)[::-1][:40_000]
    assert tradeoff.tail_penalty(risk) == pytest.approx(worst.mean(), rel=0.02)
    with pytest.raises(TinyOraacError, match="horizon"):
        tradeoff.tail_penalty(risk, gamma=0.99)


def _synthetic(x, r_bar, risk):
    n = len(x)
    obs = np.zeros((n, 2), np.float32)
    obs[:, 0] = x
    return {"next_observations": obs, "rewards_bar": np.asarray(r_bar, np.float32),
            "risky": np.asarray(x) > risk.threshold, "metadata": {"name": "toy", "risk": risk.to_dict()}}


def test_per_step_gain_cost_ratio_and_tail_by_hand():
    risk = RiskSpec(0, 1.0, penalty=40.0, prob=0.1)                  # c·p = 4
    ds = _synthetic(np.r_[np.full(10, 2.0), np.full(30, 0.0)], np.r_[np.full(10, 9.0), np.full(30, 3.0)], risk)
    t = tradeoff.per_step(ds)
    assert t["gain"] == 6.0 and t["expected_penalty"] == pytest.approx(4.0)
    assert t["ratio"] == pytest.approx(4 / 6) and t["pays_on_average"] and t["risky_fraction"] == 0.25
    assert t["horizon"] == 10 and t["horizon_gain"] == pytest.approx(6.0 * (1 - 0.9 ** 10) / 0.1)
    assert t["heavy_tail"] == (t["horizon_tail_penalty"] > t["horizon_gain"])
    costly = tradeoff.per_step(_synthetic(ds["next_observations"][:, 0], ds["rewards_bar"],
                                          RiskSpec(0, 1.0, penalty=70.0, prob=0.1)))
    assert not costly["pays_on_average"] and costly["ratio"] == pytest.approx(7 / 6)
    with pytest.raises(TinyOraacError, match="both kinds"):
        tradeoff.per_step(_synthetic(np.zeros(5), np.ones(5), risk))


def test_the_design_rule_holds_for_every_main_dataset_in_the_registry():
    """ρ = c·p / gain is checked on the data (docs); here: every main dataset penalises rarely (p ≤ 0.05) with a
    10-step tail far above its expectation, and every paper variant keeps the paper's p = 0.1."""
    for spec in MAIN_DATASETS.values():
        assert spec.risk.prob <= 0.05 and len(spec.reference) == 2
        assert tradeoff.tail_penalty(spec.risk) > 3 * spec.risk.penalty * spec.risk.prob * 10
    assert all(s.risk.prob == 0.1 and not s.reference for s in PAPER_DATASETS.values())


def test_reference_check_refuses_a_one_policy_dataset_and_bad_budgets():
    with pytest.raises(TinyOraacError, match="one behaviour policy"):
        tradeoff.reference_check("hopper-medium-paper")
    with pytest.raises(TinyOraacError, match="episodes"):
        tradeoff.reference_check("halfcheetah-medium", episodes=1)


def test_reference_check_orders_the_behaviours_on_a_small_budget():
    """halfcheetah-expert on 60 episodes each (the docs run 500): the riskier gait (the expert) has the higher
    mean and the lower CVaR_0.1; the errors are bootstrap errors of the episodes, and ``passes`` applies the
    2-standard-error rule to them; the same seed gives the same numbers."""
    c = tradeoff.reference_check("halfcheetah-expert", episodes=60)
    s, r = c["safer"], c["riskier"]
    assert s["policy"] == "halfcheetah-cap3" and r["policy"] == "halfcheetah-expert"
    assert r["mean"] > s["mean"] and r["cvar_0.1"] < s["cvar_0.1"] and r["risky_steps"] > 10 * s["risky_steps"]
    assert c["d_mean"] == pytest.approx(r["mean"] - s["mean"])
    assert c["se_d_mean"] == pytest.approx(np.hypot(s["se_mean"], r["se_mean"])) and 0 < s["se_mean"] < 50
    assert c["passes"] == (c["d_mean"] > 2 * c["se_d_mean"] and -c["d_cvar_0.1"] > 2 * c["se_d_cvar_0.1"])
    assert s["full_episodes"] == r["full_episodes"] == 1.0             # HalfCheetah never ends early
    again = tradeoff.reference_check("halfcheetah-expert", episodes=60)
    assert again["d_cvar_0.1"] == c["d_cvar_0.1"] and again["se_d_mean"] == c["se_d_mean"]
