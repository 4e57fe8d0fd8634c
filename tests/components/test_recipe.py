"""Table 1's recipe as presets: the critic-first half, λ per environment, the previous recipe by name.

The recipe's numbers come from docs/critic.md's study ("Which recipe"); these tests check that the presets hold it,
that it scales with any --steps, and that a run made at it really keeps the actor still and evaluates nothing
before the half.
"""
import numpy as np
import pytest

from conftest import hopper_dataset
from tinyoraac import oraac
from tinyoraac.agent import AgentConfig, PerturbationConfig
from tinyoraac.baselines import bear, wcpg
from tinyoraac.experiments import algorithms, offline, table
from tinyoraac.training import loop
from tinyoraac.utils import TinyOraacError

SIX = ["halfcheetah-medium", "halfcheetah-expert", "hopper-medium", "hopper-expert", "walker2d-medium",
       "walker2d-expert"]


@pytest.mark.parametrize("dataset", SIX)
@pytest.mark.parametrize("algo", ["oraac", "o-d4pg", "o-wcpg"])
def test_the_cpu_preset_is_the_critic_first_recipe_with_its_lambda_per_environment(algo, dataset):
    cfg = algorithms.agent_config(algo, dataset, seed=0)
    hopper = dataset.startswith("hopper")
    assert (cfg.steps, cfg.critic_first, cfg.eval_start, cfg.eval_every) == (12_000, 6_000, 6_000, 600)
    assert (cfg.gamma, cfg.mu, cfg.lr_critic) == (0.9, 0.05, 3e-3)
    assert cfg.lam == (0.05 if hopper else 0.1) == algorithms.default_lam(dataset)
    assert cfg.lr_actor == (3e-5 if hopper else 1e-4)


def test_every_row_has_the_same_budget_and_the_paper_keeps_its_lambda():
    """BEAR (no critic-first phase: it is not a perturbation actor) evaluates at the same steps as the others."""
    b = algorithms.agent_config("bear", "hopper-medium", seed=0)
    assert (b.steps, b.eval_start, b.eval_every, b.lr_critic) == (12_000, 6_000, 600, bear.Config().lr_critic)
    assert algorithms.agent_config("oraac", "halfcheetah-medium-paper", seed=0).lam == 0.5
    paper = algorithms.agent_config("oraac", "hopper-medium", seed=0, preset="paper")
    assert (paper.lam, paper.critic_first, paper.eval_start, paper.lr_actor) == (0.25, 0, 0, 1e-4)
    assert algorithms.agent_config("raac", "hopper-medium", seed=0).lam == 1.0          # the variant fixes it


def test_the_previous_recipe_is_kept_by_name():
    """``--preset cpu-6k`` reproduces the runs of docs/results.md's studies made before the critic-first recipe."""
    cfg = offline.OfflineConfig(dataset="hopper-medium", preset="cpu-6k").agent
    assert (cfg.steps, cfg.eval_every, cfg.eval_start, cfg.critic_first) == (6_000, 300, 0, 0)
    assert (cfg.lam, cfg.lr_critic, cfg.lr_actor, cfg.gamma, cfg.mu) == (0.25, 1e-3, 1e-4, 0.9, 0.05)
    assert algorithms.default_lam("walker2d-expert", "cpu-6k") == 0.25


@pytest.mark.parametrize("steps, half", [(2_000, 1_000), (2_001, 1_000), (40, 20), (1, 0), (24_000, 12_000)])
def test_the_phases_are_shares_of_the_steps(steps, half):
    """A run's own --steps keep the recipe's shape: the critic-first phase and the first evaluation at the half."""
    cfg = algorithms.agent_config("oraac", "walker2d-medium", seed=0, settings={"steps": steps})
    assert (cfg.critic_first, cfg.eval_start, cfg.eval_every) == (half, half, max(1, steps // 20))
    given = algorithms.agent_config("oraac", "walker2d-medium", 0, settings={"steps": 2_000, "critic_first": 300})
    assert (given.critic_first, given.eval_start) == (300, 1_000)          # a phase given is kept as given
    assert oraac.Config.preset("cpu", steps=3_000).critic_first == 1_500   # the preset itself, without a dataset


def test_presets_merge_along_the_classes():
    assert "cpu-6k" in oraac.Config.presets() and "cpu-6k" in bear.Config.presets()
    assert PerturbationConfig.preset("cpu", dataset="hopper-expert").lr_actor == 3e-5
    assert AgentConfig.preset("cpu", dataset="hopper-expert").lr_actor == AgentConfig().lr_actor   # not a perturbation
    assert wcpg.Config.preset("cpu", dataset="halfcheetah-medium").variance == "critic"
    assert oraac.Config.preset("cpu", dataset="pendulum-medium").lam == PerturbationConfig().lam   # no entry: the field's
    with pytest.raises(TinyOraacError, match="preset must be one of 'cpu', 'cpu-6k', 'paper', got 'cpu6k'"):
        offline.OfflineConfig(preset="cpu6k")


def test_a_lambda_sweep_names_the_recipes_own_lambda_as_table_1s_run(tmp_path):
    jobs = table.make_jobs(["halfcheetah-expert", "hopper-expert"], ["O-RAAC_0.1"], [0], tmp_path,
                           lambdas=(0.05, 0.1, 0.25))
    names = sorted(str(folder.relative_to(tmp_path)) for _, _, folder in jobs)
    assert names == ["halfcheetah-expert/O-RAAC_0.1/lam0.05/seed0", "halfcheetah-expert/O-RAAC_0.1/lam0.25/seed0",
                     "halfcheetah-expert/O-RAAC_0.1/seed0", "hopper-expert/O-RAAC_0.1/lam0.1/seed0",
                     "hopper-expert/O-RAAC_0.1/lam0.25/seed0", "hopper-expert/O-RAAC_0.1/seed0"]


def test_a_run_at_the_recipe_evaluates_only_after_its_critic_first_half():
    """The first half of a run at the recipe steps the critic and the VAE alone (``critic_first``, whose meaning
    tests/components/test_oraac.py checks); no checkpoint of that half can be selected."""
    cfg = algorithms.agent_config("oraac", "hopper-medium", seed=0, settings={
        "steps": 40, "critic_width": 8, "critic_f_hidden": 8, "actor_hidden": (8,), "vae_hidden": (8,),
        "batch_size": 16, "n_quantiles": 4, "n_target_quantiles": 4, "n_actor_quantiles": 2, "eval_every": 5})
    assert cfg.critic_first == 20
    out = loop.train(oraac.AGENT, cfg, hopper_dataset(), progress=False,
                     evaluate=lambda act: {"cvar_0.1": 0.0, "mean": 0.0})
    assert [e["step"] for e in out["evals"]] == [25, 30, 35, 40]     # after the half (eval_start = 20)
