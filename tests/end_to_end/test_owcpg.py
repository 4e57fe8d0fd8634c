"""O-WCPG (owcpg.py over wcpg.py): the Gaussian CVaR against Monte Carlo, gradient checks and float32 of the O-WCPG
losses, the offline loop (determinism, resume, best by CVaR, divergence), the run's config, the Gaussian-vs-empirical
return helper, and a short offline run."""
import json

import numpy as np
import pytest
from autograd.test_util import check_grads

from tinyoraac import actor, data, nn, oraac
from tinyoraac.baselines import wcpg
from tinyoraac import owcpg as owcpg_cli
from tinyoraac.experiments import offline, owcpg
from tinyoraac.lib.normal import normal_cdf, normal_ppf
from tinyoraac.metrics import cvar
from tinyoraac.training import loop

from conftest import assert_float32_throughout, tiny_dataset  # tests/conftest.py

F = np.float32
B, S, A = 4, 3, 2
LOW, HIGH = -np.ones(A), np.ones(A)


def test_gaussian_cvar_is_mu_minus_sigma_phi_over_alpha_by_monte_carlo():
    mu, sd = np.array([-2.0, 0.0, 5.0], F), np.array([0.5, 1.0, 3.0], F)     # a batch of three Gaussians
    got = wcpg.gaussian_cvar(mu, mu * mu + sd * sd, 0.1)                     # (B,) from Q and M = Q² + σ²
    z = np.random.default_rng(0).standard_normal(300_000)
    for i in range(3):
        assert got[i] == pytest.approx(cvar(mu[i] + sd[i] * z, 0.1), abs=0.01 * float(sd[i]) + 1e-3)
        assert got[i] == pytest.approx(mu[i] - sd[i] * 1.754983, rel=1e-5, abs=1e-5)


# ------------------------------------------------------------------------------------------ the O-WCPG losses
def _losses(dtype, variance="moments"):
    rng = np.random.default_rng(0)
    cast = lambda t: nn.tree_map(lambda z: np.asarray(z, dtype), t)
    c = cast(wcpg.init_moments(rng, S, A, width=6, variance=variance))
    pi = cast(actor.init_actor(rng, S, A, hidden=(6,), perturbation=True))
    x = {k: np.asarray(v, dtype) for k, v in dict(
        s=rng.normal(size=(B, S)), a=rng.uniform(-0.9, 0.9, (B, A)), y_q=rng.normal(size=B),
        y_m=rng.uniform(1, 2, size=B), b=rng.uniform(-0.8, 0.8, (B, A)), low=LOW, high=HIGH).items()}
    # raise M so that σ² = M − Q² is above the floor at the point of the check (the clip is not differentiable)
    if variance == "moments":
        c["m"][-1]["b"] = c["m"][-1]["b"] + np.asarray(5.0, dtype)
    return {"critic": (lambda p: wcpg.critic_loss(p, x["s"], x["a"], x["y_q"], x["y_m"]), c),
            "actor": (lambda p: wcpg.actor_loss(p, c, x["s"], x["b"], 0.1, 0.25, x["low"], x["high"]), pi)}


@pytest.mark.parametrize("variance", ["moments", "critic"])
@pytest.mark.parametrize("name", ["critic", "actor"])
def test_gradients_match_finite_differences(name, variance):
    loss, params = _losses(np.float64, variance)[name]
    check_grads(loss, modes=["rev"], order=1)(params)


@pytest.mark.parametrize("variance", ["moments", "critic"])
@pytest.mark.parametrize("name", ["critic", "actor"])
def test_float32_is_kept_in_forward_and_backward(name, variance):
    loss, params = _losses(np.float32, variance)[name]
    assert_float32_throughout(loss, params, name, min_values=10)


# ------------------------------------------------------------------------------------------ the offline loop
@pytest.fixture(scope="module")
def tiny():
    return tiny_dataset(T=300, S=S, A=A)                                     # the loop tests' dataset


def _cfg(**kw):
    return wcpg.Config.preset("cpu", "o-wcpg", critic_width=8, actor_hidden=(8,), vae_hidden=(8,), batch_size=16,
                              steps=20, eval_every=5, log_every=5, **kw)


@pytest.mark.parametrize("variance, critics", [("critic", {"q", "v"}), ("moments", {"q", "m"})])
def test_the_o_wcpg_state_has_the_vae_and_the_two_critics(tiny, variance, critics):
    """The default is the variance critic (V, with its own Bellman target); "moments" learns M = E[G²]."""
    params = loop.train(wcpg.AGENT, _cfg(**({} if variance == "critic" else {"variance": variance})), tiny,
                        progress=False)["state"].params
    assert params["vae"] and params["critic"].keys() == critics


# determinism, resume, best-by-CVaR and divergence of the loop: tests/components/test_loop.py


def test_offline_config_is_o_wcpg_with_the_runs_budget():
    cfg = offline.OfflineConfig(dataset="halfcheetah-medium-paper", algo="o-wcpg", settings={"alpha": 0.25}).agent
    assert isinstance(cfg, wcpg.Config) and cfg.use_vae and cfg.alpha == 0.25
    assert cfg.lam == 0.5 and cfg.gamma == 0.9 and cfg.steps == oraac.Config.preset("cpu").steps  # the paper's λ, the CPU budget
    assert offline.OfflineConfig(algo="o-wcpg").label == "O-WCPG"


# ------------------------------------------------------------------------------------------ Gaussian vs empirical returns
def test_return_distribution_compares_the_gaussian_with_the_rollouts(monkeypatch):
    st = wcpg.init(_cfg(), 11, 3, -1.0, 1.0, np.random.default_rng(0))     # hopper: S = 11, A = 3
    m, s = 4.0, 2.0
    monkeypatch.setattr(wcpg, "gaussian", lambda state, s0, a0: (np.full(len(s0), m, F), np.full(len(s0), s, F)))
    out = owcpg.return_distribution(st, "hopper-medium", episodes=6, seed=5)
    g = out["gaussian"]
    assert g["mean"] == pytest.approx(m) and g["std"] == pytest.approx(s)
    assert g["cvar_0.1"] == pytest.approx(m - s * wcpg.cvar_factor(0.1), abs=5e-3)
    assert g["quantiles"]["0.25"] == pytest.approx(m + s * normal_ppf(np.array([0.25]))[0], abs=5e-3)
    G = np.sort(out["returns"])
    F_at = normal_cdf((G - m) / s)
    ks = max(np.max(np.abs(np.arange(1, 7) / 6 - F_at)), np.max(np.abs(np.arange(6) / 6 - F_at)))
    assert out["ks"] == pytest.approx(ks) and 0 < out["ks"] <= 1
    assert out["empirical"]["mean"] == pytest.approx(np.mean(G)) and out["returns"].shape == (6,)
    # the rollouts' own Gaussian: 1.7550 = φ(Φ⁻¹(0.1)) / 0.1 by hand (φ(−1.2816) = 0.17550)
    assert out["matched"]["cvar_0.1"] == pytest.approx(np.mean(G) - 1.7550 * np.std(G), abs=1e-3 * (1 + np.std(G)))
    assert np.trapezoid(out["grid"]["pdf"], out["grid"]["x"]) == pytest.approx(1.0, abs=1e-3)
    # the discounted return differs from the undiscounted one (γ = 0.9 of the critic)
    assert not np.allclose(out["returns"], out["undiscounted"])


# ------------------------------------------------------------------------------------------ a short offline run
@pytest.mark.long(50)
def test_short_offline_run_beats_a_uniform_random_policy(tmp_path, capsys):
    ds = data.make("hopper-medium", size=20_000, seed=0, verbose=False)
    cfg = offline.OfflineConfig(dataset="hopper-medium", algo="o-wcpg", eval_episodes=10, final_episodes=30,
                                settings={"steps": 800, "eval_every": 200, "batch_size": 128, "vae_hidden": (64, 64)})
    res = offline.run(cfg, tmp_path, dataset=ds)
    # the saved run loads back: the final policy gives the same numbers on the same episodes
    final = owcpg.load_run(tmp_path, "final")
    again = offline.evaluate_policy("hopper-medium", lambda s: wcpg.act(final, s), 30, offline.FINAL_SEED)
    assert again["cvar_0.1"] == res["final"]["cvar_0.1"] and again["mean"] == res["final"]["mean"]
    d = owcpg.return_distribution(owcpg.load_run(tmp_path), "hopper-medium", episodes=8)
    assert np.all(d["sigma"] > 0) and np.isfinite(d["gaussian"]["cvar_0.1"]) and 0 < d["ks"] <= 1
    # the CLI prints the same comparison and writes the figure and its numbers
    assert owcpg_cli.main([str(tmp_path), "--episodes", "8"]) == 0
    saved = json.loads((tmp_path / "return_distribution.json").read_text())
    assert saved["ks"] == pytest.approx(d["ks"]) and len(saved["returns"]) == 8
    assert (tmp_path / "return_distribution.png").stat().st_size > 10_000
    # several runs end with the per-dataset summary (the same run twice: its error is the median of two equals)
    capsys.readouterr()
    assert owcpg_cli.main([str(tmp_path), str(tmp_path), "--episodes", "8"]) == 0
    err = saved["gaussian"]["cvar_0.1"] - saved["empirical"]["cvar_0.1"]
    assert f"| hopper-medium | 2 | {err:+.1f} (size {abs(err):.1f}) |" in capsys.readouterr().out
    rng = np.random.default_rng(0)
    rand = offline.evaluate_policy("hopper-medium", lambda s: rng.uniform(-1, 1, (len(s), 3)), 30, offline.FINAL_SEED)
    sel = res["selected"]
    # it learned to hop: a higher mean and far longer episodes than a random policy, which falls in ~20 steps
    # (its CVaR need not be higher: a policy that falls early also meets fewer stochastic penalties)
    assert sel["mean"] > rand["mean"] + 25 and sel["duration"] > 3 * rand["duration"], (sel, rand)
    assert sel["step"] == max(res["evals"], key=lambda e: e["cvar_0.1"])["step"] and res["label"] == "O-WCPG"


def test_cli_names_a_folder_that_is_not_an_owcpg_run(tmp_path, capsys):
    (tmp_path / "run.json").write_text(json.dumps({"algo": "oraac", "dataset": "hopper-medium"}))
    assert owcpg_cli.main([str(tmp_path)]) == 2
    assert "not a finished O-WCPG run" in capsys.readouterr().err


def fake_owcpg_run(folder, seed):
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps({"algo": "o-wcpg", "dataset": "hopper-medium", "seed": seed}))
    (folder / "selected.npz").write_bytes(b"")


def test_cli_out_is_a_folder_one_per_run_below_it(tmp_path, monkeypatch, capsys):
    """--out DIR: one run writes into DIR, several into DIR/<the run's path below their common folder>."""
    stats = {"mean": 1.0, "std": 1.0, "cvar_0.1": 0.0, "skewness": 0.0}
    d = {"gaussian": stats, "empirical": stats, "matched": {"cvar_0.1": 0.0}, "ks": 0.1, "episodes": 2,
         "gamma": 0.9, "grid": None}
    monkeypatch.setattr(owcpg_cli, "load_run", lambda run, which: None)
    monkeypatch.setattr(owcpg_cli, "return_distribution", lambda *a, **k: d)
    monkeypatch.setattr(owcpg_cli.plots_offline, "gaussian_vs_empirical", lambda d, title, path: path.write_text(""))
    runs = [tmp_path / "table" / "hopper-medium" / "O-WCPG" / f"seed{s}" for s in (0, 1)]
    for s, run in enumerate(runs):
        fake_owcpg_run(run, s)
    assert owcpg_cli.main([str(runs[0]), "--out", str(tmp_path / "one")]) == 0
    assert (tmp_path / "one" / "return_distribution.json").exists()
    assert owcpg_cli.main([str(r) for r in runs] + ["--out", str(tmp_path / "all")]) == 0
    for s in (0, 1):
        assert (tmp_path / "all" / f"seed{s}" / "return_distribution.png").exists()
    assert owcpg_cli.main([str(runs[1])]) == 0                          # default: into the run's folder
    assert (runs[1] / "return_distribution.json").exists()
