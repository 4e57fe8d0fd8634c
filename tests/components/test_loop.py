"""The offline training loop (loop.py) through every agent that uses it: O-RAAC, O-WCPG and BEAR.

Same seed → same parameters, another seed → others; the best checkpoint is the best CVaR_0.1; a run that
crashes and is resumed from its checkpoint ends with the uninterrupted run's parameters; divergence is reported.
"""
import functools

import numpy as np
import pytest

from tinyoraac import nn, oraac
from tinyoraac.baselines import bear, wcpg
from tinyoraac.training import loop
from tinyoraac.utils import DivergenceError

from conftest import tiny_dataset  # tests/conftest.py

S, A = 3, 2
LOOP = dict(steps=20, eval_every=5, log_every=5)
AGENTS = {  # name -> (train function, tiny config factory)
    "oraac": (functools.partial(loop.train, oraac.AGENT),
              lambda **kw: oraac.Config(critic_width=8, actor_hidden=(8,), vae_hidden=(8,), batch_size=16, **LOOP, **kw)),
    "o-wcpg": (functools.partial(loop.train, wcpg.AGENT),
               lambda **kw: wcpg.Config(use_vae=True, critic_width=8, actor_hidden=(8,), vae_hidden=(8,), batch_size=16,
                                        **LOOP, **kw)),
    "bear": (functools.partial(loop.train, bear.AGENT),
             lambda **kw: bear.Config(critic_hidden=(8,), actor_hidden=(8,), vae_hidden=(8,), batch_size=16,
                                      warmstart_steps=5, **LOOP, **kw)),
}


@pytest.fixture(scope="module")
def tiny():
    return tiny_dataset(T=300, S=S, A=A)


@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_same_seed_same_parameters_other_seed_other(agent, tiny):
    train, cfg = AGENTS[agent]
    a, b, c = (train(cfg(seed=s), tiny, progress=False)["state"].params for s in (0, 0, 1))
    assert all(np.array_equal(x, y) for (_, x), (_, y) in zip(nn.tree_leaves(a), nn.tree_leaves(b)))
    assert not np.array_equal(a["actor"][0]["W"], c["actor"][0]["W"])


@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_resume_gives_the_uninterrupted_parameters_and_best_is_by_cvar(agent, tiny, tmp_path):
    train, cfg = AGENTS[agent]
    scores = iter([3.0, 7.0, 1.0, 2.0])
    full = train(cfg(), tiny, evaluate=lambda f: {"cvar_0.1": next(scores)}, progress=False)
    assert full["best"]["step"] == 10 and [e["step"] for e in full["evals"]] == [5, 10, 15, 20]
    assert not np.array_equal(full["best"]["params"]["actor"][0]["W"], full["state"].params["actor"][0]["W"])

    def crash_at_15(f, calls=[]):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("killed")
        return {"cvar_0.1": 0.0}
    with pytest.raises(RuntimeError):
        train(cfg(), tiny, evaluate=crash_at_15, checkpoint_dir=tmp_path, checkpoint_every=10, progress=False)
    resumed = train(cfg(), tiny, evaluate=lambda f: {"cvar_0.1": 0.0}, checkpoint_dir=tmp_path,
                    checkpoint_every=10, resume=True, progress=False)
    for (path, x), (_, y) in zip(nn.tree_leaves(full["state"].params), nn.tree_leaves(resumed["state"].params)):
        np.testing.assert_array_equal(x, y, err_msg=path)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_divergence_is_reported(agent, tiny):
    train, cfg = AGENTS[agent]
    with pytest.raises(DivergenceError, match="diverged"):
        train(cfg(reward_scale=1e38), tiny, progress=False)
