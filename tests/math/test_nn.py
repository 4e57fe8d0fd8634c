"""The toolkit: the dense layer, plain and fused (the switch nn.FUSED), Adam by hand and the chunked Adam
against it, Polyak, files."""
import numpy as np
import pytest
from autograd import grad, value_and_grad
from autograd.test_util import check_grads

from tinyoraac import nn
from tinyoraac.lib.chunked_adam import ChunkedAdam
from tinyoraac.utils import TinyOraacError


@pytest.fixture(params=[True, False], ids=["fused", "plain"])
def fused(request, monkeypatch):
    """Each test below runs with the fused layer (lib/fused.py, the default) and with the plain x @ W + b."""
    monkeypatch.setattr(nn, "FUSED", request.param)
    return request.param


@pytest.mark.parametrize("activate", [False, True])
@pytest.mark.parametrize("shape", [(5, 3), (4, 6, 3)])
def test_linear_gradient_matches_finite_differences(activate, shape, fused):
    """With respect to x and to the layer, whose gradient is a dict {W, b}."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=shape)  # float64 so finite differences are accurate
    layer = {"W": rng.normal(size=(3, 7)), "b": rng.normal(size=7)}
    f = lambda layer, x: nn.anp.sum(np.sin(np.arange(7.0)) * nn.linear(layer, x, activate))
    check_grads(lambda x: f(layer, x), modes=["rev"], order=1)(x)
    check_grads(lambda layer: f(layer, x), modes=["rev"], order=1)(layer)       # W and b at once
    g = grad(f)(layer, x)
    assert set(g) == {"W", "b"} and g["W"].shape == (3, 7) and g["b"].shape == (7,)


def test_linear_equals_plain_numpy(fused):
    rng = np.random.default_rng(1)
    x, W, b = rng.normal(size=(4, 3)), rng.normal(size=(3, 2)), rng.normal(size=2)
    np.testing.assert_allclose(nn.linear({"W": W, "b": b}, x, True), np.maximum(x @ W + b, 0))
    np.testing.assert_allclose(nn.linear({"W": W, "b": b}, x, False), x @ W + b)


def test_the_fused_layer_is_the_plain_one_forward_and_backward():
    """The switch nn.FUSED changes only float32 rounding: on a whole critic loss (B, N, d embeddings, the scalar
    head) values and gradients agree to 1e-5 relative, and both stay float32."""
    from tinyoraac import critic
    rng = np.random.default_rng(0)
    params = critic.init_critic(rng, 3, 2, d=16)
    s, a = rng.normal(size=(8, 3)).astype(np.float32), rng.uniform(-1, 1, (8, 2)).astype(np.float32)
    tau, target = rng.uniform(size=(8, 5)).astype(np.float32), rng.normal(size=(8, 7)).astype(np.float32)
    results = {}
    for on in (True, False):
        nn.FUSED = on
        try:
            loss, g = value_and_grad(critic.critic_loss)(params, s, a, tau, target, 1.0)
        finally:
            nn.FUSED = True
        results[on] = (loss, dict(nn.tree_leaves(g)))
        assert loss.dtype == np.float32 and all(x.dtype == np.float32 for x in results[on][1].values())
    (l1, g1), (l0, g0) = results[True], results[False]
    np.testing.assert_allclose(l1, l0, rtol=1e-5)
    for path in g1:
        np.testing.assert_allclose(g1[path], g0[path], rtol=1e-4, atol=1e-6, err_msg=path)


def test_relu_gradient_is_the_indicator():
    x = np.array([-2.0, -0.1, 0.3, 4.0])
    np.testing.assert_array_equal(grad(lambda x: nn.anp.sum(nn.relu(x) * 3.0))(x), [0, 0, 3, 3])


def test_adam_first_steps_by_hand():
    p = {"w": np.array([1.0, -2.0], np.float32)}
    g = {"w": np.array([0.5, -4.0], np.float32)}
    opt = nn.Adam(p, lr=0.1)
    opt.step(p, g)
    # step 1: m̂ = g, v̂ = g², so Δ = −lr·g/(|g| + ε) = −lr·sign(g)
    np.testing.assert_allclose(p["w"], [0.9, -1.9], rtol=1e-5)
    g2 = {"w": np.array([1.0, 0.0], np.float32)}
    opt.step(p, g2)
    m = 0.9 * (0.1 * np.array([0.5, -4.0])) + 0.1 * np.array([1.0, 0.0])
    v = 0.999 * (0.001 * np.array([0.25, 16.0])) + 0.001 * np.array([1.0, 0.0])
    m_hat, v_hat = m / (1 - 0.9 ** 2), v / (1 - 0.999 ** 2)
    np.testing.assert_allclose(p["w"], np.array([0.9, -1.9]) - 0.1 * m_hat / (np.sqrt(v_hat) + 1e-8), rtol=1e-5)
    assert p["w"].dtype == np.float32


@pytest.mark.parametrize("kind", [nn.Adam, ChunkedAdam])
def test_adam_moments_and_a_bad_gradient_changes_nothing(kind):
    p = {"a": [np.ones((2, 3), np.float32)], "b": np.zeros(4, np.float32)}
    opt = kind(p, lr=0.1)
    opt.step(p, {"a": [np.full((2, 3), 2.0, np.float32)], "b": np.arange(4, dtype=np.float32)})
    np.testing.assert_allclose(opt.m["a"][0], 0.2)                       # (1 − β₁)·g
    np.testing.assert_allclose(opt.m["b"], 0.1 * np.arange(4))
    if kind is ChunkedAdam:                                              # views of one flat vector
        np.testing.assert_allclose(opt._m, np.concatenate([np.full(6, 0.2), 0.1 * np.arange(4)]))
    moments = lambda o: [x for _, x in nn.tree_leaves(o.m)] + [x for _, x in nn.tree_leaves(o.v)]
    before = [x.copy() for _, x in nn.tree_leaves(p)] + [x.copy() for x in moments(opt)]
    with pytest.raises(FloatingPointError, match="NaN or inf"):
        opt.step(p, {"a": [np.full((2, 3), np.nan, np.float32)], "b": np.zeros(4, np.float32)})
    with pytest.raises(FloatingPointError, match="NaN or inf"):                   # an inf in the second leaf
        opt.step(p, {"a": [np.ones((2, 3), np.float32)], "b": np.array([0, -np.inf, 0, 0], np.float32)})
    after = [x for _, x in nn.tree_leaves(p)] + moments(opt)
    assert all(np.array_equal(x, y) for x, y in zip(before, after)) and opt.t == 1
    huge = np.finfo(np.float32).max                                              # finite, but its sum is not
    opt3 = kind({"b": np.zeros(4, np.float32)}, lr=0.1)
    with np.errstate(over="ignore"):                                             # v = g² overflows: not checked
        opt3.step({"b": np.zeros(4, np.float32)}, {"b": np.full(4, huge, np.float32)})
    assert opt3.t == 1
    saved = nn.tree_map(np.copy, opt.state())
    opt2 = kind(p, lr=0.1)
    opt2.load_state(saved)                                               # copies into its moments (views)
    assert all(np.array_equal(x, y) for x, y in zip(moments(opt2), moments(opt))) and opt2.t == 1


def _textbook_adam(params, grads_seq, lr, b1=0.9, b2=0.999, eps=1e-8):
    """Adam on whole arrays, leaf by leaf, out of place, the bias corrections folded in as nn.Adam does (its
    documented form)."""
    m = {k: np.zeros_like(v) for k, v in params.items()}
    v2 = {k: np.zeros_like(v) for k, v in params.items()}
    for t, grads in enumerate(grads_seq, start=1):
        lr_t = np.float32(lr * np.sqrt(1.0 - b2 ** t) / (1.0 - b1 ** t))
        eps_t = np.float32(eps * np.sqrt(1.0 - b2 ** t))
        for k, g in grads.items():
            m[k] = m[k] * b1 + (1.0 - b1) * g
            v2[k] = v2[k] * b2 + (1.0 - b2) * (g * g)
            params[k] = params[k] - lr_t * m[k] / (np.sqrt(v2[k]) + eps_t)
    return params, m, v2


def _gradients(seed, shapes, steps):
    rng = np.random.default_rng(seed)
    p = {k: rng.normal(size=s).astype(np.float32) for k, s in shapes.items()}
    seq = [{k: (rng.normal(size=s) * 10 ** rng.uniform(-3, 1)).astype(np.float32) for k, s in shapes.items()}
           for _ in range(steps)]
    return p, seq


def test_adam_is_textbook_adam_bit_for_bit():
    """nn.Adam is the whole-array update, its bias corrections folded into lr and ε (its docstring)."""
    shapes = {"a": (10, 13), "b": (64,), "c": (3,)}
    p, seq = _gradients(4, shapes, 6)
    ref = {k: v.copy() for k, v in p.items()}
    opt = nn.Adam(p, lr=3e-3)
    for g in seq:
        opt.step(p, g)
    ref, m, v = _textbook_adam(ref, seq, 3e-3)
    for k in shapes:
        assert p[k].dtype == np.float32 and np.array_equal(p[k], ref[k]), k
        assert np.array_equal(opt.m[k], m[k]) and np.array_equal(opt.v[k], v[k]), k


def test_chunked_adam_is_nn_adam_bit_for_bit(monkeypatch):
    """The agents' Adam (lib/chunked_adam.py: flat moments, ChunkedAdam.CHUNK elements at a time) gives nn.Adam's
    parameters and moments exactly, step after step, for leaves smaller than, equal to and larger than a chunk."""
    monkeypatch.setattr(ChunkedAdam, "CHUNK", 64)
    shapes = {"a": (10, 13), "b": (64,), "c": (3,), "d": (7, 9, 2)}
    p, seq = _gradients(5, shapes, 8)
    ref = {k: v.copy() for k, v in p.items()}
    fast, plain = ChunkedAdam(p, lr=3e-3), nn.Adam(ref, lr=3e-3)
    for i, g in enumerate(seq):
        fast.step(p, g)
        plain.step(ref, g)
        for k in shapes:
            assert p[k].dtype == np.float32 and np.array_equal(p[k], ref[k]), (i, k)
            assert np.array_equal(fast.m[k], plain.m[k]) and np.array_equal(fast.v[k], plain.v[k]), (i, k)
    assert fast.t == plain.t == len(seq) and not np.array_equal(p["a"], _gradients(5, shapes, 8)[0]["a"])
    with pytest.raises(FloatingPointError):                # an inf in the last chunk of a leaf is seen too
        fast.step(p, dict(seq[0], a=np.where(np.arange(130).reshape(10, 13) == 129, np.inf, 1.0).astype(np.float32)))


@pytest.mark.parametrize("kind", [nn.Adam, ChunkedAdam])
def test_adam_rejects_a_nonpositive_learning_rate(kind):
    with pytest.raises(TinyOraacError, match="learning rate"):
        kind({"w": np.zeros(2)}, lr=-1e-3)


def test_polyak_is_the_convex_combination():
    t, s = {"a": [np.ones(3, np.float32)]}, {"a": [np.zeros(3, np.float32) + 3]}
    nn.polyak(t, s, 0.25)
    np.testing.assert_allclose(t["a"][0], 0.25 * 3 + 0.75 * 1)


def test_mlp_init_is_reproducible_and_shaped():
    a = nn.init_mlp(np.random.default_rng(3), [4, 8, 2])
    b = nn.init_mlp(np.random.default_rng(3), [4, 8, 2])
    assert [l["W"].shape for l in a] == [(4, 8), (8, 2)]
    assert all(x.dtype == np.float32 for _, x in nn.tree_leaves(a))
    for (_, x), (_, y) in zip(nn.tree_leaves(a), nn.tree_leaves(b)):
        np.testing.assert_array_equal(x, y)
    assert nn.tree_size(a) == 4 * 8 + 8 + 8 * 2 + 2


def test_save_and_load_round_trip(tmp_path):
    tree = {"critic": {"f": nn.init_mlp(np.random.default_rng(0), [3, 4, 1])}, "step": np.array(7)}
    nn.save(tmp_path / "p.npz", tree)
    back = nn.load(tmp_path / "p.npz")
    assert isinstance(back["critic"]["f"], list) and len(back["critic"]["f"]) == 2
    for (pa, x), (pb, y) in zip(nn.tree_leaves(tree), nn.tree_leaves(back)):
        assert pa == pb
        np.testing.assert_array_equal(x, y)


def test_load_of_a_truncated_file_names_the_problem(tmp_path):
    nn.save(tmp_path / "p.npz", {"w": np.arange(1000.0)})
    data = (tmp_path / "p.npz").read_bytes()
    (tmp_path / "p.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(TinyOraacError, match="truncated"):
        nn.load(tmp_path / "p.npz")


def test_check_finite_names_the_leaf():
    with pytest.raises(FloatingPointError, match="critic/1/W"):
        nn.check_finite({"critic": [{"W": np.zeros(2)}, {"W": np.array([0.0, np.nan])}]}, "after step 3")


def test_tanh_has_autograds_gradient_bit_for_bit_and_no_overflow_warning():
    import warnings
    x = np.concatenate([np.random.default_rng(0).normal(0, 3, 200), [-60.0, 50.0, 100.0]]).astype(np.float32)
    w = np.random.default_rng(1).normal(size=x.shape).astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                       # autograd's own tanh warns at |x| > 44
        ours = grad(lambda x: nn.anp.sum(nn.tanh(x) * w))(x)
    with np.errstate(over="ignore"):
        theirs = grad(lambda x: nn.anp.sum(nn.anp.tanh(x) * w))(x)
    np.testing.assert_array_equal(ours, theirs)
    assert ours.dtype == np.float32 and np.all(ours[-3:] == 0) and np.all(ours[:-3] != 0)
    np.testing.assert_array_equal(nn.tanh(x), np.tanh(x))
