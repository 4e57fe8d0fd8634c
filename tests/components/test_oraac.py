"""O-RAAC end to end: configuration, determinism, the family of variants, and a learning test."""
import numpy as np
import pytest

from tinyoraac import nn, oraac
from tinyoraac.lib.normal import normal_ppf
from tinyoraac.utils import TinyOraacError
from tinyoraac.training import loop

TINY = dict(critic_width=16, actor_hidden=(16,), vae_hidden=(16,), batch_size=32, log_every=5)


def risky_bandit(T=4000, seed=0):
    """A one-step offline problem: w = (a + 1)/2 ∈ [0, 1] mixes a safe and a risky payoff,

        r = 1 + 0.1·ε + w·(X − 1),   ε ~ N(0, 1),   X = 3 w.p. 0.9, −8 w.p. 0.1.

    Mean 1 + 0.9w is best at a = +1; CVaR_0.1 ≈ 1 − 9w is best at a = −1. Behaviour actions are uniform on
    [−1, 1]; every transition is terminal, so the return is the reward and its quantiles are known exactly."""
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(T, 2)).astype("f4")
    a = rng.uniform(-1, 1, (T, 1)).astype("f4")
    X = np.where(rng.uniform(size=T) < 0.1, -8.0, 3.0)
    r = 1 + 0.1 * rng.standard_normal(T) + (a[:, 0] + 1) / 2 * (X - 1)
    return {"observations": s, "actions": a, "rewards": r.astype("f4"), "next_observations": s,
            "terminals": np.ones(T, bool)}


def true_quantile(a, tau):
    """Quantile of the bandit's return at action a: for a = −1 it is 1 + 0.1Φ⁻¹(τ), for a = +1 X's quantile."""
    if a == -1:
        return 1 + 0.1 * normal_ppf(tau)
    return np.where(tau < 0.1, -8.0, 3.0)  # the 0.1-noise is negligible next to the ±0.5 tolerance


@pytest.fixture(scope="module")
def trained():
    data = risky_bandit()
    cfg = dict(steps=1500, lam=1.0, critic_width=32, actor_hidden=(32, 32), vae_hidden=(32, 32), batch_size=64,
               lr_actor=1e-3, seed=0, log_every=500)
    return {algo: loop.train(oraac.AGENT, oraac.Config.preset("cpu", algo, **cfg), data, progress=False)
            for algo in ("oraac", "o-d4pg")}


def test_cvar_agent_learns_the_safe_action_and_the_neutral_agent_the_risky_one(trained):
    s = np.zeros((1, 2), "f4")
    assert oraac.act(trained["oraac"]["state"], s)[0, 0] < -0.5     # O-RAAC (CVaR_0.1): safe side
    assert oraac.act(trained["o-d4pg"]["state"], s)[0, 0] > 0.5     # O-D4PG (mean): risky side


@pytest.mark.parametrize("a", [-1, 1])
def test_learned_quantiles_match_the_true_ones(trained, a):
    """Tolerance 0.5, i.e. under 5% of the return's range (−8 to 3), at five levels from 0.05 to 0.95."""
    tau = np.array([[0.05, 0.25, 0.5, 0.75, 0.95]], "f4")
    z = oraac.quantiles(trained["oraac"]["state"], np.zeros((1, 2), "f4"), np.array([[a]], "f4"), tau)
    np.testing.assert_allclose(z[0], true_quantile(a, tau[0]), atol=0.5)


def test_history_records_losses_that_fall(trained):
    log = trained["oraac"]["log"]
    assert [row["step"] for row in log] == [500, 1000, 1500]
    assert {"vae_loss", "critic_loss"} <= set(log[0]) and "actor_loss" not in log[0]   # the critic-first half
    assert {"vae_loss", "critic_loss", "actor_loss"} <= set(log[1])
    assert trained["oraac"]["config"]["distortion"] == "cvar:0.1"


def _train(seed, steps=10, **kw):
    return loop.train(oraac.AGENT, oraac.Config(seed=seed, steps=steps, **{**TINY, **kw}), risky_bandit(T=300), progress=False)


def test_same_seed_same_parameters_after_k_updates():
    a, b, c = _train(3)["state"], _train(3)["state"], _train(4)["state"]
    for (pa, x), (_, y), (_, z) in zip(nn.tree_leaves(a.params), nn.tree_leaves(b.params), nn.tree_leaves(c.params)):
        np.testing.assert_array_equal(x, y, err_msg=pa)
    assert any(not np.array_equal(x, z) for (_, x), (_, z) in zip(nn.tree_leaves(a.params), nn.tree_leaves(c.params)))


@pytest.mark.parametrize("algo, networks", [("oraac", {"critic", "actor", "vae"}), ("o-d4pg", {"critic", "actor", "vae"}),
                                            ("raac", {"critic", "actor"}), ("vae", {"vae"})])
def test_each_variant_trains_only_its_networks(algo, networks):
    cfg = oraac.Config.preset("cpu", algo, steps=5, **{**TINY, "log_every": 1})
    before = oraac.init(cfg, 2, 1, -1, 1, np.random.default_rng(cfg.seed))
    state = loop.train(oraac.AGENT, cfg, risky_bandit(T=300), progress=False)["state"]
    changed = {k for k in state.params if state.params[k] and
               any(not np.array_equal(x, y) for (_, x), (_, y) in zip(nn.tree_leaves(state.params[k]),
                                                                     nn.tree_leaves(before.params[k])))}
    assert changed == networks
    a = oraac.act(state, np.zeros((3, 2), "f4"))
    assert a.shape == (3, 1) and np.all(np.abs(a) <= 1)


@pytest.mark.parametrize("module", ["oraac", "wcpg"])
def test_actor_every_k_steps_the_actor_and_its_target_on_every_kth_update_only(module):
    """TD3's delayed policy updates: with actor_every = 3 the critic changes on every update, the actor and its
    target on updates 3 and 6 only; with actor_every = 1 on every update."""
    from tinyoraac.baselines import wcpg
    mod = {"oraac": oraac, "wcpg": wcpg}[module]
    data = risky_bandit(T=300)
    rng = np.random.default_rng(0)

    def changes(every, first=0):
        cfg = mod.Config.preset("cpu", "raac" if module == "oraac" else "wcpg",
                                **{**TINY, "actor_every": every, "critic_first": first})
        state = mod.init(cfg, 2, 1, -1.0, 1.0, np.random.default_rng(0))
        out = []
        for _ in range(6):
            before = {k: nn.tree_copy(v) for k, v in (("critic", state.params["critic"]),
                                                      ("actor", state.params["actor"]),
                                                      ("target", state.targets["actor"]))}
            i = rng.integers(0, 300, 32)
            batch = {"s": data["observations"][i], "a": data["actions"][i], "r": data["rewards"][i],
                     "s2": data["next_observations"][i], "d": np.ones(32, np.float32)}
            _, m = mod.update(state, batch, rng)
            now = {"critic": state.params["critic"], "actor": state.params["actor"], "target": state.targets["actor"]}
            out.append({k for k in now if any(not np.array_equal(x, y) for (_, x), (_, y) in
                                              zip(nn.tree_leaves(now[k]), nn.tree_leaves(before[k])))}
                       | ({"logged"} if "actor_loss" in m else set()))
        return out
    every3 = changes(3)
    assert [("actor" in c, "target" in c, "logged" in c) for c in every3] == [(k % 3 == 2,) * 3 for k in range(6)]
    assert all("critic" in c for c in every3)
    assert all({"critic", "actor", "target", "logged"} <= c for c in changes(1))
    # a critic-first phase: the first 4 updates step the critic only, then the actor on every update
    first4 = changes(1, first=4)
    assert [("actor" in c, "target" in c, "logged" in c) for c in first4] == [(k >= 4,) * 3 for k in range(6)]
    assert all("critic" in c for c in first4)


def test_actions_respect_asymmetric_bounds():
    cfg = oraac.Config(steps=3, **TINY)
    state = loop.train(oraac.AGENT, cfg, {**risky_bandit(T=300), "actions": np.full((300, 1), 0.4, "f4")}, low=0.0, high=0.5,
                        progress=False)["state"]
    a = oraac.act(state, np.random.default_rng(0).normal(size=(50, 2)) * 10)
    assert np.all(a >= 0.0) and np.all(a <= 0.5)


def test_presets_and_algorithms_by_name():
    paper = oraac.Config.preset("paper", "o-d4pg")
    assert (paper.critic_width, paper.actor_hidden, paper.vae_hidden) == (256, (400, 300, 300), (750, 750))
    assert paper.distortion.spec == "neutral"
    assert oraac.Config.preset("cpu", "raac").use_vae is False
    with pytest.raises(TinyOraacError, match="unknown algorithm"):
        oraac.Config.preset("cpu", "bcq")
    with pytest.raises(TinyOraacError, match="unknown preset"):
        oraac.Config.preset("huge")


@pytest.mark.parametrize("kw, message", [
    (dict(lr_critic=-1e-3), "lr_critic must be positive"), (dict(lam=-0.1), "lam"),
    (dict(distortion="cvar:1.5"), "alpha"), (dict(gamma=1.5), "gamma"), (dict(batch_size=0), "batch_size"),
    (dict(actor_every=0), "actor_every"), (dict(critic_first=-1), "critic_first must be a whole number ≥ 0"),
    (dict(critic_first=2.5), "critic_first"), (dict(eval_start=-5), "eval_start must be a whole number ≥ 0"),
    # layer sizes and the reward scale: once tracebacks from deep in NumPy, or a run that learnt nothing
    (dict(critic_merge=0), "critic_merge must be a whole number of at least 1, got 0"),
    (dict(critic_merge=-3), "critic_merge must be"), (dict(critic_f_hidden=0), "critic_f_hidden"),
    (dict(critic_width=16.5), "critic_width must be a whole number"),
    (dict(critic_width=float("inf")), "critic_width must be a whole number"),
    (dict(vae_hidden=(0, 5)), r"vae_hidden must be a list of layer widths, each a whole number of at least 1, got \(0, 5\)"),
    (dict(actor_hidden=(-1,)), "actor_hidden must be a list"), (dict(vae_latent=0), "vae_latent"),
    (dict(reward_scale=0.0), "reward_scale must be positive"), (dict(reward_scale=-1.0), "reward_scale"),
])
def test_invalid_configuration_is_refused(kw, message):
    with pytest.raises(TinyOraacError, match=message):
        oraac.Config(**kw)


def test_layer_sizes_that_are_allowed_stay_allowed():
    """None (the default merge and latent) and no hidden layer at all (a linear actor or VAE) are settings."""
    cfg = oraac.Config(critic_merge=None, vae_latent=None, actor_hidden=(), vae_hidden=[8])
    assert cfg.critic_merge is None and cfg.actor_hidden == () and oraac.Config(critic_merge=16).critic_merge == 16


def test_a_batch_larger_than_the_dataset_is_refused():
    with pytest.raises(TinyOraacError, match="larger than the dataset"):
        loop.train(oraac.AGENT, oraac.Config(batch_size=512), risky_bandit(T=100), progress=False)


def test_evaluation_keeps_the_best_checkpoint():
    scores = iter([1.0, 5.0, 2.0])
    hist = loop.train(oraac.AGENT, oraac.Config(steps=6, eval_every=2, **TINY), risky_bandit(T=300),
                       evaluate=lambda act: {"cvar_0.1": next(scores), "mean": 0.0}, progress=False)
    assert [e["step"] for e in hist["evals"]] == [2, 4, 6]
    assert hist["best"]["step"] == 4 and hist["best"]["metrics"]["cvar_0.1"] == 5.0
    # eval_start: no evaluation, so no selected checkpoint, until after that step
    scores = iter([1.0, 5.0, 2.0])
    hist = loop.train(oraac.AGENT, oraac.Config(steps=10, eval_every=2, eval_start=4, **TINY), risky_bandit(T=300),
                       evaluate=lambda act: {"cvar_0.1": next(scores), "mean": 0.0}, progress=False)
    assert [e["step"] for e in hist["evals"]] == [6, 8, 10] and hist["best"]["step"] == 8


def test_best_of_n_action_choice_against_a_loop_over_the_candidates():
    """``n_action_samples`` > 1 (BCQ's rule, not the paper's): ``choose`` returns, per state, the candidate
    π(s, D(s, z_i)) of highest distorted critic value, as a plain loop over the candidates finds it; ``act``
    with n = 1 is the paper's π(s, mode of the VAE), and with n > 1 it is deterministic."""
    from tinyoraac.actor import policy
    from tinyoraac.critic import critic
    from tinyoraac.vae import decode, latent_dim
    cfg = oraac.Config(n_action_samples=5, seed=3, **TINY)
    state = oraac.init(cfg, 2, 1, -1, 1, np.random.default_rng(3))
    s = np.random.default_rng(4).normal(size=(7, 2)).astype("f4")
    z = oraac.act_latents(state)
    assert z.shape == (5, latent_dim(state.params["vae"])) and np.all(z[0] == 0)   # z = 0 first, then fixed draws
    K = cfg.n_actor_quantiles
    tau = cfg.distortion((np.arange(K) + 0.5) / K).astype("f4")
    expected = []
    for i in range(len(s)):
        si = s[i:i + 1]
        cands = [policy(state.params["actor"], si, decode(state.params["vae"], si, z[j:j + 1], state.low,
                                                          state.high), cfg.lam, state.low, state.high)
                 for j in range(len(z))]
        values = [critic(state.params["critic"], si, c, tau[None]).mean() for c in cands]
        expected.append(cands[int(np.argmax(values))][0])
    got = oraac.choose(state, state.params["actor"], state.params["critic"], s, z)
    np.testing.assert_allclose(got, np.array(expected), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(oraac.act(state, s), got)            # act = choose on the fixed latents
    one = oraac.init(oraac.Config(seed=3, **TINY), 2, 1, -1, 1, np.random.default_rng(3))
    from tinyoraac.vae import mode
    np.testing.assert_allclose(oraac.act(one, s), policy(one.params["actor"], s, mode(one.params["vae"], s, -1, 1),
                                                         one.config.lam, one.low, one.high), rtol=1e-6)


def test_o_raac_and_o_d4pg_are_one_run_through_the_critic_first_phase():
    """The distortion enters only the actor's step: with critic_first = 8, O-RAAC_0.1 and O-D4PG of one seed have
    the same parameters, targets and Adam moments after 8 updates, and part after the actor's first step."""
    data = risky_bandit(T=300)

    def state_after(algo, k):
        cfg = oraac.Config.preset("cpu", algo, **{**TINY, "critic_first": 8, "steps": k, "eval_every": 0})
        return loop.train(oraac.AGENT, cfg, data, progress=False)["state"]

    from tinyoraac.training import checkpoint
    for k, same in ((8, True), (9, False)):
        a, b = (nn.tree_leaves(checkpoint.agent_tree(state_after(algo, k))) for algo in ("oraac", "o-d4pg"))
        equal = all(np.array_equal(x, y) for (_, x), (_, y) in zip(a, b))
        assert equal == same, k
