"""The bad-input catalogue of car, car_exact, owcpg and budget: every wrong invocation is refused before any work,
with exit status 2 (usage) or 1 (runtime), a short message naming the value, and no traceback.

Each command runs in-process with its work replaced by a function that fails the test if reached, so a passing
case proves that nothing ran; one subprocess case per command checks the real entry point.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tinyoraac import budget as budget_cli
from tinyoraac import car as car_cli
from tinyoraac import car_exact as car_exact_cli
from tinyoraac import owcpg as owcpg_cli
from tinyoraac.experiments import budget as budget_exp
from tinyoraac.experiments import car as car_exp

ROOT = Path(__file__).parents[2]
COMMANDS = {"car": car_cli, "car_exact": car_exact_cli, "owcpg": owcpg_cli, "budget": budget_cli}


class Reached(Exception):
    """Raised by the stand-ins of the commands' work: the command got past its checks."""


def reached(*args, **kwargs):
    raise Reached(args)


@pytest.fixture
def no_work(monkeypatch):
    """Every command's work replaced by ``reached``: a case that gets past the checks fails loudly."""
    for module, names in ((car_cli, ["run"]), (car_exp, ["run", "run_group"]),
                          (car_exact_cli, ["stats", "improvement", "families", "action_profile"]),
                          (owcpg_cli, ["load_run", "return_distribution"]),
                          (budget_cli, ["load", "study"]), (budget_exp, ["load", "study"])):
        for name in names:
            monkeypatch.setattr(module, name, reached)


@pytest.fixture
def paths(tmp_path):
    """Placeholders of the catalogue: a file, an empty folder, a read-only folder, an O-WCPG run, a sweep."""
    (tmp_path / "file").write_text("not a folder")
    (tmp_path / "empty").mkdir()
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro").chmod(0o500)
    ro = "/proc" if os.geteuid() == 0 else str(tmp_path / "ro")   # root writes anywhere but /proc
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"algo": "o-wcpg", "dataset": "hopper-medium", "seed": 0}))
    (run / "selected.npz").write_bytes(b"")
    (tmp_path / "unfinished").mkdir()
    (tmp_path / "unfinished" / "run.json").write_text(json.dumps({"algo": "o-wcpg", "dataset": "hopper-medium"}))
    (tmp_path / "garbled").mkdir()
    (tmp_path / "garbled" / "run.json").write_text("{not json")
    yield {**{name: str(tmp_path / name) for name in ("file", "empty", "run", "unfinished", "garbled")}, "ro": ro}
    (tmp_path / "ro").chmod(0o700)


# (argv, exit status, a fragment of the message); {file}, {empty}, {ro}, {run}... are the ``paths`` above
CASES = {
    "car": [
        (["--algos", "ddpg"], 2, "ddpg"),
        (["--algos", "raac", "D4PG", "sac"], 2, "sac"),
        (["--distortion", "bogus"], 2, "bogus"),
        (["--distortion", "cvar:0"], 2, "alpha"),
        (["--steps", "0"], 2, "--steps: 0"),
        (["--steps", "-5"], 2, "--steps: -5"),
        (["--steps", "abc"], 2, "abc"),
        (["--episodes", "0"], 2, "--episodes: 0"),
        (["--workers", "0"], 2, "--workers: 0"),
        (["--warmup", "-1"], 2, "--warmup: -1"),
        (["--warmup", "500", "--steps", "400"], 2, "warmup=500"),
        (["--population", "-1"], 2, "--population: -1"),
        (["--trace-every", "-1"], 2, "--trace-every: -1"),
        (["--seeds", "-1"], 2, "--seeds: -1"),
        (["--seeds", "1", "1"], 2, "seeds are numbers ≥ 0, each once"),
        (["--seeds", "x"], 2, "'x'"),
        (["--bogus"], 2, "--bogus"),
        (["--set", "batch_size=abc"], 2, "batch_size=abc"),
        (["--set", "batch_size=64.5"], 2, "batch_size=64.5"),
        (["--set", "batch_size=0"], 2, "batch_size"),
        (["--set", "gamma=2"], 2, "gamma"),
        (["--set", "lr_actor=-1"], 2, "lr_actor"),
        (["--set", "bogus=1"], 2, "valid keys"),
        (["--set", "seed=1"], 2, "valid keys"),
        (["--set", "mu"], 2, "KEY=VALUE"),
        (["--set", "noise=nan"], 2, "finite"),
        (["--quick", "--steps", "50"], 2, "batch"),
        (["--quick", "--out", "{file}"], 2, "{file}: that is a file"),
        (["--quick", "--out", "{file}/sub"], 2, "cannot write there"),
        (["--quick", "--out", "{ro}"], 2, "cannot write there"),
        (["--quick", "--resume", "--out", "{empty}"], 2, "nothing to resume"),
        (["--quick", "--resume", "--out", "{empty}/new"], 2, "nothing to resume"),
    ],
    "car_exact": [
        (["--alpha", "0"], 2, "--alpha 0"),
        (["--alpha", "1.5"], 2, "--alpha 1.5"),
        (["--alpha", "-0.1"], 2, "--alpha -0.1"),
        (["--alpha", "nan"], 2, "--alpha nan"),
        (["--gamma", "0"], 2, "--gamma 0"),
        (["--gamma", "1.01"], 2, "--gamma 1.01"),
        (["--gamma", "fast"], 2, "fast"),
        (["--beta", "1"], 2, "--beta"),
    ],
    "owcpg": [
        (["{run}", "--episodes", "0"], 2, "--episodes 0"),
        (["{run}", "--episodes", "-3"], 2, "--episodes -3"),
        (["{run}", "--episodes", "many"], 2, "many"),
        (["{run}", "--which", "best"], 2, "best"),
        (["{empty}"], 2, "not a finished O-WCPG run"),
        (["{empty}/nothing"], 2, "not a finished O-WCPG run"),
        (["{unfinished}"], 2, "selected.npz is missing"),
        (["{garbled}"], 2, "run.json cannot be read"),
        (["{run}", "{empty}"], 2, "{empty} is not"),                 # the second run is checked before the first runs
        (["{run}", "--out", "{file}"], 2, "that is a file"),
        (["{run}", "--out", "{ro}"], 2, "cannot write there"),
        (["{run}", "--out", "{file}/sub"], 2, "cannot write there"),
        ([], 2, "RUN_DIR"),
    ],
    "budget": [
        (["--sweep", "{empty}/nothing"], 2, "no sweep folder"),
        (["--sweep", "{file}"], 2, "no sweep folder"),
        (["--sweep", "{empty}", "--rows", "O-SAC"], 2, "O-SAC"),
        (["--sweep", "{empty}", "--datasets", "hoper-medium"], 2, "hoper-medium"),
        (["--sweep", "{empty}", "--seeds", "-1"], 2, "--seeds -1"),
        (["--sweep", "{empty}", "--seeds", "2", "2"], 2, "each once"),
        (["--sweep", "{empty}", "--seeds", "five"], 2, "five"),
        (["--sweep", "{empty}", "--budgets", "0", "600"], 2, "--budgets 0 600"),
        (["--sweep", "{empty}", "--budgets", "-600"], 2, "--budgets -600"),
        (["--sweep", "{empty}", "--out", "{file}"], 2, "that is a file"),
        (["--sweep", "{empty}", "--out", "{ro}"], 2, "cannot write there"),
        (["--sweep", "{ro}"], 2, "cannot write there"),              # default --out: the sweep folder
    ],
}


@pytest.mark.parametrize("command, argv, status, fragment",
                         [(c, argv, s, f) for c, cases in CASES.items() for argv, s, f in cases],
                         ids=[f"{c}:{' '.join(argv)}" for c, cases in CASES.items() for argv, _, _ in cases])
def test_a_wrong_invocation_is_a_short_error_before_any_work(command, argv, status, fragment, no_work, paths,
                                                             capsys):
    argv = [a.format(**paths) for a in argv]
    code = COMMANDS[command].main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == status, err
    assert 1 <= len(lines) <= 2 and lines[0].startswith(f"python -m tinyoraac.{command}: error: "), err
    assert fragment.format(**paths) in err and "Traceback" not in err, err


@pytest.mark.parametrize("command, argv, fragment", [
    ("car", ["--algos", "ddpg", "--quick"], "ddpg"),
    ("car_exact", ["--alpha", "0"], "--alpha 0"),
    ("owcpg", ["{empty}"], "not a finished O-WCPG run"),
    ("budget", ["--sweep", "{empty}/nothing"], "no sweep folder"),
])
def test_the_real_entry_point_gives_one_line_and_no_traceback(command, argv, fragment, paths):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    argv = [a.format(**paths) for a in argv]
    res = subprocess.run([sys.executable, "-m", f"tinyoraac.{command}", *argv], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().count("\n") == 0 and "Traceback" not in res.stderr, res.stderr
    assert f"python -m tinyoraac.{command}: error:" in res.stderr and fragment.format(**paths) in res.stderr


# ------------------------------------------------------------------------------------------ what car runs
def config_of(argv, monkeypatch) -> car_exp.CarConfig:
    """The CarConfig ``python -m tinyoraac.car ARGV`` would train (run replaced: nothing trains)."""
    seen = []
    monkeypatch.setattr(car_cli, "run", lambda cfg, *a, **k: seen.append(cfg) or reached())
    with pytest.raises(Reached):
        car_cli.main(argv)
    return seen[0]


def test_explicit_options_win_over_quick(monkeypatch, tmp_path):
    quick = car_exp.CarConfig.QUICK
    cfg = config_of(["--quick", "--out", str(tmp_path)], monkeypatch)
    assert (cfg.env_steps, cfg.seeds, cfg.eval_episodes) == (quick["env_steps"], quick["seeds"], quick["eval_episodes"])
    assert cfg.warmup == car_exp.scaled_warmup(cfg.env_steps)
    cfg = config_of(["--quick", "--steps", "3200", "--out", str(tmp_path)], monkeypatch)
    assert (cfg.env_steps, cfg.warmup, cfg.seeds, cfg.eval_episodes) == (3200, 200, (0,), 20)  # warm-up: 1/16
    cfg = config_of(["--quick", "--steps", "50", "--set", "batch_size=16", "--out", str(tmp_path)], monkeypatch)
    assert (cfg.env_steps, cfg.warmup, cfg.online) == (50, 16, {"batch_size": 16})          # at least one batch
    cfg = config_of(["--quick", "--seeds", "4", "5", "--episodes", "7", "--warmup", "100", "--out", str(tmp_path)],
                    monkeypatch)
    assert (cfg.env_steps, cfg.warmup, cfg.seeds, cfg.eval_episodes) == (quick["env_steps"], 100, (4, 5), 7)
    cfg = config_of(["--out", str(tmp_path)], monkeypatch)                                 # no --quick: defaults
    assert (cfg.env_steps, cfg.warmup, cfg.seeds) == (16000, 1000, (0, 1, 2))


def test_the_schedule_scales_with_the_budget():
    """The warm-up (--quick) is the default recipe's share of the budget, 1,000 of 16,000 steps; the actor waits
    the recipe's 6,000 updates in every run that has more (so that every documented run keeps its schedule), a
    fifth of its updates in a shorter one (--quick: the actor trains); a delay given with --set wins."""
    assert car_exp.scaled_warmup(16000) == 1000 and car_exp.scaled_warmup(3200) == 200
    assert car_exp.scaled_warmup(700) == 64 and car_exp.scaled_warmup(50) == 25   # one batch; at most half
    assert car_exp.CarConfig().run_config("wcpg", 0).actor_delay == 6000           # the recipe's, unchanged
    for steps, warmup, ups, delay in ((700, 64, 2, 254), (3000, 1000, 1, 400), (8000, 1000, 2, 6000),
                                      (8000, 1000, 1, 6000), (12000, 1000, 1, 6000), (20000, 500, 2, 6000)):
        cfg = car_exp.CarConfig(env_steps=steps, warmup=warmup, online={"updates_per_step": ups})
        assert cfg.run_config("raac", 0).actor_delay == delay, (steps, warmup, ups)
    cfg = car_exp.CarConfig(env_steps=4000, online={"learning_starts": 3000})        # 2,000 updates from step 3,000
    assert cfg.run_config("raac", 0).actor_delay == 400
    assert car_exp.CarConfig(env_steps=700, warmup=64, online={"actor_delay": 0}).run_config("d4pg", 1).actor_delay == 0


def test_set_converts_by_the_field_type_and_resume_continues_a_saved_run(monkeypatch, tmp_path):
    cfg = config_of(["--quick", "--set", "actor_hidden=[16, 16]", "--set", "learning_starts=none",
                     "--set", "actor_zero_init=false", "--out", str(tmp_path)], monkeypatch)
    assert cfg.online == {"actor_hidden": (16, 16), "learning_starts": None, "actor_zero_init": False}
    (tmp_path / "checkpoints" / "raac-seed0").mkdir(parents=True)
    (tmp_path / "checkpoints" / "raac-seed0" / "checkpoint.npz").write_bytes(b"")
    cfg = config_of(["--quick", "--algos", "raac", "--resume", "--out", str(tmp_path)], monkeypatch)
    assert cfg.resume and cfg.algos == ("raac",)


# ------------------------------------------------------------------------------------------ --help
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_option_has_a_help_line(command, capsys):
    assert COMMANDS[command].main(["--help"]) == 0
    text = capsys.readouterr().out
    for action in COMMANDS[command].parser()._actions:
        assert action.help and action.help.strip(), action.option_strings or action.dest
        for flag in action.option_strings:
            assert flag in text
