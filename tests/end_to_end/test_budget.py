"""The budget study replays the best-by-CVaR selection on a run's evaluations up to a budget."""
import json

import pytest

from tinyoraac import budget as budget_cli
from tinyoraac.experiments import budget
from tinyoraac.utils import TinyOraacError


def evals(*cvars):
    return [{"step": 100 * (i + 1), "cvar_0.1": c, "mean": c + 10} for i, c in enumerate(cvars)]


def test_replay_selects_the_best_up_to_the_budget_and_the_earliest_of_ties():
    ev = evals(1.0, 5.0, 5.0, 2.0, 9.0)
    assert budget.replay(ev, 300)["selected"]["step"] == 200      # 5.0 first seen at step 200
    assert budget.replay(ev, 399)["last"]["step"] == 300          # the last evaluation at step ≤ B
    assert budget.replay(ev, 500)["selected"]["cvar_0.1"] == 9.0
    assert budget.replay(ev, 100)["selected"]["step"] == 100


def test_replay_before_the_first_evaluation_names_the_fix():
    with pytest.raises(TinyOraacError, match="first is at step 100"):
        budget.replay(evals(1.0), 50)


def fake_run(folder, seed, cvars, selected_cvar, runtime=60.0):
    folder.mkdir(parents=True)
    res = {"config": {"steps": 100 * len(cvars), "seed": seed}, "evals": evals(*cvars),
           "selected": {"cvar_0.1": selected_cvar}, "runtime_s": runtime}
    (folder / "results.json").write_text(json.dumps(res))


def test_study_summarises_seeds_by_hand(tmp_path):
    fake_run(tmp_path / "hopper-medium" / "O-D4PG" / "seed0", 0, [1.0, 3.0, 2.0, 0.0], selected_cvar=2.0)
    fake_run(tmp_path / "hopper-medium" / "O-D4PG" / "seed1", 1, [5.0, 1.0, 1.0, 7.0], selected_cvar=6.0)
    res = budget.study(budget.load(tmp_path, rows=["O-D4PG"]), [200, 400, 800])
    cell = res["hopper-medium"]["O-D4PG"]
    assert cell["n"] == 2 and 800 not in cell["budgets"]          # beyond the runs' 400 steps: not reported
    b200 = cell["budgets"][200]
    assert b200["selected"]["cvar_0.1"] == {"mean": 4.0, "std": 1.0}     # seeds pick 3.0 and 5.0
    assert b200["last"]["cvar_0.1"] == {"mean": 2.0, "std": 1.0}         # 3.0 and 1.0 at step 200
    assert b200["minutes"] == pytest.approx(0.5)                          # 60 s · 200 / 400
    assert cell["budgets"][400]["selected"]["cvar_0.1"]["mean"] == 5.0   # 3.0 and 7.0
    assert cell["bias"]["mean"] == pytest.approx(1.0)                    # (3−2 + 7−6) / 2
    assert "| 200 | 0.5 | 4 (1) / 14 (1) |" in budget.markdown(res)


def test_cli_writes_the_table_and_a_missing_folder_is_a_clear_error(tmp_path, capsys):
    fake_run(tmp_path / "walker2d-medium" / "O-RAAC_0.1" / "seed0", 0, [1.0, 2.0], selected_cvar=2.0)
    assert budget_cli.main(["--sweep", str(tmp_path), "--budgets", "100", "200"]) == 0
    assert "walker2d-medium" in (tmp_path / "budget.md").read_text()
    assert json.loads((tmp_path / "budget.json").read_text())["budgets"] == [100, 200]
    assert budget_cli.main(["--sweep", str(tmp_path / "nothing")]) == 2
    assert "run `python -m tinyoraac.table" in capsys.readouterr().err


def test_cli_reads_the_sweep_and_writes_into_out_for_the_seeds_given(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    for seed, cvars in ((0, [1.0, 2.0]), (3, [5.0, 4.0])):
        fake_run(sweep / "walker2d-medium" / "O-RAAC_0.1" / f"seed{seed}", seed, cvars, selected_cvar=cvars[1])
    out = tmp_path / "study"
    assert budget_cli.main(["--sweep", str(sweep), "--out", str(out), "--seeds", "3", "--budgets", "100"]) == 0
    assert not (sweep / "budget.md").exists() and (out / "budget.md").exists()
    cell = json.loads((out / "budget.json").read_text())["datasets"]["walker2d-medium"]["O-RAAC_0.1"]
    assert cell["n"] == 1 and cell["budgets"]["100"]["selected"]["cvar_0.1"]["mean"] == 5.0   # seed 3 only


def test_the_premise_a_runs_first_steps_do_not_depend_on_its_budget(tmp_path):
    """The study replays a long run's evaluations as those of a shorter one; here the two are compared, with the
    critic-first phase given (at the preset it is a share of the steps, and the replay does not apply)."""
    from tinyoraac import data
    from tinyoraac.experiments import offline
    ds = data.make("hopper-medium", size=3_000, seed=0, verbose=False)
    kw = dict(dataset="hopper-medium", eval_episodes=2, final_episodes=2)
    agent = dict(eval_every=20, critic_first=10, eval_start=0, batch_size=32, vae_hidden=(16, 16), critic_width=16, actor_hidden=(16, 16))
    short = offline.run(offline.OfflineConfig(**kw, settings={**agent, "steps": 40}), tmp_path / "short", dataset=ds)
    long = offline.run(offline.OfflineConfig(**kw, settings={**agent, "steps": 80}), tmp_path / "long", dataset=ds)
    assert [e["step"] for e in long["evals"]] == [20, 40, 60, 80]
    assert long["evals"][:2] == short["evals"]                      # the same numbers, bit for bit
    assert budget.replay(long["evals"], 40)["selected"] == max(short["evals"], key=lambda e: e["cvar_0.1"])
