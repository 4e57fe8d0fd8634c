"""Populations (population.py): P seeds trained as one network stack give each seed's own numbers, bit for bit."""
import dataclasses
import os
import signal

import numpy as np
import pytest

from tinyoraac import nn, oraac
from tinyoraac.experiments import car
from tinyoraac.training import checkpoint, online, population
from tinyoraac.envs import car as car_env
from tinyoraac.utils import DivergenceError, TinyOraacError, TrainingInterrupted

SEEDS = (3, 4)


def _configs(algo, env_steps=1300, **kw):
    """Short car runs with the recipe: 300 environment steps of updates (600), the actor released at 200."""
    cfg = car.CarConfig(env_steps=env_steps, warmup=1000, online={"actor_delay": 200, "log_every": 50, **kw})
    return [cfg.run_config(algo, s) for s in SEEDS]


def _train(cfg, **kw):
    return online.train(car.agent_of(cfg), cfg, car_env.make, car.S_MEAN, car.S_STD, progress=False,
                        prefix=car.drive_to_random_speed, **kw)


def _train_population(cfgs, **kw):
    """The runs ``cfgs`` as one population of the first one's agent (the car's table: experiments/car.py)."""
    return population.train(car.agent_of(cfgs[0]), cfgs, car_env.make, car.S_MEAN, car.S_STD, progress=False,
                            prefix=car.drive_to_random_speed, **kw)


def _assert_same_run(alone, together, what):
    tree_a, tree_b = checkpoint.agent_tree(alone["state"]), checkpoint.agent_tree(together["state"])
    leaves_a, leaves_b = nn.tree_leaves(tree_a), nn.tree_leaves(tree_b)
    assert [p for p, _ in leaves_a] == [p for p, _ in leaves_b]
    for (path, x), (_, y) in zip(leaves_a, leaves_b):       # parameters, targets, Adam moments and step counts
        np.testing.assert_array_equal(x, y, err_msg=f"{what}: {path}")
    assert together["log"] == alone["log"], what             # the losses each agent logged
    assert together["episodes"] == alone["episodes"], what
    assert together["state"].step == alone["state"].step


@pytest.mark.parametrize("algo", ["raac", "d4pg", "wcpg"])
def test_each_seed_of_a_population_ends_with_exactly_its_own_run(algo):
    cfgs = _configs(algo)
    together = _train_population(cfgs)
    for cfg, h in zip(cfgs, together):
        _assert_same_run(_train(cfg), h, f"{algo} seed {cfg.agent.seed}")
    assert together[0]["state"].step == 600
    a, b = (nn.tree_leaves(h["state"].params["actor"])[-1][1] for h in together)
    assert not np.array_equal(a, b)                          # the seeds did learn different actors


def test_linear_of_a_stack_is_each_layers_linear_forward_and_backward():
    import autograd
    rng = np.random.default_rng(0)
    layers = [nn.init_linear(rng, 5, 3) for _ in range(3)]
    stacked = nn.tree_map(lambda *x: np.stack(x), *layers)                      # W (3, 5, 3), b (3, 3)
    x = rng.standard_normal((3, 4, 6, 5)).astype(np.float32)                    # (P, B, N, n_in)
    w = rng.standard_normal((3, 4, 6, 3)).astype(np.float32)                    # weights of a scalar loss
    for activate in (False, True):
        out = nn.linear(stacked, x, activate)
        g_layer, g_x = autograd.grad(lambda L, x: (nn.linear(L, x, activate) * w).sum(), argnum=(0, 1))(stacked, x)
        for p in range(3):
            np.testing.assert_array_equal(out[p], nn.linear(layers[p], x[p], activate))
            gl, gx = autograd.grad(lambda L, x: (nn.linear(L, x, activate) * w[p]).sum(),
                                   argnum=(0, 1))(layers[p], x[p])
            np.testing.assert_array_equal(g_layer["W"][p], gl["W"])
            np.testing.assert_array_equal(g_layer["b"][p], gl["b"])
            np.testing.assert_array_equal(g_x[p], gx)


def _states(cfgs):
    rng = [np.random.default_rng(c.agent.seed) for c in cfgs]
    low, high = np.array([-1.0], np.float32), np.array([1.0], np.float32)
    return [oraac.init(c.agent, 2, 1, low, high, g) for c, g in zip(cfgs, rng)]


def test_agents_of_a_population_are_views_of_its_slices():
    states = _states(_configs("raac"))
    pop = population.stack(states)
    assert pop.params["critic"]["psi_s"]["W"].shape == (2, 2, 64)
    states[1].params["critic"]["psi_s"]["W"][0, 0] = 42.0                     # an agent's array is its slice
    assert pop.params["critic"]["psi_s"]["W"][1, 0, 0] == 42.0
    assert np.shares_memory(states[0].opts["critic"].m["f"][0]["W"], pop.opts["critic"].m["f"][0]["W"])
    states[0].opts["actor"].lr = 0.0                                           # the schedule is the population's
    assert pop.opts["actor"].lr == 0.0
    with pytest.raises(TinyOraacError, match="population.update"):
        states[0].opts["critic"].step(states[0].params["critic"], states[0].params["critic"])


def test_populations_refuse_agents_that_differ_in_more_than_the_seed():
    a, b = _configs("raac")
    with pytest.raises(TinyOraacError, match="lr_critic"):
        population.stack(_states([a, dataclasses.replace(b, agent=dataclasses.replace(b.agent, lr_critic=3e-3))]))
    with pytest.raises(TinyOraacError, match="lr_critic"):
        _train_population([a, dataclasses.replace(b, agent=dataclasses.replace(b.agent, lr_critic=3e-3))])
    with pytest.raises(TinyOraacError, match="env_steps"):
        _train_population([a, dataclasses.replace(b, env_steps=1400)])
    with pytest.raises(TinyOraacError, match="best of n"):
        population.stack([oraac.init(oraac.Config(seed=s, n_action_samples=2), 3, 1, -1.0, 1.0, s) for s in (0, 1)])
    from tinyoraac.baselines import bear
    with pytest.raises(TinyOraacError, match="bear"):
        population.stack([bear.init(bear.Config(seed=s), 3, 1, -1.0, 1.0, s) for s in (0, 1)])
    with pytest.raises(TinyOraacError, match="O-RAAC takes a tinyoraac.oraac.Config, got a tinyoraac.baselines.wcpg"):
        _train_population([a, dataclasses.replace(b, agent=car.agent_config("wcpg", 4))])   # one agent per population


def test_raac_and_d4pg_train_as_one_population_each_its_own_run():
    """Agents may differ in their distortion (part 3 of issue 20): RAAC (CVaR_0.1) beside D4PG (neutral)."""
    raac, _ = _configs("raac", env_steps=1150, actor_delay=100)          # 300 updates, the actors move after 100
    _, d4pg = _configs("d4pg", env_steps=1150, actor_delay=100)
    together = _train_population([raac, d4pg])
    for cfg, h in zip((raac, d4pg), together):
        _assert_same_run(_train(cfg), h, f"{cfg.agent.distortion.spec} seed {cfg.agent.seed}")
    assert [h["state"].config.distortion.spec for h in together] == ["cvar:0.1", "neutral"]


def test_ctrl_c_stops_all_runs_at_one_step_and_they_resume_exactly(tmp_path, monkeypatch):
    cfgs = _configs("raac")
    full = _train_population(cfgs)
    dirs = [tmp_path / f"seed{c.agent.seed}" for c in cfgs]
    real_save, saves = checkpoint.save_raw, []

    def save_then_ctrl_c(*args):
        real_save(*args)
        saves.append(1)
        if len(saves) == 3:                   # Ctrl-C in the middle of the second round (step 1100, 200 updates)
            os.kill(os.getpid(), signal.SIGINT)
    monkeypatch.setattr(checkpoint, "save_raw", save_then_ctrl_c)
    with pytest.raises(TrainingInterrupted, match="interrupted at step 1100"):
        _train_population(cfgs, checkpoint_dirs=dirs, checkpoint_every=550)
    monkeypatch.setattr(checkpoint, "save_raw", real_save)
    assert len(saves) == 4                                                    # the round's other run, then stop
    steps = [checkpoint.load_raw(d)[1]["step"] for d in dirs]
    assert steps[0] == steps[1] and 0 < steps[0] < 600                        # both saved at the same update
    resumed = _train_population(cfgs, checkpoint_dirs=dirs, checkpoint_every=550, resume=True)
    for c, a, b in zip(cfgs, full, resumed):
        _assert_same_run(a, b, f"seed {c.agent.seed}")


def test_car_jobs_split_the_seeds_into_populations():
    cfg = car.CarConfig(seeds=(0, 1, 2, 3, 4), algos=("raac", "wcpg"), population=2)
    assert car.jobs_of(cfg) == [("raac", (0, 1)), ("raac", (2, 3)), ("raac", (4,)),
                                ("wcpg", (0, 1)), ("wcpg", (2, 3)), ("wcpg", (4,))]
    assert car.jobs_of(car.CarConfig()) == [(a, (0, 1, 2)) for a in ("raac", "d4pg", "wcpg")]
    with pytest.raises(TinyOraacError, match="population"):
        car.CarConfig(population=-1).check()
    with pytest.raises(TinyOraacError, match="seeds are numbers ≥ 0, each once"):
        car.CarConfig(seeds=(1, 1)).check()


def test_the_car_experiment_gives_the_same_table_with_and_without_populations(tmp_path):
    kw = dict(algos=("raac", "wcpg"), seeds=(0, 1), env_steps=400, warmup=200, eval_episodes=20, workers=1,
              checkpoint_every=0, online={"actor_delay": 50})          # the actors move after 50 updates
    together = car.run(car.CarConfig(out=str(tmp_path / "a"), **kw), progress=False)
    alone = car.run(car.CarConfig(out=str(tmp_path / "b"), population=1, **kw), progress=False)
    strip = lambda res: {a: [{k: v for k, v in row.items() if k != "train_seconds"} for row in e["per_seed"]]
                         for a, e in res["algorithms"].items()}
    assert strip(together) == strip(alone)
    for r, q in zip(together["runs"], alone["runs"]):
        np.testing.assert_array_equal(r["returns"], q["returns"])
        np.testing.assert_array_equal(r["quantiles"], q["quantiles"])
        np.testing.assert_array_equal(r["actions"], q["actions"])
    assert not np.array_equal(together["runs"][0]["actions"][:5], together["runs"][1]["actions"][:5])


def test_final_agent_restores_the_policy_the_car_experiment_evaluated(tmp_path):
    from tinyoraac.envs import car as car_env
    from tinyoraac.training import evaluate
    cfg = car.CarConfig(algos=("raac",), seeds=(0, 1), env_steps=400, warmup=200, eval_episodes=5, workers=1,
                        checkpoint_every=200, out=str(tmp_path), online={"actor_delay": 50})
    with pytest.raises(TinyOraacError, match="no checkpoint of RAAC seed 0"):
        car.final_agent(cfg, "raac", 0)                                # nothing trained yet: said, not a fresh agent
    res = car.run(cfg, progress=False)
    for r in res["runs"]:
        rc, agent, st = car.final_agent(cfg, "raac", r["seed"])
        assert st.step == r["per_seed"]["updates"]
        out = evaluate.evaluate(car_env.make, lambda s: agent.act(st, s), cfg.eval_episodes, record=True,
                                seed=1_000_000 + 10_000 * r["seed"], gamma=rc.agent.gamma)   # as car.run evaluated it
        L = int(out["lengths"][0])                                     # the dynamics are deterministic: one path
        np.testing.assert_array_equal(out["actions"][0, :L], r["actions"])
        np.testing.assert_array_equal(out["returns"], r["returns"])


class NanAfter:
    """CVaR_0.1 for its first ``n`` calls, NaN from then on: RAAC's actor loss turns NaN at a known update, after
    that update has already stepped the critic (so the population must undo it). One per run: it counts."""
    __name__ = "nan_after"

    def __init__(self, n):
        self.n, self.calls = n, 0

    def __call__(self, u):
        self.calls += 1
        tau = 0.1 * np.asarray(u, np.float32)
        return tau if self.calls <= self.n else np.full_like(tau, np.nan)


def test_a_diverged_seed_stops_as_alone_and_the_others_train_on_exactly_as_alone(tmp_path):
    """Issue: one diverged seed of a car population stopped every seed. Now it stops where it stops alone, with
    the same error and checkpoint, and the others (here first the two of them, then one) end as their runs alone."""
    def configs():   # the diverging run first (the one whose progress bar shows), then two that do not diverge
        kw = dict(env_steps=1150, warmup=1000, online={"actor_delay": 100, "log_every": 50})   # 300 updates
        nan = car.CarConfig(distortion=NanAfter(2 + 150), **kw)      # 2: the contract's check calls it twice
        return [nan.run_config("raac", 3), car.CarConfig(**kw).run_config("raac", 4),
                car.CarConfig(**kw).run_config("d4pg", 3)]
    kw = dict(checkpoint_every=100)
    alone = [_train(c, checkpoint_dir=tmp_path / f"alone{p}", **kw) if p else None
             for p, c in enumerate(configs())]
    with pytest.raises(DivergenceError, match="the actor loss is nan") as solo_error:
        _train(configs()[0], checkpoint_dir=tmp_path / "alone0", **kw)
    dirs = [tmp_path / f"pop{p}" for p in range(3)]
    together = _train_population(configs(), checkpoint_dirs=dirs, **kw)
    assert isinstance(together[0], DivergenceError)
    assert str(together[0]) == str(solo_error.value).replace("alone0", "pop0")     # the same update, the same error
    for p in (1, 2):
        _assert_same_run(alone[p], together[p], f"run {p} of a population with a diverged run")
        assert together[p]["state"].step == 300
    a, b = checkpoint.load_raw(tmp_path / "alone0"), checkpoint.load_raw(dirs[0])  # its last good checkpoint
    assert a[1]["step"] == b[1]["step"]
    for (path, x), (_, y) in zip(nn.tree_leaves(a[0]), nn.tree_leaves(b[0])):
        np.testing.assert_array_equal(x, y, err_msg=path)
