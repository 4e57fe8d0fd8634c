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
                             vae_hidden=(32,), batch_size=64, **kw)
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
