"""The reliability catalogue, continued (its first part: ``test_bad_input_offline_table.py`` here,
``tests/components/test_bad_datasets.py``, ``tests/components/test_checkpoints_and_files.py`` and
``tests/end_to_end/test_interruptions.py``): the edges of the command line a newcomer meets in the first hour. A
reader that leaves a pipe early, a report of nothing, a report of runs made with other settings, a finished run and
``--out``, a batch larger than the dataset, ``python -m tinyoraac``, one style of help and ``behavior train``'s
default folder. Beside them: the car's ``render_mode`` and the Minari export's ``--force`` and loading hint in
``tests/components/test_interop.py``, a wrong formula graded in seconds in
``tests/end_to_end/test_coursework_wrong.py``.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tinyoraac import oraac
from tinyoraac.agent import AgentConfig, PerturbationConfig
from tinyoraac.experiments import offline, table
from tinyoraac.lib import cli

from conftest import sweep_of  # tests/conftest.py

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "TINYORAAC_QUIET": "1"}
METRICS = {"cvar_0.1": 1.0, "mean": 2.0, "duration": 3.0}


# ------------------------------------------------------------------------------------------ a reader that leaves
def test_a_closed_pipe_ends_the_output_not_the_work(capsys):
    """``... | head``: once the reader is gone, the rest of the output goes nowhere, the command's work goes on
    and its own exit status stands; no BrokenPipeError, not even at exit."""
    read, write = os.pipe()
    os.close(read)                                             # the reader has left before the first line
    done = []

    def body(argv):
        for i in range(3):
            print(f"line {i}")
        done.append("the work after the printing")
        return 0

    saved = sys.stdout
    sys.stdout = os.fdopen(write, "w")
    try:
        assert cli.command(body, prog="p") == 0
        sys.stdout.write("more\n")                                   # the descriptor now writes to the null device
        sys.stdout.flush()
    finally:
        sys.stdout.close()
        sys.stdout = saved
    assert done == ["the work after the printing"] and capsys.readouterr().err == ""


@pytest.mark.parametrize("module, argv", [("tinyoraac.data", ["list"]), ("tinyoraac.coursework", ["list"]),
                                          ("tinyoraac.table", ["--help"])])
def test_a_command_piped_into_head_ends_quietly(module, argv, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", module, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**ENV, "TINYORAAC_CACHE": str(tmp_path)}, cwd=tmp_path)
    proc.stdout.close()                                              # `| head -0`: the reader leaves at once
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0 and err == "", err


# ------------------------------------------------------------------------------------------ table --report-only
def _finished(out: Path, row="Behavior", seeds=(0,), **settings) -> list:
    """Finished runs of ``row`` in ``out`` as a sweep with ``settings`` would leave them (results.json only: an
    agent's run is taken as checkpointed by the tests that monkeypatch ``table.resumes_at``)."""
    jobs = table.make_jobs(["hopper-medium"], [row], list(seeds), out, **sweep_of(**settings))
    for _, cfg, folder in jobs:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "results.json").write_text(json.dumps({"config": cfg.to_dict(), "selected": METRICS,
                                                         "final": METRICS}))
    return jobs


def test_a_report_of_nothing_is_an_error_that_writes_nothing(tmp_path, capsys):
    from tinyoraac import table as table_cli
    empty = tmp_path / "empty"
    empty.mkdir()
    for out in (empty, tmp_path / "missing"):
        assert table_cli.main(["--report-only", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("python -m tinyoraac.table: error: --report-only: nothing "
                                                       f"to report in {out}: none of the 270 run(s)"), err
        assert "without --report-only to make them" in err
    assert list(empty.iterdir()) == [] and not (tmp_path / "missing").exists()


def test_runs_made_with_other_options_are_named_with_the_command_that_reports_them(tmp_path, capsys, monkeypatch):
    from tinyoraac import table as table_cli
    monkeypatch.setattr(table, "resumes_at", lambda folder, cfg: 0)       # the VAE runs' checkpoints: taken as there
    old = _finished(tmp_path, "VAE", seeds=(0, 1), steps=20, final_episodes=5)   # --steps 20 --final-episodes 5
    base = ["--report-only", "--no-figures", "--datasets", "hopper-medium", "--rows", "VAE", "--seeds", "0",
            "1", "--out", str(tmp_path)]
    assert table_cli.main(base) == 2                                 # none of today's: nothing is written
    err = capsys.readouterr().err
    command = (f"python -m tinyoraac.table --report-only --no-figures --datasets hopper-medium --rows VAE "
               f"--seeds 0 1 --final-episodes 5 --steps 20 --out {tmp_path}")
    assert "but 2 finished run(s) there were made otherwise: 2 were made with other options (--final-episodes 5 " \
           f"--steps 20): {old[0][2]}, {old[1][2]}; `{command}` reports them" in err, err
    assert "without --report-only" not in err and "make them again" not in err
    assert not (tmp_path / "table.md").exists()
    assert table_cli.main(command.split()[3:]) == 0                  # the suggested command reports them
    assert "| VAE | 2 |" in capsys.readouterr().out
    _finished(tmp_path, "VAE", seeds=(1,))                           # seed 1 made again with today's settings
    assert table_cli.main(base) == 0
    out = capsys.readouterr().out
    assert "| VAE | 1 |" in out and "note: 1 finished run(s) in" in out and "are not in this report: 1 was " \
        f"made with other options (--final-episodes 5 --steps 20): {old[0][2]};" in out
    assert "without --report-only" not in out


def test_runs_made_before_a_default_changed_are_named_with_what_reproduces_them(tmp_path, capsys, monkeypatch):
    """A changed default the options can undo (the budget's steps) gets the command with that option; one they
    cannot (the dataset redesigned) is named as such, and neither note suggests training them again."""
    import dataclasses
    from tinyoraac import table as table_cli
    from tinyoraac.envs import mujoco
    monkeypatch.setattr(table, "resumes_at", lambda folder, cfg: 0)       # the VAE runs' checkpoints: taken as there
    steps = oraac.Config.preset("cpu").steps
    old = _finished(tmp_path, "VAE", seeds=(0, 1, 2))
    cpu, phase = AgentConfig.PRESETS["cpu"], PerturbationConfig.PRESETS["cpu"]       # a new default: twice the recipe
    monkeypatch.setitem(AgentConfig.PRESETS, "cpu", {**cpu, "steps": 2 * steps, "eval_start": 2 * cpu["eval_start"]})
    monkeypatch.setitem(PerturbationConfig.PRESETS, "cpu", {**phase, "critic_first": 2 * phase["critic_first"]})
    _finished(tmp_path, "VAE", seeds=(0,))                           # seed 0 made again with today's
    base = ["--report-only", "--no-figures", "--datasets", "hopper-medium", "--rows", "VAE", "--seeds", "0",
            "1", "2", "--out", str(tmp_path)]
    assert table_cli.main(base) == 0
    out = capsys.readouterr().out
    assert "| VAE | 1 |" in out and f"2 were made with other options (--steps {steps}): {old[1][2]}, " \
        f"{old[2][2]}; `python -m tinyoraac.table --report-only --no-figures --datasets hopper-medium --rows " \
        f"VAE --seeds 0 1 2 --steps {steps} --out {tmp_path}` reports them" in out, out
    spec = mujoco.DATASETS["hopper-medium"]                          # redesigned: no option brings the old back
    monkeypatch.setitem(mujoco.DATASETS, "hopper-medium",
                        dataclasses.replace(spec, risk=dataclasses.replace(spec.risk, penalty=spec.risk.penalty + 1)))
    assert table_cli.main(base) == 2
    err = capsys.readouterr().err
    assert "but 3 finished run(s) there were made otherwise: 3 were made with other defaults (a default of the " \
        "recipe changed since, or the dataset was redesigned), which no option reproduces" in err, err
    assert "without --report-only" not in err and "`" not in err


def test_runs_made_at_a_preset_since_renamed_are_named_with_that_preset(tmp_path, capsys, monkeypatch):
    """Table 1's previous recipe was the cpu preset and is cpu-6k today: its runs say "preset": "cpu" and are
    reported with --preset cpu-6k."""
    from tinyoraac import table as table_cli
    monkeypatch.setattr(table, "resumes_at", lambda folder, cfg: 0)       # the runs' checkpoints: taken as there
    old = _finished(tmp_path, "O-D4PG", seeds=(0, 1), preset="cpu-6k")
    for _, _, folder in old:                                          # as written before the rename
        res = json.loads((folder / "results.json").read_text())
        (folder / "results.json").write_text(json.dumps({**res, "config": {**res["config"], "preset": "cpu"}}))
    assert table_cli.main(["--report-only", "--no-figures", "--datasets", "hopper-medium", "--rows", "O-D4PG",
                           "--seeds", "0", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "2 were made with other options (--preset cpu-6k)" in err and "--preset cpu-6k --out" in err, err
    assert table_cli.main(["--report-only", "--no-figures", "--datasets", "hopper-medium", "--rows", "O-D4PG",
                           "--seeds", "0", "1", "--preset", "cpu-6k", "--out", str(tmp_path)]) == 0
    assert "| O-D4PG | 2 |" in capsys.readouterr().out                # the very runs, by their values


# ------------------------------------------------------------------------------------------ offline: a finished run
@pytest.fixture
def offline_cli(monkeypatch, tmp_path):
    """``python -m tinyoraac.offline`` in-process, its ``run`` recording the calls and what it found in ``--out``."""
    import tinyoraac.offline as offline_cli
    calls = []

    def run(cfg, out, **kw):
        calls.append((sorted(p.name for p in Path(out).iterdir()), kw["resume"]))
        return {"selected": {**METRICS, "step": 5}, "final": METRICS, "runtime_s": 0.0}
    monkeypatch.setattr(offline_cli, "run", run)
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "cache"))
    offline_cli.calls = calls
    return offline_cli


def _finished_run(folder: Path) -> dict:
    """A finished run of the default settings in ``folder``: run.json, results.json, final.npz (its files)."""
    cfg = offline.OfflineConfig()
    folder.mkdir(parents=True)
    (folder / "run.json").write_text(json.dumps(cfg.to_dict()))
    (folder / "results.json").write_text(json.dumps({"config": cfg.to_dict(), "selected": {**METRICS, "step": 9},
                                                     "final": METRICS}))
    (folder / "final.npz").write_bytes(b"the parameters")
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_a_finished_run_is_not_replaced_without_force(offline_cli, tmp_path, capsys):
    before = _finished_run(tmp_path / "run")
    assert offline_cli.main(["--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err == (f"python -m tinyoraac.offline: error: --out {tmp_path}/run holds a finished run "
                   f"({tmp_path}/run/results.json); add --force to replace it, or give another --out\n")
    assert offline_cli.main(["--out", str(tmp_path / "run"), "--resume", "--force"]) == 2
    assert "give one of them" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir()} == before and offline_cli.calls == []
    assert offline_cli.main(["--out", str(tmp_path / "run"), "--force"]) == 0     # replaced: the old results go first
    assert offline_cli.calls == [(["run.json"], False)]


def test_resume_on_a_finished_run_says_so_and_writes_nothing(offline_cli, tmp_path, capsys):
    before = _finished_run(tmp_path / "run")
    assert offline_cli.main(["--out", str(tmp_path / "run"), "--resume"]) == 0
    out, err = capsys.readouterr()
    assert "selected: CVaR_0.1      1.0" in out and "(step 9)" in out                 # its results, as it ended
    assert err.strip() == (f"python -m tinyoraac.offline: the run in {tmp_path}/run is finished ({tmp_path}/run/"
                           "results.json): nothing to resume, nothing was written (to run it again, use --force "
                           "instead of --resume)")
    assert {p.name: p.read_bytes() for p in (tmp_path / "run").iterdir()} == before and offline_cli.calls == []
    assert offline_cli.main(["--out", str(tmp_path / "run"), "--resume", "--seed", "3"]) == 2   # other settings
    assert "the saved run has other settings (seed 0, not 3)" in capsys.readouterr().err


def test_an_unfinished_run_folder_keeps_its_behaviour(offline_cli, tmp_path, capsys):
    from tinyoraac.training import checkpoint
    folder = tmp_path / "run"
    _finished_run(folder)
    (folder / "results.json").unlink()
    (folder / checkpoint.FILE).write_bytes(b"")                        # an interrupted run
    assert offline_cli.main(["--out", str(folder)]) == 0                # started afresh, saying so
    assert "holds a checkpoint of an earlier run; starting afresh" in capsys.readouterr().err
    assert offline_cli.main(["--out", str(folder), "--resume"]) == 0    # or continued
    assert [resume for _, resume in offline_cli.calls] == [False, True]


# ------------------------------------------------------------------------------------------ a batch the data cannot give
@pytest.mark.parametrize("module, argv", [
    ("offline", ["--data-size", "500", "--set", "batch_size=100000"]),
    ("table", ["--rows", "O-D4PG", "--data-size", "500", "--set", "batch_size=100000"]),
])
def test_a_batch_larger_than_the_dataset_is_a_usage_error_before_any_work(module, argv, tmp_path, monkeypatch,
                                                                          capsys):
    import importlib
    main = importlib.import_module(f"tinyoraac.{module}")
    monkeypatch.setattr(main, "run", lambda *a, **k: pytest.fail("the work started"))
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "cache"))
    assert main.main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "batch_size 100000 is larger than the dataset (500 transitions); lower " \
        "batch_size to at most 500 or raise data_size" in err, err
    assert not (tmp_path / "cache").exists() and not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------ python -m tinyoraac
def test_python_m_tinyoraac_lists_the_commands_and_each_one_runs(tmp_path):
    import importlib.util
    from tinyoraac import __main__ as top
    out = subprocess.run([sys.executable, "-m", "tinyoraac"], capture_output=True, text=True, env=ENV, cwd=tmp_path,
                         timeout=60)
    assert out.returncode == 0 and out.stderr == "", out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("usage: python -m tinyoraac.COMMAND")
    listed = [line.split()[0] for line in lines[lines.index("commands:") + 1:]]
    assert listed == ["car", "car_exact", "offline", "table", "budget", "owcpg", "fidelity", "goals", "data",
                      "behavior", "coursework"]
    for name in listed:                                  # a module python -m runs: a file, or a package's __main__
        spec = importlib.util.find_spec(f"tinyoraac.{name}")
        assert spec is not None and (spec.submodule_search_locations is None
                                     or importlib.util.find_spec(f"tinyoraac.{name}.__main__")), name
    assert top.main(["car", "--quick"]) == 2 and top.main(["--help"]) == 0


@pytest.mark.parametrize("argv, line", [
    (["car", "--quick"], "python -m tinyoraac: error: car is a module of its own: run python -m tinyoraac.car --quick"),
    (["cars"], "python -m tinyoraac: error: unknown command 'cars'; the commands are modules, python -m "
               "tinyoraac.COMMAND with COMMAND one of car, car_exact, offline"),
])
def test_python_m_tinyoraac_with_a_command_says_which_module_to_run(argv, line, capsys):
    from tinyoraac import __main__ as top
    assert top.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(line) and err.count("\n") == 1


# ------------------------------------------------------------------------------------------ one style of help
def _all_parsers():
    """Every command's parser and its subcommands' parsers."""
    import argparse
    import importlib

    def walk(p):
        yield p
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from walk(sub)
    for name in ("car", "car_exact", "offline", "table", "budget", "owcpg", "fidelity", "goals", "data.cli",
                 "data.ship", "coursework.__main__"):
        yield from walk(importlib.import_module(f"tinyoraac.{name}").parser())


def test_every_help_says_default_one_way_and_shows_no_double_backticks(monkeypatch):
    import re
    monkeypatch.setenv("COLUMNS", "10000")
    progs = []
    for p in _all_parsers():
        text = p.format_help()
        progs.append(p.prog)
        assert "``" not in text, (p.prog, [line for line in text.splitlines() if "``" in line])
        odd = re.findall(r".{0,30}(?:\(default(?!: )|[;,(]\s*default\s).{0,20}", text)
        assert not odd, (p.prog, odd)                        # "(default: X)", never "(default X)" or "; default X"
    assert len(progs) == 16 and "python -m tinyoraac.behavior train" in progs


def test_behavior_train_writes_to_a_folder_of_the_users_by_default(monkeypatch):
    import tinyoraac
    from tinyoraac.data import ship
    monkeypatch.setenv("COLUMNS", "10000")
    assert ship.parser().parse_args(["train", "hopper"]).out == "runs/behavior"
    train = next(p for p in _all_parsers() if p.prog == "python -m tinyoraac.behavior train")
    assert "(default: runs/behavior, in the working folder;" in " ".join(train.format_help().split())
    assert Path(tinyoraac.__file__).parent.resolve() not in Path("runs/behavior").resolve().parents
