"""The critic-fidelity check (tinyoraac/experiments/fidelity.py, python -m tinyoraac.fidelity): rollouts really start
from the dataset's states, the summary's shares are right by hand, and the whole check gives a critic that knows the
tail (an independent Monte Carlo estimate) its full share of the gap and a flat critic none of it."""
import json
from types import SimpleNamespace

import numpy as np
import pytest

from tinyoraac import data, fidelity as command
from tinyoraac.data.policies import load_policy
from tinyoraac.envs.mujoco import make_env
from tinyoraac.experiments import fidelity, offline
from tinyoraac.metrics import cvar
from tinyoraac.plots import close, fidelity as plots_fidelity
from tinyoraac.training import evaluate

DATASET = "halfcheetah-expert"


@pytest.fixture(scope="module")
def small_cheetah():
    return data.make(DATASET, size=20_000, seed=0, verbose=False)


def test_start_at_replays_the_datasets_own_step(small_cheetah):
    ds = small_cheetah
    for i in (5, 1234, 9876):
        env = fidelity.StartAt(make_env(DATASET), ds["infos/qpos"][i], ds["infos/qvel"][i])
        obs, _ = env.reset(seed=3)
        np.testing.assert_allclose(obs, ds["observations"][i], atol=1e-5)
        nxt, _, _, _, info = env.step(ds["actions"][i])
        np.testing.assert_allclose(nxt, ds["next_observations"][i], rtol=1e-3, atol=1e-3)
        assert info["reward_bar"] == pytest.approx(ds["rewards_bar"][i], abs=1e-3)


def test_summary_by_hand():
    tau = fidelity.TAU
    two_point = np.where(tau < 0.2, -50.0, 50.0)[None].repeat(3, 0)        # mean 30, CVaR_0.1 −50
    G = np.array([[-50.0] * 2 + [50.0] * 8] * 3)                           # the same distribution, 10 samples
    right = fidelity.group_summary(two_point, G)
    assert right["learned_mean"] == pytest.approx(30) and right["learned_cvar"] == pytest.approx(-50)
    assert right["true_gap"] == pytest.approx(80) and right["captured"] == pytest.approx(1)
    assert right["cvar_error_share"] == pytest.approx(0, abs=1e-9)
    flat = fidelity.group_summary(np.full_like(two_point, 30.0), G)        # the mean without the tail
    assert flat["captured"] == pytest.approx(0) and flat["cvar_error"] == pytest.approx(80)
    assert flat["cvar_error_share"] == pytest.approx(1)
    no_tail = fidelity.group_summary(two_point, np.full_like(G, 7.0))      # nothing to learn: shares undefined
    assert no_tail["captured"] is None and no_tail["cvar_error_share"] is None


def test_horizon_cuts_where_the_discount_is_negligible():
    assert fidelity.horizon(0.9) == 59 and 0.9 ** 59 < fidelity.TAIL < 0.9 ** 58
    assert fidelity.horizon(0.0) == 1


@pytest.mark.long(25)
def test_a_critic_with_the_tail_captures_the_gap_and_a_flat_one_does_not(small_cheetah):
    ds, behaviour = small_cheetah, load_policy("halfcheetah-expert")
    act = lambda s: behaviour.act(s)
    picks = fidelity.pick_states(ds, 4, seed=1)
    envs = [fidelity.StartAt(make_env(DATASET), ds["infos/qpos"][0], ds["infos/qvel"][0]) for _ in range(60)]
    # the reference: an independent Monte Carlo estimate of Z(s, π(s)) from each state (other penalty draws)
    reference = {}
    for i in np.concatenate([picks["risky"], picks["safe"]]):
        G = fidelity.rollout_returns(envs, act, ds["infos/qpos"][i], ds["infos/qvel"][i], 0.9, 59,
                                     seed=evaluate.FINAL_SEED + 50_000)
        reference[np.float32(ds["observations"][i]).tobytes()] = G

    def quantiles(tail):
        def read(state, s, a, tau):            # (n, S) -> (n, 200): the reference's quantiles, or its flat mean
            G = [reference[np.float32(x).tobytes()] for x in s]
            return np.stack([np.quantile(g, tau[0], method="inverted_cdf") if tail else np.full(tau.shape[1], g.mean())
                             for g in G])
        return read

    state = SimpleNamespace(config=SimpleNamespace(gamma=0.9))
    knows = SimpleNamespace(act=lambda st, s: act(s), quantiles=quantiles(True))
    flat = SimpleNamespace(act=lambda st, s: act(s), quantiles=quantiles(False))
    good = fidelity.critic_fidelity(knows, state, ds, DATASET, states=4, episodes=60, seed=1)
    bad = fidelity.critic_fidelity(flat, state, ds, DATASET, states=4, episodes=60, seed=1)
    risky = good["risky"]
    # the averaged quantile functions carry the group's numbers: their mean and CVaR_0.1 (eq. 7) are the averages
    assert risky["true_quantiles"].mean() == pytest.approx(risky["true_mean"], abs=0.5)
    assert risky["learned_quantiles"][fidelity.TAU < 0.1].mean() == pytest.approx(risky["learned_cvar"])
    assert risky["true_gap"] > 10                      # the risky states have a tail to learn
    assert 0.7 < risky["captured"] < 1.3 and risky["cvar_error_share"] < 0.3, risky
    assert abs(bad["risky"]["captured"]) < 1e-9 and bad["risky"]["cvar_error_share"] > 0.7, bad["risky"]
    assert good["risky"]["true_cvar"] == pytest.approx(bad["risky"]["true_cvar"])   # the same rollouts
    assert [p["index"] for p in good["per_state"]] == list(picks["risky"]) + list(picks["safe"])
    x = np.array([p["x"] for p in good["per_state"]])
    thr = ds["metadata"]["risk"]["threshold"]
    assert np.all(x[:4] > thr) and np.all(x[4:] <= thr)
    per = good["per_state"][0]
    assert per["true_cvar"] == pytest.approx(cvar(reference[np.float32(ds["observations"][per["index"]]).tobytes()], 0.1),
                                             abs=60)   # same state, independent draws


@pytest.mark.long(20)
def test_the_command_checks_a_run_and_refuses_what_it_cannot_check(small_cheetah, tmp_path, capsys):
    run = tmp_path / "run"
    cfg = offline.OfflineConfig(dataset=DATASET, eval_episodes=2, final_episodes=2, data_size=20_000,
                                settings={"steps": 20, "eval_every": 10, "batch_size": 64})
    offline.run(cfg, run, dataset=small_cheetah)
    assert command.main([str(tmp_path / "nothing")]) == 2
    assert "not an offline run folder" in capsys.readouterr().err
    (tmp_path / "bear").mkdir()
    (tmp_path / "bear" / "run.json").write_text(json.dumps({"algo": "bear"}))
    assert command.main([str(tmp_path / "bear")]) == 2
    assert "only the O-RAAC family" in capsys.readouterr().err
    assert command.main([str(run), "--states", "0"]) == 2
    assert not (run / "fidelity_selected.json").exists()           # refused before any work
    assert command.main([str(run), "--states", "2", "--episodes", "3"]) == 0
    out = json.loads((run / "fidelity_selected.json").read_text())
    assert out["states"] == 2 and out["episodes"] == 3 and out["step"] in (10, 20)
    assert set(out["risky"]) >= {"learned_cvar", "true_cvar", "captured", "cvar_error_share"}
    assert len(out["risky"]["learned_quantiles"]) == len(fidelity.TAU) and (run / "fidelity_selected.png").stat().st_size
    assert "captured" in capsys.readouterr().out
    fig = plots_fidelity.compare({"one": out, "two": out, "three": out, "four": out}, "risky", tmp_path / "c.png",
                                 ncol=3)                        # 2 rows of 3 panels, the last two empty
    shown = [ax for ax in fig.axes if ax.axison]
    assert [ax.get_title().split("\n")[0] for ax in shown] == ["one", "two", "three", "four"]
    assert (tmp_path / "c.png").stat().st_size and len(shown[0].lines) == 2
    close(fig)
