"""The IQN critic and the quantile Huber loss: hand-worked cases, shapes, reduction, and gradients."""
import itertools

import autograd.numpy as anp
import numpy as np
import pytest
from autograd import grad

from tinyoraac import critic as C

B, N, NP, S, A = 5, 3, 7, 4, 2  # deliberately all different


@pytest.mark.parametrize("delta, tau, kappa, expected", [
    (0.5, 0.3, 1.0, 0.3 * 0.5 ** 2 / 2),       # quadratic branch, δ > 0: weight τ
    (-0.5, 0.9, 1.0, 0.1 * 0.5 ** 2 / 2),      # quadratic branch, δ < 0: weight 1 − τ
    (-2.0, 0.3, 1.0, 0.7 * (2.0 - 0.5)),       # linear branch, δ < 0
    (3.0, 0.9, 2.0, 0.9 * (3.0 - 1.0)),        # linear branch with κ = 2
    (1.5, 0.5, 2.0, 0.5 * 1.5 ** 2 / 4),       # |δ| ≤ κ = 2: δ²/(2κ)
    (1.0, 0.2, 1.0, 0.2 * 0.5),                # the boundary |δ| = κ: both branches agree
    (0.0, 0.7, 1.0, 0.0),
])
def test_quantile_huber_hand_worked(delta, tau, kappa, expected):
    out = C.quantile_huber(np.array([[[delta]]]), np.array([[tau]]), kappa)
    assert out.shape == (1, 1, 1)
    assert out[0, 0, 0] == pytest.approx(expected, rel=1e-12)


def test_td_error_sign_convention_and_shape():
    target = np.arange(B * NP, dtype=float).reshape(B, NP)
    z = np.arange(B * N, dtype=float).reshape(B, N) * 10
    delta = C.td_errors(target, z)
    assert delta.shape == (B, N, NP)
    for b, i, j in itertools.product(range(B), range(N), range(NP)):
        assert delta[b, i, j] == target[b, j] - z[b, i]  # δ = target − prediction (eq. 2)


def test_the_indicator_is_a_constant_in_the_gradient():
    rng = np.random.default_rng(0)
    delta, tau, kappa = rng.normal(scale=2, size=(B, N, NP)), rng.uniform(size=(B, N)), 1.3
    g = grad(lambda d: anp.sum(C.quantile_huber(d, tau, kappa)))(delta)
    h_prime = np.where(np.abs(delta) <= kappa, delta / kappa, np.sign(delta))
    np.testing.assert_allclose(g, np.abs(tau[:, :, None] - (delta < 0)) * h_prime, rtol=1e-12)


def _setup(seed=0, d=8):
    rng = np.random.default_rng(seed)
    params = C.init_critic(rng, S, A, d=d, f_hidden=6)
    s, a = rng.normal(size=(B, S)).astype("f4"), rng.uniform(-1, 1, (B, A)).astype("f4")
    tau = rng.uniform(size=(B, N)).astype("f4")
    return params, s, a, tau, rng


def test_critic_shapes_and_embedding_once_per_sample():
    params, s, a, tau, _ = _setup()
    z = C.critic(params, s, a, tau)
    assert z.shape == (B, N) and z.dtype == np.float32
    assert C.embed_sa(params, s, a).shape == (B, 8)
    assert C.cosine_features(tau).shape == (B, N, C.N_COS)
    # each sample's quantiles depend on that sample only: evaluating one row alone gives the same values
    np.testing.assert_allclose(C.critic(params, s[2:3], a[2:3], tau[2:3]), z[2:3], rtol=1e-5)


def test_cosine_features_follow_the_appendix():
    feats = C.cosine_features(np.array([[0.25]]), n_cos=3)
    np.testing.assert_allclose(feats[0, 0], np.cos(np.pi * np.array([1, 2, 3]) * 0.25), atol=1e-6)


def test_critic_loss_reduction_matches_an_explicit_loop():
    params, s, a, tau, rng = _setup()
    target = rng.normal(size=(B, NP)).astype("f4")
    kappa = 0.7
    z = C.critic(params, s, a, tau)
    total = 0.0
    for b, i, j in itertools.product(range(B), range(N), range(NP)):
        dlt = float(target[b, j] - z[b, i])
        hub = dlt ** 2 / (2 * kappa) if abs(dlt) <= kappa else abs(dlt) - kappa / 2
        total += abs(float(tau[b, i]) - (dlt < 0)) * hub
    expected = total / (B * N * NP)  # E_batch[(1/(N·N')) Σ_i Σ_j L_κ] (eq. 4)
    assert float(C.critic_loss(params, s, a, tau, target, kappa)) == pytest.approx(expected, rel=1e-5)


def test_quantile_regression_recovers_quantiles():
    """Minimising E[L_κ(y − q; τ)] over q gives the τ-quantile of y (small κ): the loss's whole point."""
    y = np.random.default_rng(3).exponential(size=5_000)
    taus = np.array([0.1, 0.5, 0.9])
    q = np.zeros(3)
    loss = lambda q: anp.sum(C.quantile_huber((y[None, None, :] - q[None, :, None]), taus[None, :], 0.01))
    for t in range(1500):
        q = q - 2.0 / y.size * grad(loss)(q)
    np.testing.assert_allclose(q, np.quantile(y, taus), atol=0.02)        # the sample's quantiles
    np.testing.assert_allclose(q, -np.log(1 - taus), atol=0.1)            # the exponential's


def test_the_papers_merge_width_n_16():
    """Appendix: m_sa has n = 16 units and ψ_τ maps to R^n, so the product u₁ ⊙ u₂ is 16 wide (paper preset)."""
    rng = np.random.default_rng(0)
    params = C.init_critic(rng, S, A, d=32, f_hidden=6, merge=16)
    assert params["m_sa"]["W"].shape == (64, 16) and params["psi_tau"]["W"].shape == (C.N_COS, 16)
    assert params["f"][0]["W"].shape == (16, 6)
    s, a, tau = rng.normal(size=(B, S)), rng.uniform(-1, 1, (B, A)), rng.uniform(size=(B, N))
    assert C.critic(params, s, a, tau).shape == (B, N)
    from tinyoraac import oraac
    assert oraac.Config.preset("paper").critic_merge == 16 and oraac.Config().critic_merge is None
