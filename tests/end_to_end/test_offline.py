"""The offline protocol: CVaR of hand-made returns, batched = one-by-one evaluation, a short run that beats the
behaviour's CVaR, the sweep's skip-finished logic, and the two CLIs."""
import concurrent.futures as cf
import json
import subprocess
import sys

import numpy as np
import pytest

from tinyoraac import data
from tinyoraac.agent import AgentConfig
from tinyoraac.experiments import offline, table
from tinyoraac.training import checkpoint, evaluate
from tinyoraac.envs.mujoco import make_env
from tinyoraac.metrics import cvar
from tinyoraac.utils import TinyOraacError

from conftest import sweep_of  # tests/conftest.py

# ------------------------------------------------------------------------------------------ the CVaR metric
@pytest.mark.parametrize("returns, alpha, expected", [
    ([5.0], 0.1, 5.0),                                   # one episode: the return itself
    ([3.0, 1.0, 2.0], 0.1, 1.0),                         # fewer than 1/α episodes: the worst one
    (list(range(1, 11)), 0.1, 1.0),                      # 10 episodes: the worst one
    (list(range(1, 21)), 0.1, 1.5),                      # 20 episodes: mean of the worst two
    (list(range(1, 16)), 0.1, (1 + 0.5 * 2) / 1.5),      # α·n = 1.5: the second enters with weight ½
    ([4.0, -2.0, 7.0, 1.0], 1.0, 2.5),                   # α = 1 is the mean
    ([2.0] * 7, 0.1, 2.0),
])
def test_cvar_of_hand_made_returns(returns, alpha, expected):
    assert cvar(returns, alpha) == pytest.approx(expected)


@pytest.mark.parametrize("bad, message", [([], "zero returns"), ([1.0, np.nan], "non-finite")])
def test_cvar_refuses_empty_or_nan(bad, message):
    with pytest.raises(TinyOraacError, match=message):
        cvar(bad)


# ------------------------------------------------------------------------------------------ batched evaluation
def test_batched_evaluation_equals_one_by_one():
    rng = np.random.default_rng(0)
    M = rng.normal(scale=0.3, size=(11, 3))
    policy = lambda s: np.tanh(s @ M)            # any deterministic policy on (n, S)
    batched = evaluate.rollouts([make_env("hopper-medium") for _ in range(4)], policy, seed=7)
    for i in range(4):
        alone = evaluate.rollouts([make_env("hopper-medium")], policy, seed=7 + i)
        for key in ("returns", "lengths", "risky", "penalties"):
            np.testing.assert_array_equal(batched[key][i], alone[key][0], err_msg=key)


# ------------------------------------------------------------------------------------------ a short offline run
@pytest.fixture(scope="module")
def small_hopper():
    return data.make("hopper-medium", size=20_000, seed=0, verbose=False)


@pytest.mark.long(50)
def test_short_offline_run_beats_the_behaviour_cvar(small_hopper, tmp_path):
    behaviour = cvar(data.episode_returns(small_hopper), 0.1)
    cfg = offline.OfflineConfig(dataset="hopper-medium", eval_episodes=10, final_episodes=30,
                                settings={"steps": 1500, "eval_every": 300, "batch_size": 128, "vae_hidden": (64, 64)})
    res = offline.run(cfg, tmp_path, dataset=small_hopper)
    assert res["selected"]["cvar_0.1"] > behaviour + 50, (res["selected"], behaviour)
    assert [e["step"] for e in res["evals"]] == [900, 1200, 1500]     # after the recipe's critic-first half
    best = max(res["evals"], key=lambda e: e["cvar_0.1"])["step"]
    assert res["selected"]["step"] == best                                   # selection by CVaR_0.1
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["label"] == "O-RAAC_0.1" and saved["config"]["agent"]["steps"] == 1500
    assert (tmp_path / "selected.npz").exists() and (tmp_path / "final.npz").exists()
    for key in ("cvar_0.1", "mean", "duration", "risky_steps", "risky_fraction"):
        assert np.isfinite(saved["selected"][key]) and np.isfinite(saved["final"][key])


def test_offline_config_errors_list_the_valid_names():
    with pytest.raises(TinyOraacError, match="hopper-medium"):
        offline.OfflineConfig(dataset="hopper-easy")
    with pytest.raises(TinyOraacError, match="o-d4pg"):
        offline.OfflineConfig(algo="bcq")


def test_labels_follow_table_1():
    mk = lambda algo="oraac", **settings: offline.OfflineConfig(algo=algo, settings=settings).label
    assert mk(distortion="cvar:0.1") == "O-RAAC_0.1" and mk(distortion="cpw:0.71") == "O-RAAC_CPW"
    assert mk(algo="o-d4pg") == "O-D4PG" and mk(distortion="wang:-0.75") == "O-RAAC[wang:-0.75]"


def test_raac_and_o_d4pg_configs():
    raac = offline.OfflineConfig(algo="raac").agent
    assert raac.use_vae is False and raac.lam == 1.0 and raac.distortion.spec == "cvar:0.1"
    assert offline.OfflineConfig(algo="o-d4pg").agent.distortion.spec == "neutral"
    assert offline.OfflineConfig(dataset="halfcheetah-medium-paper").agent.lam == 0.5   # the paper's λ
    assert offline.OfflineConfig(dataset="halfcheetah-medium").agent.lam == 0.1   # Table 1's recipe's


@pytest.mark.parametrize("algo", ["oraac", "o-d4pg", "raac", "vae"])
def test_the_cpu_preset_keeps_table_1s_recipe_and_set_gives_the_cheaper_one(algo):
    """Table 1 was made with B = 256 and a d-wide critic merge; the recipe that halves the sweep (docs/speed.md) is
    ``--set critic_merge=16 --set batch_size=128``, and the paper preset keeps its own sizes."""
    cfg = offline.OfflineConfig(algo=algo).agent
    assert (cfg.critic_merge, cfg.batch_size, cfg.gamma, cfg.vae_hidden) == (None, 256, 0.9, (256, 256))
    cheap = offline.OfflineConfig(algo=algo, settings={"critic_merge": 16, "batch_size": 128}).agent
    assert (cheap.critic_merge, cheap.batch_size, cheap.gamma) == (16, 128, 0.9)
    paper = offline.OfflineConfig(algo=algo, preset="paper").agent
    assert (paper.critic_merge, paper.batch_size, paper.critic_width) == (16, 256, 256)


# ------------------------------------------------------------------------------------------ the sweep
def test_sweep_skips_finished_runs_and_takes_any_executor(small_hopper, tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(offline.data, "load", lambda *a, **k: small_hopper)
    real_run = offline.run
    monkeypatch.setattr(offline, "run", lambda cfg, out, **kw: calls.append(cfg.seed) or real_run(cfg, out, **kw))
    jobs = table.make_jobs(["hopper-medium"], ["Behavior"], 3, tmp_path)
    with cf.ThreadPoolExecutor(2) as ex:
        table.sweep(jobs, executor=ex, log=lambda *_: None)
    assert sorted(calls) == [0, 1, 2]
    table.sweep(jobs, workers=1, log=lambda *_: None)                       # all done: nothing runs
    assert sorted(calls) == [0, 1, 2]
    (jobs[1][2] / "results.json").unlink()                                  # one lost: only it runs again
    table.sweep(jobs, workers=1, log=lambda *_: None)
    assert sorted(calls) == [0, 1, 1, 2]
    more = table.make_jobs(["hopper-medium"], ["Behavior"], 4, tmp_path)    # a larger sweep reuses the smaller
    table.sweep(more, workers=1, log=lambda *_: None)
    assert sorted(calls) == [0, 1, 1, 2, 3]
    other = table.make_jobs(["hopper-medium"], ["Behavior"], 1, tmp_path, **sweep_of(final_episodes=50))
    assert not table.is_done(other[0][2], other[0][1])                     # other settings: not the same run
    cells = table.collect(more)["hopper-medium"]["Behavior"]
    assert len(cells["per_seed"]) == 4 and set(cells["summary"]) == {"cvar_0.1", "mean", "duration"}
    assert "| Behavior | 4 |" in table.markdown(table.collect(more))


def test_lambda_sweep_jobs_and_figure(tmp_path):
    jobs = table.make_jobs(["hopper-medium"], ["O-RAAC_0.1", "VAE"], 2, tmp_path, lambdas=(0.05, 0.25, 0.5))
    folders = sorted(str(f.relative_to(tmp_path)) for _, _, f in jobs)
    # λ runs get their own folders, except hopper-medium's default λ = 0.05, which is Table 1's run itself;
    # the VAE has no λ, so it is run once per seed, not once per λ
    assert folders == ["hopper-medium/O-RAAC_0.1/lam0.25/seed0", "hopper-medium/O-RAAC_0.1/lam0.25/seed1",
                       "hopper-medium/O-RAAC_0.1/lam0.5/seed0", "hopper-medium/O-RAAC_0.1/lam0.5/seed1",
                       "hopper-medium/O-RAAC_0.1/seed0", "hopper-medium/O-RAAC_0.1/seed1",
                       "hopper-medium/VAE/seed0", "hopper-medium/VAE/seed1"]
    assert [c.agent.lam for _, c, _ in jobs[:6]] == [0.05, 0.05, 0.25, 0.25, 0.5, 0.5]
    assert table.job_dir(tmp_path, jobs[0][1], "O-RAAC_0.1") == tmp_path / "hopper-medium/O-RAAC_0.1/seed0"
    # the default λ of a dataset is the same run as that λ given explicitly (so a λ sweep can reuse the table's)
    default = table.make_jobs(["hopper-medium"], ["O-RAAC_0.1"], 1, tmp_path)[0][1]
    explicit = table.make_jobs(["hopper-medium"], ["O-RAAC_0.1"], 1, tmp_path, lambdas=(0.05,))[0][1]
    assert default.to_dict() == explicit.to_dict()
    from tinyoraac.plots import offline as plots_offline
    fig = plots_offline.lambda_ablation({"hopper-medium": {0.1: [1.0, 3.0], 0.5: [-2.0]}}, tmp_path / "lam.png")
    (line,) = fig.axes[0].get_lines()[:1]
    assert list(line.get_xdata()) == [0.1, 0.5] and list(line.get_ydata()) == [2.0, -2.0]   # means over seeds
    assert (tmp_path / "lam.png").stat().st_size > 5_000


def test_agent_settings_get_their_own_folders_and_rows(small_hopper, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(offline.data, "load", lambda *a, **k: small_hopper)
    tiny = dict(steps=20, eval_every=10, eval_episodes=2, final_episodes=2, data_size=20_000)
    jobs = lambda: (table.make_jobs(["hopper-medium"], ["O-D4PG"], 1, tmp_path, **sweep_of(**tiny)),
                    table.make_jobs(["hopper-medium"], ["O-D4PG"], 1, tmp_path, lambdas=(0.1,),
                                    **sweep_of(agent={"batch_size": 16, "actor_hidden": [8, 8]}, **tiny)))
    base, sized = jobs()
    assert base[0][2] == tmp_path / "hopper-medium/O-D4PG/seed0"
    assert sized[0][2] == tmp_path / "hopper-medium/O-D4PG/lam0.1/actor_hidden8-8/batch_size16/seed0"
    table.sweep(base + sized, workers=1, log=lambda *_: None)
    res = json.loads((sized[0][2] / "results.json").read_text())
    assert (res["config"]["agent"]["batch_size"], res["config"]["agent"]["actor_hidden"]) == (16, [8, 8])
    assert json.loads((base[0][2] / "results.json").read_text())["config"]["agent"]["batch_size"] == 256  # untouched
    assert set(table.collect(base + sized)["hopper-medium"]) == {
        "O-D4PG", "O-D4PG λ=0.1 actor_hidden=8-8 batch_size=16"}
    # a changed default of the recipe (here B) makes the run another one: the sweep makes it again
    monkeypatch.setitem(AgentConfig.PRESETS, "cpu", {**AgentConfig.PRESETS["cpu"], "batch_size": 64})
    base, sized = jobs()                                         # today's jobs, at the changed recipe
    assert table.is_done(sized[0][2], sized[0][1]) and not table.is_done(base[0][2], base[0][1])
    assert table.current(base + sized) == sized                  # and a report leaves it out, saying so
    from tinyoraac import table as table_cli
    flags = ["--datasets", "hopper-medium", "--rows", "O-D4PG", "--seeds", "0", "--steps", "20", "--eval-every", "10",
             "--eval-episodes", "2", "--final-episodes", "2", "--data-size", "20000", "--out", str(tmp_path)]
    assert table_cli.main(["--report-only", "--no-figures"] + flags) == 2      # none of today's: nothing written
    err = capsys.readouterr().err
    assert f"nothing to report in {tmp_path}" in err and "1 was made with other defaults" in err
    assert str(base[0][2]) in err and not (tmp_path / "table.md").exists()
    table.sweep(base + sized, workers=1, log=lambda *_: None)
    assert table.is_done(base[0][2], base[0][1]) and checkpoint.load_raw(base[0][2])[1]["config"]["batch_size"] == 64
    assert table_cli.main(["--report-only", "--no-figures"] + flags) == 0
    out = capsys.readouterr().out
    assert "| O-D4PG | 1 |" in out and "note:" not in out             # made again: today's run, reported


def test_table_cli_refuses_an_unknown_agent_setting(tmp_path):
    env = {"TINYORAAC_CACHE": str(tmp_path), "OPENBLAS_NUM_THREADS": "1", "PATH": ""}
    out = subprocess.run([sys.executable, "-m", "tinyoraac.table", "--report-only", "--rows", "O-D4PG",
                          "--set", "batch_sise=64", "--out", str(tmp_path / "t")],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode != 0 and "batch_sise" in out.stderr and "Traceback" not in out.stderr


def test_unknown_row_is_refused(tmp_path):
    with pytest.raises(TinyOraacError, match="O-RAAC_0.1"):
        table.make_jobs(["hopper-medium"], ["BCQ"], 1, tmp_path)


# ------------------------------------------------------------------------------------------ the CLIs
def test_offline_cli_with_a_tiny_budget(tmp_path, small_hopper):
    cache = tmp_path / "cache"
    data.save(small_hopper, data.dataset_path("hopper-medium", 20_000, 0, cache / "datasets"))
    env = {"TINYORAAC_CACHE": str(cache), "TINYORAAC_QUIET": "1", "OPENBLAS_NUM_THREADS": "1", "PATH": ""}
    cmd = [sys.executable, "-m", "tinyoraac.offline", "--dataset", "hopper-medium", "--data-size", "20000",
           "--steps", "40", "--eval-every", "20", "--eval-episodes", "2", "--final-episodes", "3", "--set",
           "batch_size=32", "--set", "vae_hidden=[16, 16]", "--out", str(tmp_path / "run")]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "selected: CVaR_0.1" in out.stdout
    res = json.loads((tmp_path / "run" / "results.json").read_text())
    assert (res["config"]["agent"]["batch_size"], res["config"]["agent"]["vae_hidden"]) == (32, [16, 16])
    bad = subprocess.run(cmd[:3] + ["--algo", "bcq"], capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode != 0 and "unknown algorithm 'bcq'" in bad.stderr and "Traceback" not in bad.stderr


def test_a_redesigned_dataset_is_another_run(tmp_path, monkeypatch):
    """results.json records the dataset's design: after a redesign under the same name the sweep does not take
    the old run as finished, and resuming or loading it is refused with what to do."""
    import dataclasses
    from tinyoraac.envs import mujoco
    cfg = offline.OfflineConfig(dataset="hopper-medium", algo="behavior")   # no agent: no checkpoint
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "results.json").write_text(json.dumps({"config": cfg.to_dict()}))
    (folder / "run.json").write_text(json.dumps(cfg.to_dict()))
    assert table.is_done(folder, cfg) and offline.saved_config(folder).to_dict() == cfg.to_dict()
    spec = mujoco.DATASETS["hopper-medium"]
    redesigned = dataclasses.replace(spec, risk=dataclasses.replace(spec.risk, penalty=spec.risk.penalty + 1))
    monkeypatch.setitem(mujoco.DATASETS, "hopper-medium", redesigned)
    assert cfg.to_dict()["design"]["risk"]["penalty"] == spec.risk.penalty + 1
    assert not table.is_done(folder, cfg)
    with pytest.raises(TinyOraacError, match="earlier design of hopper-medium"):
        offline.saved_config(folder)


# ------------------------------------------------------------------------------------------ the shipped summary
def test_the_shipped_summary_holds_table_1_and_a_sweep_of_ones_own_takes_its_place(tmp_path):
    from tinyoraac.experiments import results
    summary = results.shipped()
    assert summary["command"].startswith("python -m tinyoraac.table") and summary["config"]["seeds"] == [0, 1, 2, 3, 4]
    cells, source = results.table1(list(table.MAIN_DATASETS), tmp_path / "no-sweep")
    assert "shipped summary" in source and set(cells) == set(table.MAIN_DATASETS)
    for rows in cells.values():
        assert {"O-RAAC_0.1", "O-D4PG", "VAE", "Behavior"} <= set(rows)
        for cell in rows.values():   # the summary is the mean of the per-seed numbers it ships
            per_seed = [s["cvar_0.1"] for s in cell["per_seed"]]
            assert cell["summary"]["cvar_0.1"]["mean"] == pytest.approx(np.mean(per_seed))
    assert "| O-RAAC_0.1 |" in table.markdown(cells)                           # printed beside the paper
    row, cfg, folder = table.make_jobs(["hopper-medium"], ["Behavior"], [0], tmp_path / "mine")[0]
    folder.mkdir(parents=True)
    metrics = {"cvar_0.1": 1.0, "mean": 2.0, "duration": 3.0}
    (folder / "results.json").write_text(json.dumps({"config": cfg.to_dict(), "selected": metrics,
                                                     "final": metrics}))
    cells, source = results.table1(["hopper-medium"], tmp_path / "mine")
    assert source == f"the runs finished in {results.shown(tmp_path / 'mine')}"   # relative to the working dir
    assert cells["hopper-medium"]["Behavior"]["summary"]["mean"]["mean"] == 2.0
    old = table.make_jobs(["hopper-medium"], ["Behavior"], [0], tmp_path / "old")[0][2]   # made with other settings
    old.mkdir(parents=True)
    (old / "results.json").write_text(json.dumps({"config": {**cfg.to_dict(), "steps": 7}, "selected": metrics,
                                                  "final": metrics}))
    assert "shipped summary" in results.table1(["hopper-medium"], tmp_path / "old")[1]   # not shown as today's


def test_a_report_of_another_selection_says_which_report_it_replaces(tmp_path, capsys, monkeypatch):
    from tinyoraac import table as table_cli
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "cache"))
    for _, cfg, folder in table.make_jobs(["hopper-medium"], ["Behavior"], [0, 1], tmp_path / "t"):
        folder.mkdir(parents=True)                                    # two finished runs (no agent: no checkpoint)
        metrics = {"cvar_0.1": 1.0, "mean": 2.0, "duration": 3.0}
        (folder / "results.json").write_text(json.dumps({"config": cfg.to_dict(), "selected": metrics,
                                                         "final": metrics}))
    base = ["--report-only", "--no-figures", "--datasets", "hopper-medium", "--rows", "Behavior",
            "--out", str(tmp_path / "t")]
    assert table_cli.main(base + ["--seeds", "0"]) == 0
    assert "note:" not in capsys.readouterr().out                     # nothing there before
    assert table_cli.main(base + ["--seeds", "0", "--workers", "1"]) == 0
    assert "note:" not in capsys.readouterr().out                     # the same runs, however run
    assert table_cli.main(base + ["--seeds", "0", "1"]) == 0
    out = capsys.readouterr().out
    assert "note: these replace the report of `python -m tinyoraac.table" in out and "--seeds 0 --workers 1" in out
    assert json.loads((tmp_path / "t" / "table.json").read_text())["config"]["seeds"] == [0, 1]
