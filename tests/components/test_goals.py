"""The three goals read from a sweep (experiments/goals.py, python -m tinyoraac.goals), on hand-worked cells."""
import json

import numpy as np
import pytest

from tinyoraac import goals as goals_cli
from tinyoraac.experiments import goals
from tinyoraac.experiments.fidelity import TAU, group_summary


def cell(cvar, cvar_std, mean, risky):
    """A table.collect cell: the summary over seeds and per-seed risky shares."""
    return {"summary": {"cvar_0.1": {"mean": cvar, "std": cvar_std}, "mean": {"mean": mean, "std": 1.0}},
            "per_seed": [{"seed": i, "risky_fraction": r} for i, r in enumerate(risky)]}


def test_choice_goal_needs_a_margin_above_the_larger_std_a_mean_not_above_and_fewer_risky_steps():
    cells = {"O-RAAC_0.1": cell(300.0, 40.0, 350.0, [0.1, 0.3]), "O-D4PG": cell(250.0, 50.0, 400.0, [0.5, 0.5])}
    c = goals.choice_goal(cells)
    assert c["cvar_margin"] == 50.0 and c["larger_std"] == 50.0
    assert not c["cvar_above"] and not c["met"]                  # a margin equal to the larger std is not enough
    cells["O-RAAC_0.1"] = cell(300.5, 40.0, 400.0, [0.1, 0.3])     # the same mean as O-D4PG's still counts
    c = goals.choice_goal(cells)
    assert c["cvar_above"] and c["mean_not_above"] and c["risky_share"]["O-RAAC_0.1"] == pytest.approx(0.2)
    assert c["fewer_risky"] and c["met"]
    cells["O-RAAC_0.1"] = cell(300.5, 40.0, 400.5, [0.1, 0.3])     # a higher mean than the neutral agent's fails
    assert not goals.choice_goal(cells)["met"]
    cells["O-RAAC_0.1"] = cell(300.5, 40.0, 350.0, [0.5, 0.5])     # as many risky steps fails
    assert not goals.choice_goal(cells)["met"]


def test_critic_goal_averages_the_seeds_and_leaves_out_a_seed_without_a_gap():
    rows = [{"captured": 0.7, "cvar_error_share": 0.2}, {"captured": 0.5, "cvar_error_share": 0.4},
            {"captured": None, "cvar_error_share": None}]
    c = goals.critic_goal(rows)
    assert c["seeds"] == 2 and c["captured"] == pytest.approx(0.6) and c["captured_worst"] == 0.5
    assert c["cvar_error_share"] == pytest.approx(0.3) and c["cvar_error_worst"] == 0.4 and c["met"]
    assert not goals.critic_goal([{"captured": 0.9, "cvar_error_share": 0.34}])["met"]
    assert not goals.critic_goal([{"captured": 0.59, "cvar_error_share": 0.0}])["met"]
    none = goals.critic_goal(rows[2:])
    assert none["seeds"] == 0 and not none["met"]


def test_peer_goal_is_met_at_equality():
    cells = {"O-RAAC_0.1": cell(300.0, 1.0, 1.0, [0.0])}
    assert goals.peer_goal(cells, {"algo": "iql", "cvar_0.1": 300.0, "mean": 1.0})["met"]
    q = goals.peer_goal(cells, {"algo": "iql", "cvar_0.1": 301.0, "mean": 1.0})
    assert not q["met"] and q["margin"] == -1.0


def fidelity_file(folder, seed, shift):
    """A fidelity_selected.json as the fidelity check writes it: learned quantiles a constant `shift` off the truth."""
    rng = np.random.default_rng(seed)
    G = np.where(rng.random((3, 400)) < 0.2, -40.0, 40.0) + rng.normal(0, 1, (3, 400))   # (states, episodes)
    z = np.quantile(G, TAU, axis=1, method="inverted_cdf").T + shift                       # (states, 200)
    risky = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in group_summary(z, G).items()}
    folder.mkdir(parents=True)
    (folder / "fidelity_selected.json").write_text(json.dumps({"seed": seed, "step": 600, "risky": risky}))


def test_the_critic_goal_reads_what_the_fidelity_check_writes(tmp_path):
    for seed in (0, 1):
        fidelity_file(tmp_path / "hopper-medium" / "O-RAAC_0.1" / f"seed{seed}", seed, shift=2.0)
    found = goals.critics(tmp_path, ["hopper-medium", "walker2d-medium"])
    assert list(found) == ["hopper-medium"] and [r["seed"] for r in found["hopper-medium"]] == [0, 1]
    c = goals.critic_goal(found["hopper-medium"])
    # a constant shift moves mean and CVaR alike: the gap is learned whole, the CVaR error is the shift
    assert c["captured"] == pytest.approx(1.0, abs=0.02) and c["met"]
    gap = found["hopper-medium"][0]["true_gap"]
    assert found["hopper-medium"][0]["cvar_error_share"] == pytest.approx(2.0 / gap, rel=0.05)


def sweep(tmp_path):
    table = {"datasets": {
        "hopper-medium": {"algorithms": {"O-RAAC_0.1": cell(900.0, 30.0, 1000.0, [0.1]),
                                          "O-D4PG": cell(800.0, 40.0, 1100.0, [0.4])}},
        "walker2d-medium": {"algorithms": {"O-RAAC_0.1": cell(700.0, 30.0, 1000.0, [0.3]),
                                            "O-D4PG": cell(690.0, 40.0, 1000.0, [0.3])}}}}
    (tmp_path / "table.json").write_text(json.dumps(table))
    fidelity_file(tmp_path / "hopper-medium" / "O-RAAC_0.1" / "seed0", 0, shift=0.0)
    peer = tmp_path / "iql_hopper-medium.json"
    peer.write_text(json.dumps({"dataset": "hopper-medium", "algo": "iql", "steps": 12000, "cvar_0.1": 950.0,
                                "mean": 1050.0}) + "\n")
    return peer


def test_goals_command_writes_the_three_goals_with_their_counts(tmp_path, capsys):
    peer = sweep(tmp_path)
    assert goals_cli.main(["--sweep", str(tmp_path), "--peers", str(peer)]) == 0
    result = json.loads((tmp_path / "goals.json").read_text())
    assert result["met"] == {"critic": 1, "choice": 1, "peer": 0}
    assert result["checked"] == {"critic": 1, "choice": 2, "peer": 1}
    text = (tmp_path / "goals.md").read_text()
    assert "| walker2d-medium | – | not checked |" in text and "| walker2d-medium | no peer run |" in text
    assert "choice on 1 of 2 (goal: 4 of 6)" in text and text in capsys.readouterr().out


@pytest.mark.parametrize("problem, message", [
    ("no table", "python -m tinyoraac.table --report-only --out"),
    ("bad peer", "is not peer_d3rlpy.py's JSON line"),
    ("missing peer", "no such file"),
    ("bad table", "cannot be read as a sweep's table"),
    ("bad fidelity", "python -m tinyoraac.fidelity"),
])
def test_goals_command_refuses_bad_input_before_writing(tmp_path, capsys, problem, message):
    peer = sweep(tmp_path)
    if problem == "no table":
        (tmp_path / "table.json").unlink()
    elif problem == "bad table":
        (tmp_path / "table.json").write_text('{"datasets": {"hopper-medium": {"rows": []}}}')
    elif problem == "bad fidelity":   # a check stopped while writing, or a file of something else
        (tmp_path / "hopper-medium" / "O-RAAC_0.1" / "seed0" / "fidelity_selected.json").write_text('{"seed": 0')
    elif problem == "bad peer":
        peer.write_text('{"algo": "iql"}\n')
    else:
        peer = tmp_path / "nowhere.json"
    assert goals_cli.main(["--sweep", str(tmp_path), "--peers", str(peer)]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "goals.md").exists() and not (tmp_path / "goals.json").exists()
