"""WCPG (wcpg.py): the Gaussian CVaR, the moment Bellman targets, a learning check, and O-WCPG's plumbing."""
import autograd
import numpy as np
import pytest

from tinyoraac.baselines import wcpg
from tinyoraac.lib.normal import normal_ppf
from tinyoraac.metrics import cvar
from tinyoraac.utils import TinyOraacError

F = np.float32


def test_cvar_factor_closed_form():
    # φ(Φ⁻¹(0.1))/0.1 with Φ⁻¹(0.1) = −1.2815515655: φ = exp(−0.821187)/√(2π) = 0.1754983
    assert wcpg.cvar_factor(0.1) == pytest.approx(1.754983, abs=1e-5)
    assert wcpg.cvar_factor(1.0) == pytest.approx(0.0, abs=1e-9)      # CVaR_1 is the mean


@pytest.mark.parametrize("alpha", [0.05, 0.1, 0.25])
def test_gaussian_cvar_matches_monte_carlo(alpha):
    mu, sigma = 3.0, 2.0
    q, m = np.array([mu], F), np.array([mu ** 2 + sigma ** 2], F)
    closed = float(wcpg.gaussian_cvar(q, m, alpha)[0])
    x = mu + sigma * np.random.default_rng(0).standard_normal(400_000)
    assert closed == pytest.approx(cvar(x, alpha), abs=0.03)
    # and by Acerbi's formula on the exact quantile function: (1/α)∫_0^α (μ + σΦ⁻¹(u)) du
    u = (np.arange(200_000) + 0.5) / 200_000 * alpha
    assert closed == pytest.approx(mu + sigma * normal_ppf(u).mean(), abs=1e-3)


def test_gaussian_cvar_floors_negative_variance_and_keeps_float32_gradients():
    q, m = np.array([1.0, 2.0], F), np.array([0.5, 4.0], F)           # M < Q² and M = Q²: σ = √floor
    out = wcpg.gaussian_cvar(q, m, 0.1)
    np.testing.assert_allclose(out, q - np.sqrt(wcpg.VAR_FLOOR) * wcpg.cvar_factor(0.1), rtol=1e-5)
    g = autograd.grad(lambda qq: np.sum(wcpg.gaussian_cvar(qq, np.array([5.0, 8.0], F), 0.1)))(q)
    assert g.dtype == np.float32 and np.all(np.isfinite(g))


def test_bellman_targets_hand_worked():
    r, q2, m2 = np.array([2.0, 2.0], F), np.array([3.0, 3.0], F), np.array([10.0, 10.0], F)
    d = np.array([0.0, 1.0], F)
    y_q, y_m = wcpg.bellman_targets(r, d, q2, m2, gamma=0.5)
    # live: y_Q = 2 + 0.5·3 = 3.5; y_M = 2² + 2·0.5·2·3 + 0.25·10 = 4 + 6 + 2.5 = 12.5; terminal: r, r²
    np.testing.assert_allclose(y_q, [3.5, 2.0])
    np.testing.assert_allclose(y_m, [12.5, 4.0])
    # a deterministic return has zero variance at the fixed point: G = r/(1−γ), M = G²
    G = 2.0 / (1 - 0.5)
    y_q, y_m = wcpg.bellman_targets(r[:1], d[:1], np.array([G], F), np.array([G * G], F), 0.5)
    np.testing.assert_allclose([y_q[0], y_m[0]], [G, G * G])


def _state(use_vae=False, **kw):
    cfg = wcpg.Config.preset("cpu", "o-wcpg" if use_vae else "wcpg", critic_width=32, actor_hidden=(32,),
                             vae_hidden=(32,), batch_size=64, **{"critic_first": 0, **kw})  # the actor from step 0
    return wcpg.init(cfg, 2, 1, -1.0, 1.0, np.random.default_rng(0))


def test_critic_learns_mean_and_std_of_a_bernoulli_reward():
    st, rng = _state(lr_critic=3e-3), np.random.default_rng(1)
    B = 64
    for _ in range(600):                                 # one-step episodes: r = −1 with prob 0.2, else 0
        batch = {"s": rng.normal(size=(B, 2)).astype(F), "a": rng.uniform(-1, 1, (B, 1)).astype(F),
                 "r": -(rng.random(B) < 0.2).astype(F), "s2": np.zeros((B, 2), F), "d": np.ones(B, F)}
        wcpg.update(st, batch, rng)
    mu, sd = wcpg.gaussian(st, rng.normal(size=(200, 2)), rng.uniform(-1, 1, (200, 1)))
    assert abs(np.mean(mu) + 0.2) < 0.05 and abs(np.mean(sd) - 0.4) < 0.08, (np.mean(mu), np.mean(sd))
    z = wcpg.quantiles(st, np.zeros((1, 2)), np.zeros((1, 1)), np.array([[0.1, 0.5, 0.9]]))
    assert z[0, 0] < z[0, 1] < z[0, 2]


def test_o_wcpg_reuses_the_vae_and_perturbation_actor():
    st, rng = _state(use_vae=True), np.random.default_rng(2)
    assert set(st.params) == {"critic", "actor", "vae"} and st.params["vae"]
    B = 64
    batch = {"s": rng.normal(size=(B, 2)).astype(F), "a": rng.uniform(-1, 1, (B, 1)).astype(F),
             "r": rng.normal(size=B).astype(F), "s2": rng.normal(size=(B, 2)).astype(F), "d": np.zeros(B, F)}
    _, m = wcpg.update(st, batch, rng)
    assert {"vae_loss", "critic_loss", "actor_loss"} <= set(m)
    a = wcpg.act(st, rng.normal(size=(5, 2)))
    assert a.shape == (5, 1) and np.all(np.abs(a) <= 1)


def test_config_errors_are_helpful():
    with pytest.raises(TinyOraacError, match="wcpg"):
        wcpg.Config.preset("cpu", "wcgp")
    with pytest.raises(TinyOraacError, match="alpha"):
        wcpg.Config(alpha=0.0)


# ------------------------------------------------------------------------------------------ the variance critic
def test_softplus_is_log1p_exp_and_keeps_float32_gradients():
    from tinyoraac import nn
    x = np.array([-30.0, -2.0, 0.0, 1.5, 40.0], F)
    np.testing.assert_allclose(nn.softplus(x), np.logaddexp(0.0, x.astype(np.float64)), rtol=1e-6, atol=1e-12)
    g = autograd.grad(lambda z: np.sum(nn.softplus(z)))(x)
    np.testing.assert_allclose(g, 1 / (1 + np.exp(-x.astype(np.float64))), rtol=1e-5, atol=1e-12)  # the sigmoid
    assert g.dtype == np.float32


def test_variance_targets_hand_worked():
    r, q_sa, q2, v2 = (np.array([2.0, 2.0], F), np.array([4.0, 1.0], F), np.array([3.0, 3.0], F),
                       np.array([8.0, 8.0], F))
    y = wcpg.variance_targets(r, np.array([0.0, 1.0], F), q_sa, q2, v2, gamma=0.5)
    # live: δ = 2 + 0.5·3 − 4 = −0.5, y = 0.25 + 0.25·8 = 2.25; terminal: δ = 2 − 1 = 1, y = 1
    np.testing.assert_allclose(y, [2.25, 1.0])


def test_the_variance_critic_learns_a_bernoulli_rewards_std():
    st, rng = _state(lr_critic=3e-3, variance="critic"), np.random.default_rng(1)
    assert set(st.params["critic"]) == {"q", "v"}
    for _ in range(600):                                 # one-step episodes: r = −1 with prob 0.2, else 0
        batch = {"s": rng.normal(size=(64, 2)).astype(F), "a": rng.uniform(-1, 1, (64, 1)).astype(F),
                 "r": -(rng.random(64) < 0.2).astype(F), "s2": np.zeros((64, 2), F), "d": np.ones(64, F)}
        wcpg.update(st, batch, rng)
    mu, sd = wcpg.gaussian(st, rng.normal(size=(200, 2)), rng.uniform(-1, 1, (200, 1)))
    assert abs(np.mean(mu) + 0.2) < 0.05 and abs(np.mean(sd) - 0.4) < 0.08, (np.mean(mu), np.mean(sd))


def _evaluate_chain(variance: str, steps: int = 6000, seed: int = 0):
    """Policy evaluation of a 12-step chain of fines, k = 0..11: r_k = −0.25 with probability 0.2 (the car's fine
    of 25 in its 0.01 reward units), terminal after k = 11, γ = 0.99. Trained with the module's own targets and
    loss; returns Q and σ² at every k, (12,) each."""
    from tinyoraac import nn
    rng, gamma, K = np.random.default_rng(seed), 0.99, 12
    critic = wcpg.init_moments(rng, 1, 1, 32, variance)
    target, opt = nn.tree_copy(critic), nn.Adam(critic, 3e-3)
    obs = lambda k: (k / K).astype(F)[:, None]                                   # (B, 1) the step as a state
    zero = np.zeros((128, 1), F)
    for _ in range(steps):
        k = rng.integers(0, K, 128)
        s, s2, d = obs(k), obs(k + 1), (k == K - 1).astype(F)
        r = (-0.25 * (rng.random(128) < 0.2)).astype(F)
        q2, m2 = wcpg.moments(target, s2, zero)
        y_q, y_m = wcpg.bellman_targets(r, d, q2, m2, gamma)
        if variance == "critic":
            y_m = wcpg.variance_targets(r, d, wcpg.moments(target, s, zero)[0], q2, m2, gamma)
        nn.adam_step(opt, critic, wcpg.critic_loss, s, zero, y_q, y_m)
        nn.polyak(target, critic, 0.05)
    q, second = wcpg.moments(critic, obs(np.arange(K)), np.zeros((K, 1), F))
    return q, wcpg.variance_of(critic, q, second)


def test_the_variance_critic_learns_a_binomial_returns_variance():
    """The discounted return from step k is −0.25 Σ_{j≥k} γ^{j−k} B_j, B_j ~ Bernoulli(0.2): exactly mean
    −0.05 Σ γ^i and variance 0.25² · 0.16 · Σ γ^{2i} (i < 12 − k). A Monte Carlo of 200,000 chains agrees with that
    closed form, and the variance critic with both, within 15 % at every step."""
    gamma, K = 0.99, 12
    n = K - np.arange(K)                                                       # steps left
    mean = np.array([-0.05 * sum(gamma ** i for i in range(m)) for m in n])
    var = np.array([0.0625 * 0.16 * sum(gamma ** (2 * i) for i in range(m)) for m in n])
    fines = np.random.default_rng(5).random((200_000, K)) < 0.2
    G0 = -0.25 * (fines * gamma ** np.arange(K)).sum(1)
    assert abs(G0.mean() - mean[0]) < 0.003 and abs(G0.var() / var[0] - 1) < 0.02    # the closed form, checked
    q, v = _evaluate_chain("critic")
    np.testing.assert_allclose(q, mean, atol=0.03)
    np.testing.assert_allclose(v, var, rtol=0.15)
    assert np.all(v > 10 * wcpg.VAR_FLOOR)                                       # never at the floor
