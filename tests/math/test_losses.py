"""The three losses of Algorithm 1: finite-difference gradient checks, and float32 kept forward and backward."""
import autograd
import numpy as np
import pytest
from autograd.test_util import check_grads

from tinyoraac import actor, critic, nn, oraac, vae

from conftest import assert_float32_throughout, trace_dtypes  # tests/conftest.py: the baselines' tests use them too

B, N, NP, K, S, A = 4, 3, 5, 2, 3, 2
LOW, HIGH = -np.ones(A), np.ones(A)


def _f64(tree):
    return nn.tree_map(lambda x: np.asarray(x, np.float64), tree)


def _problem(dtype):
    rng = np.random.default_rng(0)
    c = critic.init_critic(rng, S, A, d=6, f_hidden=5)
    v = vae.init_vae(rng, S, A, hidden=(7, 7))
    pi = actor.init_actor(rng, S, A, hidden=(6, 6))
    x = dict(s=rng.normal(size=(B, S)), a=rng.uniform(-0.9, 0.9, (B, A)), tau=rng.uniform(size=(B, N)),
             target=rng.normal(size=(B, NP)), eps=rng.normal(size=(B, 2 * A)), b=rng.uniform(-0.8, 0.8, (B, A)),
             tau_k=0.1 * rng.uniform(size=(B, K)), low=LOW, high=HIGH)
    cast = (lambda t: nn.tree_map(lambda y: np.asarray(y, dtype), t))
    return cast(c), cast(v), cast(pi), {k: np.asarray(val, dtype) for k, val in x.items()}


def _losses(dtype):
    c, v, pi, x = _problem(dtype)
    return {
        "critic": (lambda p: critic.critic_loss(p, x["s"], x["a"], x["tau"], x["target"], 0.8), c),
        "vae": (lambda p: vae.vae_loss(p, x["s"], x["a"], x["eps"], x["low"], x["high"]), v),
        "actor": (lambda p: oraac.actor_loss(p, c, x["s"], x["b"], x["tau_k"], 0.3, x["low"], x["high"]), pi),
        "raac actor": (lambda p: oraac.actor_loss(p, c, x["s"], None, x["tau_k"], 1.0, x["low"], x["high"]),
                       actor.init_actor(np.random.default_rng(1), S, A, (6,), perturbation=False)),
    }


@pytest.mark.parametrize("name", ["critic", "vae", "actor", "raac actor"])
def test_gradients_match_finite_differences(name):
    loss, params = _losses(np.float64)[name]
    check_grads(loss, modes=["rev"], order=1)(_f64(params))


@pytest.mark.parametrize("name", ["critic", "vae", "actor", "raac actor"])
def test_float32_is_kept_in_forward_and_backward(name):
    loss, params = _losses(np.float32)[name]
    assert_float32_throughout(loss, params, name, min_values=20)


def test_the_dtype_tracer_sees_an_upcast():
    """The check above could fail: np.mean's gradient computes in float64 under NumPy 2, and the tracer says so."""
    x = np.ones((3, 4), np.float32)
    with trace_dtypes() as records:
        autograd.grad(lambda x: autograd.numpy.mean(x * x))(x)
    assert any(r[0] == "backward" and r[2] == np.float64 for r in records)
