"""BEAR (bear.py): the MMD estimate against closed forms and a double loop, the dual step's sign, the soft-clipped
target by hand, gradient checks, float32 tracing, determinism, resume, divergence, and a short offline run."""
import dataclasses

import autograd
import numpy as np
import pytest
from autograd.test_util import check_grads

from tinyoraac import data, nn, oraac
from tinyoraac.baselines import bear
from tinyoraac.experiments import offline
from tinyoraac.utils import TinyOraacError

from conftest import assert_float32_throughout  # tests/conftest.py

F = np.float32
B, N, S, A = 4, 3, 3, 2
LOW, HIGH = -np.ones(A, F), np.ones(A, F)


# ------------------------------------------------------------------------------------------ the MMD estimate
@pytest.mark.parametrize("kind", ["laplacian", "gaussian"])
def test_mmd_of_identical_samples_is_the_jitter_alone(kind):
    x = np.random.default_rng(0).normal(size=(B, 5, A)).astype(F)
    np.testing.assert_allclose(bear.mmd(x, x, kind, 10.0), np.sqrt(bear.MMD_JITTER), rtol=1e-3)


@pytest.mark.parametrize("kind, k_pq", [("laplacian", np.exp(-(1 + 2) / (2 * 10.0))),      # ‖p − q‖₁ = 3
                                        ("gaussian", np.exp(-(1 + 4) / (2 * 10.0)))])      # ‖p − q‖² = 5
def test_mmd_of_two_point_masses_is_the_kernel_closed_form(kind, k_pq):
    x = np.zeros((1, 4, A), F)                          # δ_p, p = (0, 0), four samples
    y = np.tile(np.array([1.0, 2.0], F), (1, 3, 1))     # δ_q, q = (1, 2), three samples
    # MMD² = k(p,p) + k(q,q) − 2k(p,q) = 2 − 2k(p,q)
    expected = np.sqrt(2 - 2 * k_pq + bear.MMD_JITTER)
    np.testing.assert_allclose(bear.mmd(x, y, kind, 10.0), [expected], rtol=1e-5)


def _k(u, v, kind, sigma):
    d = np.abs(u - v).sum() if kind == "laplacian" else ((u - v) ** 2).sum()
    return np.exp(-d / (2 * sigma))


@pytest.mark.parametrize("kind", ["laplacian", "gaussian"])
def test_mmd_is_the_biased_estimate_of_a_direct_double_loop(kind):
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(2, 4, A)), rng.normal(1.0, 2.0, size=(2, 6, A))   # n = 4, m = 6
    got = bear.mmd(x, y, kind, 2.0)
    for b in range(2):
        kxx = np.mean([[_k(u, v, kind, 2.0) for v in x[b]] for u in x[b]])   # diagonal included (biased)
        kyy = np.mean([[_k(u, v, kind, 2.0) for v in y[b]] for u in y[b]])
        kxy = np.mean([[_k(u, v, kind, 2.0) for v in y[b]] for u in x[b]])
        assert got[b] == pytest.approx(np.sqrt(kxx + kyy - 2 * kxy + bear.MMD_JITTER), rel=1e-10)
        n, m = 4, 6   # the unbiased estimate (diagonals left out) is a different number: the choice matters
        kxx_u = (kxx * n * n - n) / (n * (n - 1))
        kyy_u = (kyy * m * m - m) / (m * (m - 1))
        assert abs(got[b] ** 2 - (kxx_u + kyy_u - 2 * kxy)) > 1e-3


# ------------------------------------------------------------------------------------ the dual step and the target
def test_dual_gradient_sign():
    g = lambda m: autograd.grad(bear.dual_loss)(np.array([0.3]), m, 0.05)[0]
    assert g(0.2) < 0 < g(0.01)            # descent raises log α iff MMD > ε


def _state(**kw):
    cfg = bear.Config(critic_hidden=(8,), actor_hidden=(8,), vae_hidden=(8,), batch_size=16, warmstart_steps=0, **kw)
    return bear.init(cfg, S, A, LOW, HIGH, np.random.default_rng(0))


def _batch(rng, n=16):
    return {"s": rng.normal(size=(n, S)).astype(F), "a": rng.uniform(-1, 1, (n, A)).astype(F),
            "r": rng.normal(size=n).astype(F), "s2": rng.normal(size=(n, S)).astype(F), "d": np.zeros(n, F)}


@pytest.mark.parametrize("epsilon, grows", [(1e-4, True), (10.0, False)])
def test_alpha_grows_when_mmd_exceeds_epsilon_and_shrinks_otherwise(epsilon, grows):
    st, rng = _state(epsilon=epsilon), np.random.default_rng(1)
    for _ in range(5):
        _, m = bear.update(st, _batch(rng), rng)
        assert (m["mmd"] > epsilon) == grows
    assert (st.params["log_alpha"][0] > 0.0) == grows and abs(st.params["log_alpha"][0]) > 0.04   # ~5 Adam steps


def test_log_alpha_is_clamped():
    st, rng = _state(epsilon=1e-4, log_alpha_init=10.0), np.random.default_rng(2)
    bear.update(st, _batch(rng), rng)
    assert st.params["log_alpha"][0] == pytest.approx(10.0)


def test_soft_clipped_target_on_a_hand_made_ensemble():
    q2 = np.array([[[1.0, 5.0, 2.0], [0.0, 0.0, 4.0]],          # Q'_1(s'_b, a'_i): K = 2, B = 2, p = 3
                   [[3.0, 1.0, 2.0], [2.0, -2.0, 0.0]]], F)    # Q'_2
    # b = 0: per action 0.75·min + 0.25·max = [1.5, 2.0, 2.0] -> max 2.0
    # b = 1: [0.5, −1.0, 1.0] -> max 1.0; terminal, so y = r
    y = bear.soft_clipped_target(q2, np.array([1.0, 3.0], F), np.array([0.0, 1.0], F), 0.5, 0.75)
    np.testing.assert_allclose(y, [1.0 + 0.5 * 2.0, 3.0])
    assert y.dtype == np.float32


def test_ensemble_min_equals_np_min_and_its_gradient_picks_the_argmin():
    q = np.random.default_rng(3).normal(size=(3, 7))
    np.testing.assert_allclose(bear.ensemble_min(q), q.min(0))
    g = autograd.grad(lambda q: np.sum(bear.ensemble_min(q)))(q)
    np.testing.assert_array_equal(g, (q == q.min(0)).astype(float))


# ------------------------------------------------------------------------------------------ gradients and float32
def _losses(dtype, kind="laplacian", warm=False):
    rng = np.random.default_rng(0)
    cfg = bear.Config(kernel=kind, mmd_sigma=1.0)
    c = [nn.init_mlp(rng, [S + A, 6, 1]) for _ in range(2)]
    pi = nn.init_mlp(rng, [S, 6, 2 * A])
    cast = lambda t: nn.tree_map(lambda z: np.asarray(z, dtype), t)
    x = {k: np.asarray(v, dtype) for k, v in dict(
        s=rng.normal(size=(B, S)), a=rng.uniform(-0.9, 0.9, (B, A)), y=rng.normal(size=B),
        eps=np.clip(rng.normal(size=(B, N, A)), -0.5, 0.5), b_raw=rng.normal(size=(B, N, A))).items()}
    c, pi = cast(c), cast(pi)
    return {
        "critic": (lambda p: bear.critic_loss(p, x["s"], x["a"], x["y"]), c),
        "actor": (lambda p: bear.actor_loss(p, c, x["s"], x["eps"], x["b_raw"], 3.0, cfg, LOW.astype(dtype),
                                            HIGH.astype(dtype), warm), pi),
        "dual": (lambda p: bear.dual_loss(p, 0.3, 0.05), np.array([0.2], dtype)),
    }


def test_actor_and_critic_losses_equal_a_direct_loop():
    _, params = _losses(np.float64)["actor"]
    rng = np.random.default_rng(5)                                   # any critics and batch
    c = [nn.init_mlp(rng, [S + A, 6, 1]) for _ in range(2)]
    x = dict(s=rng.normal(size=(B, S)), a=rng.uniform(-0.9, 0.9, (B, A)), y=rng.normal(size=B))
    eps, b_raw = np.clip(rng.normal(size=(B, N, A)), -0.5, 0.5), rng.normal(size=(B, N, A))
    cfg = bear.Config(mmd_sigma=1.0)
    value, total, crit = 0.0, 0.0, 0.0
    for i in range(B):
        out = nn.mlp(params, x["s"][i:i + 1])[0]                     # (2A,): mean, log σ
        u = out[:A] + np.exp(np.clip(out[A:], -5, 2)) * eps[i]        # (N, A)
        q = [[nn.mlp(cj, np.concatenate([x["s"][i], np.tanh(u[k])])[None])[0, 0] for k in range(N)] for cj in c]
        value += min(np.mean(q[0]), np.mean(q[1])) / B                 # min over the ensemble of the sample means
        total += 3.0 * bear.mmd(b_raw[i:i + 1], u[None], "laplacian", 1.0)[0] / B
        crit += sum((nn.mlp(cj, np.concatenate([x["s"][i], x["a"][i]])[None])[0, 0] - x["y"][i]) ** 2 for cj in c) / B
    got = bear.actor_loss(params, c, x["s"], eps, b_raw, 3.0, cfg, LOW.astype(float), HIGH.astype(float), False)
    assert got == pytest.approx(total - value, rel=1e-10)
    assert bear.critic_loss(c, x["s"], x["a"], x["y"]) == pytest.approx(crit, rel=1e-10)


CASES = [("critic", "laplacian", False), ("actor", "laplacian", False), ("actor", "gaussian", False),
         ("actor", "laplacian", True), ("dual", "laplacian", False)]


@pytest.mark.parametrize("name, kind, warm", CASES)
def test_gradients_match_finite_differences(name, kind, warm):
    loss, params = _losses(np.float64, kind, warm)[name]
    check_grads(loss, modes=["rev"], order=1)(params)


@pytest.mark.parametrize("name, kind, warm", CASES)
def test_float32_is_kept_in_forward_and_backward(name, kind, warm):
    loss, params = _losses(np.float32, kind, warm)[name]
    assert_float32_throughout(loss, params, name, min_values=3)


# ------------------------------------------------------------------------------------------ the policy
def test_act_mean_and_best_of_n():
    st, rng = _state(), np.random.default_rng(4)
    bear.update(st, _batch(rng), rng)
    s = rng.normal(size=(5, S)).astype(F)
    mu, _ = bear.gaussian_actor(st.params["actor"], s, -5, 2)                      # identity normaliser
    np.testing.assert_allclose(bear.act(st, s), np.tanh(mu), rtol=1e-6)
    best = dataclasses.replace(st, config=dataclasses.replace(st.config, eval_samples=10))
    a = bear.act(best, s)
    np.testing.assert_array_equal(a, bear.act(best, s))                           # noise seeded by the states
    # the chosen action beats the other candidates drawn with the same noise
    rng_c = np.random.default_rng(7)
    a7 = bear.act(best, s, np.random.default_rng(7))
    mu, log_std = bear.gaussian_actor(st.params["actor"], s, -5, 2)
    cand = np.tanh(mu[:, None] + np.exp(log_std)[:, None] * rng_c.standard_normal((5, 10, A)).astype(F))
    q = bear.ensemble_min(bear.q_values(st.params["critic"], np.repeat(s, 10, 0), cand.reshape(50, A))).reshape(5, 10)
    np.testing.assert_allclose(a7, cand[np.arange(5), q.argmax(1)], rtol=1e-6)
    assert a.shape == (5, A) and np.all(np.abs(a) <= 1)


def test_config_errors_and_the_per_task_kernel():
    with pytest.raises(TinyOraacError, match="laplacian"):
        bear.Config(kernel="rbf")
    with pytest.raises(TinyOraacError, match="q_reduce"):
        bear.Config(q_reduce="max")
    walker = offline.OfflineConfig(dataset="walker2d-medium", algo="bear").agent
    hopper = offline.OfflineConfig(dataset="hopper-medium", algo="bear", settings={"n_critics": 3}).agent
    assert (walker.kernel, walker.mmd_sigma) == ("gaussian", 20.0)
    assert (hopper.kernel, hopper.mmd_sigma) == ("laplacian", 10.0)
    assert hopper.gamma == 0.9 and hopper.n_critics == 3 and hopper.steps == oraac.Config.preset("cpu").steps  # the CPU budget


# determinism, resume, best-by-CVaR and divergence of the loop: tests/components/test_loop.py


# ------------------------------------------------------------------------------------------ a short offline run
@pytest.mark.long(40)
def test_short_offline_run_beats_a_uniform_random_policy():
    ds = data.make("hopper-medium", size=20_000, seed=0, verbose=False)
    cfg = offline.OfflineConfig(dataset="hopper-medium", algo="bear", eval_episodes=10, final_episodes=30,
                                settings={"steps": 800, "eval_every": 200, "batch_size": 128, "critic_hidden": (64, 64), "actor_hidden": (64, 64), "vae_hidden": (64, 64), "warmstart_steps": 160})
    res = offline.run(cfg, None, dataset=ds)
    rng = np.random.default_rng(0)
    rand = offline.evaluate_policy("hopper-medium", lambda s: rng.uniform(-1, 1, (len(s), 3)), 30, offline.FINAL_SEED)
    sel = res["selected"]
    # it learned to hop: a higher mean and far longer episodes than a random policy, which falls in ~20 steps
    # (its CVaR need not be higher: a policy that falls early also meets fewer stochastic penalties)
    assert sel["mean"] > rand["mean"] + 25 and sel["duration"] > 3 * rand["duration"], (sel, rand)
    assert sel["step"] == max(res["evals"], key=lambda e: e["cvar_0.1"])["step"]
    assert res["label"] == "BEAR" and abs(res["log"][-1]["z_target_mean"]) < 200     # Q did not blow up
