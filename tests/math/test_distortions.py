"""Distortions against their closed forms, CVaR of known distributions, specs, and the contract check."""
import math
import pickle
from statistics import NormalDist

import numpy as np
import pytest

from tinyoraac import distortions as D
from tinyoraac.lib import normal as N

U = np.linspace(0.0, 1.0, 101)
PHI = NormalDist()


def test_neutral_and_cvar_closed_forms():
    np.testing.assert_allclose(D.get("neutral")(U), U, atol=1e-7)
    np.testing.assert_allclose(D.get("cvar:0.1")(U), 0.1 * U, atol=1e-7)
    np.testing.assert_allclose(D.get("cvar:alpha=0.25")(U), 0.25 * U, atol=1e-7)


def test_cpw_closed_form():
    eta = 0.71
    expected = [u ** eta / (u ** eta + (1 - u) ** eta) ** (1 / eta) for u in U]
    np.testing.assert_allclose(D.get("cpw:0.71")(U), expected, atol=1e-6)
    np.testing.assert_allclose(D.get("cpw")(U), expected, atol=1e-6)  # the default is the paper's η


def test_wang_against_the_standard_library_normal():
    inner = U[1:-1]
    expected = [PHI.cdf(PHI.inv_cdf(u) - 0.75) for u in inner]
    np.testing.assert_allclose(D.get("wang:-0.75")(inner), expected, atol=1e-6)
    assert D.get("wang:-0.75")(np.array([0.0]))[0] < 1e-6 and D.get("wang:-0.75")(np.array([1.0]))[0] > 1 - 1e-6


def test_power_closed_form_both_signs():
    np.testing.assert_allclose(D.get("power:-2")(U), 1 - (1 - U) ** (1 / 3), atol=1e-6)
    np.testing.assert_allclose(D.get("power:2")(U), U ** (1 / 3), atol=1e-6)


def test_normal_helpers_against_the_standard_library():
    p = np.array([1e-10, 1e-4, 0.02, 0.3, 0.5, 0.77, 0.999, 1 - 1e-9])
    np.testing.assert_allclose(N.normal_ppf(p), [PHI.inv_cdf(x) for x in p], rtol=1e-9, atol=1e-9)
    x = np.array([-6.0, -1.3, 0.0, 0.4, 2.5])
    np.testing.assert_allclose(N.normal_cdf(x), [PHI.cdf(v) for v in x], atol=1e-12)
    np.testing.assert_allclose(N.normal_pdf(x), [PHI.pdf(v) for v in x], atol=1e-12)


@pytest.mark.parametrize("alpha", [0.05, 0.1, 0.25, 1.0])
def test_cvar_of_the_normal_through_the_actors_sampling(alpha):
    """E_u[F⁻¹(β(u))] with β = cvar(α) is CVaR_α; for N(0,1) it is −φ(Φ⁻¹(α))/α (0 for α = 1)."""
    rng = np.random.default_rng(0)
    tau = D.sample_tau(D.get(f"cvar:{alpha}"), rng, (200_000,)).astype(np.float64)
    estimate = np.mean(N.normal_ppf(np.clip(tau, 1e-12, 1 - 1e-12)))
    exact = -PHI.pdf(PHI.inv_cdf(alpha)) / alpha if alpha < 1 else 0.0
    assert abs(estimate - exact) < 0.02, (estimate, exact)


def test_cvar_of_a_two_point_distribution():
    """Return 3 w.p. 0.9 and −8 w.p. 0.1: CVaR_0.1 = −8, CVaR_0.2 = (−8 + 3)/2, mean = 1.9."""
    quantile = lambda tau: np.where(tau < 0.1, -8.0, 3.0)
    rng = np.random.default_rng(1)
    est = {s: np.mean(quantile(D.sample_tau(D.get(s), rng, (100_000,)))) for s in ("cvar:0.1", "cvar:0.2", "neutral")}
    assert est["cvar:0.1"] == pytest.approx(-8.0, abs=1e-9)
    assert est["cvar:0.2"] == pytest.approx(-2.5, abs=0.1)
    assert est["neutral"] == pytest.approx(1.9, abs=0.05)


def test_risk_averse_distortions_weigh_the_lower_tail():
    for spec in ("cvar:0.1", "wang:-0.75", "power:-2"):
        tau = D.get(spec)(np.array([0.3]))[0]
        assert tau < 0.3, spec
    # CPW over-weights both tails: β(u) > u for small u, β(u) < u for large u (Tversky & Kahneman 1992)
    lo, hi = D.get("cpw:0.71")(np.array([0.05, 0.9]))
    assert lo > 0.05 and hi < 0.9


def test_outputs_are_float32_and_shape_preserving():
    u = np.random.default_rng(0).uniform(size=(4, 3))
    for spec in ("neutral", "cvar:0.1", "cpw", "wang", "power"):
        tau = D.get(spec)(u)
        assert tau.shape == (4, 3) and tau.dtype == np.float32


def test_register_a_user_factory():
    D.register("mix_test", lambda w=0.5, alpha=0.1: (lambda u: np.asarray(w * alpha * u + (1 - w) * u)))
    beta = D.get("mix_test:0.5,0.1")
    np.testing.assert_allclose(beta(np.array([0.5])), [0.5 * 0.05 + 0.25], rtol=1e-6)
    with pytest.raises(D.DistortionError, match="identifier"):
        D.register("bad name", lambda: None)


def test_spec_from_a_file_and_a_module(tmp_path, monkeypatch):
    (tmp_path / "my_risk.py").write_text("import numpy as np\ndef beta(u, alpha=0.5):\n    return alpha * np.asarray(u)\n")
    np.testing.assert_allclose(D.get(f"{tmp_path / 'my_risk.py'}:beta")(np.array([1.0])), [0.5])
    np.testing.assert_allclose(D.get(f"{tmp_path / 'my_risk.py'}:beta:alpha=0.2")(np.array([1.0])), [0.2])
    monkeypatch.syspath_prepend(str(tmp_path))
    d = D.get("my_risk:beta")
    np.testing.assert_allclose(d(np.array([1.0])), [0.5])
    assert pickle.loads(pickle.dumps(d)).spec == "my_risk:beta"


def test_a_spec_string_crosses_into_worker_processes():
    d = pickle.loads(pickle.dumps(D.get("cvar:0.3")))
    np.testing.assert_allclose(d(np.array([1.0])), [0.3], rtol=1e-6)


def test_copies_share_a_distortion_and_a_callable_pickles_as_itself():
    """lib/pickling.py: copies are the object itself (a file is not run again); a spec string's distortion is
    pickled as its string, a callable's as the callable and its label."""
    import copy
    d = D.get("cvar:0.3")
    assert copy.copy(d) is d and copy.deepcopy(d) is d and copy.deepcopy({"x": [d]})["x"][0] is d
    assert d.__reduce__() == (D.Distortion.rebuild, ("cvar:0.3",))
    f = D.get(D.cpw(0.8))
    assert f.__reduce__() == (D.Distortion, (f.beta, f.spec)) and not f.from_string
    g = pickle.loads(pickle.dumps(D.get(np.sqrt)))
    assert g.spec == "sqrt" and g.beta is np.sqrt and isinstance(g, D.Distortion)


@pytest.mark.parametrize("spec, message", [
    ("cvarr:0.1", "unknown distortion"),
    ("cvar:abc", "not a number"),
    ("cvar:1.5", "alpha must be in"),
    ("cvar:0.1,2,3", "bad parameters"),
    ("nowhere_module_xyz:fn", "not an importable module"),
    ("missing_file.py:fn", "not found"),
    ("", "spec string"),
    (3.0, "spec string"),
])
def test_bad_specs_name_the_problem(spec, message):
    with pytest.raises(D.DistortionError, match=message):
        D.get(spec)


@pytest.mark.parametrize("beta, message", [
    (lambda u: np.full_like(u, np.nan), "NaN"),
    (lambda u: u[:2], "shape"),
    (lambda u: 2 * u, "must lie in"),
    (lambda u: u - 0.5, "must lie in"),
    (lambda u: 1 - u, "decreasing"),
    (lambda u: 0.5 + 0.4 * np.sin(8 * u), "decreasing"),
    (lambda u: 1 / 0 * u, "raised ZeroDivisionError"),
    (lambda u: [0.5] * len(u), "not a NumPy array"),
    (lambda u: np.sort(u, axis=None)[::-1].reshape(u.shape) * 0 + u.astype(complex), "real numbers"),
])
def test_contract_violations_are_named(beta, message):
    with pytest.raises(D.DistortionError, match=message):
        D.get(beta)


def test_a_distortion_that_modifies_its_input_is_rejected():
    def sneaky(u):
        u *= 0.5
        return u
    with pytest.raises(D.DistortionError, match="in place"):
        D.get(sneaky)


def test_cpw_with_a_too_small_eta_is_caught_as_non_monotone():
    with pytest.raises(D.DistortionError, match="decreasing"):
        D.get("cpw:0.2")


def test_a_distortion_file_is_executed_once_however_many_configs_pass_it_on(tmp_path):
    """A spec is parsed where a config first receives it; the configs built from that one (an agent's from a run's,
    the sweep's jobs from a row) receive the parsed distortion, so ``file.py`` runs once."""
    from tinyoraac.experiments import car, offline, table
    ran = tmp_path / "ran.txt"
    path = tmp_path / "my_risk.py"
    path.write_text(f"open({str(ran)!r}, 'a').write('x')\n\ndef beta(u, alpha=0.2):\n    return alpha * u\n")
    spec = f"{path}:beta:alpha=0.3"
    cfg = offline.OfflineConfig(algo="oraac", settings={"distortion": spec})
    agent_cfg = cfg.agent
    assert ran.read_text() == "x"
    assert cfg.to_dict()["agent"]["distortion"] == agent_cfg.to_dict()["distortion"] == spec
    car_config = car.CarConfig(distortion=spec)
    run = car_config.run_config("raac", 0)
    assert run.agent.distortion is car_config.distortion and ran.read_text() == "xx"        # a second spec string
    (name,) = table.distortion_rows([spec])
    try:
        jobs = table.make_jobs(["hopper-medium", "walker2d-medium"], [name], 3, tmp_path / "sweep")
        assert len(jobs) == 6 and ran.read_text() == "xxx"                                  # once for the row
        assert {job[1].to_dict()["agent"]["distortion"] for job in jobs} == {spec}
    finally:
        del table.ROWS[name]
