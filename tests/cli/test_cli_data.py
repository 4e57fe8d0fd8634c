"""The bad-input catalogue of ``python -m tinyoraac.data``, ``tinyoraac.behavior`` and ``tinyoraac.coursework``:
every wrong invocation exits 2 with one line naming the value (argparse's own: its usage line and one error line),
no traceback, and before any work starts (the work functions are replaced by ones that fail the test).

Also: ``--cache DIR`` means what ``TINYORAAC_CACHE=DIR`` means, and every option of every ``--help`` has a help line.
"""
import argparse
import os
import subprocess
import sys
import types

import pytest

import tinyoraac.coursework as coursework
import tinyoraac.coursework.__main__ as coursework_cli
from tinyoraac.coursework import grader
from tinyoraac.data import cli as data_cli, generate, ship

MAINS = {"data": data_cli.main, "behavior": ship.main, "coursework": coursework_cli.main}
ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _work_started(*args, **kwargs):
    raise AssertionError(f"the work started: {args} {kwargs}")


@pytest.fixture
def nothing_runs(monkeypatch, tmp_path):
    """Every work function fails the test; the cache is a temp folder; usage lines are not wrapped."""
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "cache"))   # use_cache's change is undone after
    monkeypatch.setenv("COLUMNS", "10000")
    for module, name in ((data_cli, "load"), (generate, "make"), (ship, "train_and_ship"), (ship, "train"),
                         (grader, "grade")):
        monkeypatch.setattr(module, name, _work_started)
    monkeypatch.setattr(coursework, "shutil", types.SimpleNamespace(copyfile=_work_started))


@pytest.fixture
def paths(tmp_path):
    """``{tmp}`` a folder, ``{file}`` a file, ``{ro}`` a read-only folder, ``{hw}`` a started assignment."""
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "hw").mkdir()
    (tmp_path / "hw" / "cvar.py").write_text("# the student's work\n")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    unwritable = "/proc/tinyoraac-ro" if ROOT else str(ro)       # root writes anywhere but /proc
    yield {"tmp": str(tmp_path), "file": str(tmp_path / "a_file"), "ro": unwritable, "hw": str(tmp_path / "hw")}
    ro.chmod(0o700)


BAD = [
    # data: unknown names
    ("data", ["make", "hoper-medium"], "unknown dataset 'hoper-medium'; choose one of halfcheetah-expert"),
    ("data", ["table", "walker"], "unknown dataset 'walker'"),
    ("data", ["export", "all"], "unknown dataset 'all'"),
    ("data", ["frobnicate"], "invalid choice: 'frobnicate'"),
    ("data", ["make"], "make needs a dataset name"),
    ("data", ["list", "hopper-medium"], "list takes no dataset name (got 'hopper-medium')"),
    ("data", ["export", "hopper-medium", "--format", "csv"], "invalid choice: 'csv'"),
    # data: counts, seeds, types
    ("data", ["make", "hopper-medium", "--data-size", "0"], "--data-size: 0 is not allowed"),
    ("data", ["make", "hopper-medium", "--data-size", "-5"], "--data-size: -5 is not allowed"),
    ("data", ["make", "hopper-medium", "--data-size", "1e3"], "'1e3' is not a whole number"),
    ("data", ["make", "all", "--workers", "0"], "--workers: 0 is not allowed"),
    ("data", ["table", "--episodes", "0"], "--episodes: 0 is not allowed"),
    ("data", ["make", "hopper-medium", "--data-seed", "-1"], "--data-seed: -1 is not allowed"),
    ("data", ["make", "hopper-medium", "--size", "1000"], "unrecognized arguments: --size"),
    # data: outputs and the cache
    ("data", ["make", "hopper-medium", "--out", "{tmp}/x.hdf5"], "--out and --format are options of export"),
    ("data", ["export", "hopper-medium", "--out", "{tmp}"], "that is a folder"),
    ("data", ["export", "hopper-medium", "--out", "{file}/x.hdf5"], "--out {file}: that is a file"),
    ("data", ["export", "hopper-medium", "--out", "{ro}/x.hdf5"], "cannot write there"),
    ("data", ["export", "hopper-medium", "--format", "minari", "--out", "{file}"], "that is a file"),
    ("data", ["make", "hopper-medium", "--cache", "{file}"], "--cache {file}: that is a file"),
    ("data", ["make", "hopper-medium", "--cache", "{ro}/cache"], "cannot write there"),
    # behavior: unknown names
    ("behavior", ["show", "hoper-expert"], "no behaviour policy 'hoper-expert'; shipped: halfcheetah-cap1"),
    ("behavior", ["train", "hoper"], "invalid choice: 'hoper'"),
    ("behavior", ["fly"], "invalid choice: 'fly'"),
    # behavior: counts, seeds, parameters
    ("behavior", ["train", "hopper", "--iterations", "0"], "--iterations: 0 is not allowed"),
    ("behavior", ["train", "hopper", "--n-directions", "0"], "--n-directions: 0 is not allowed"),
    ("behavior", ["train", "hopper", "--workers", "0"], "--workers: 0 is not allowed"),
    ("behavior", ["train", "hopper", "--eval-episodes", "-2"], "--eval-episodes: -2 is not allowed"),
    ("behavior", ["train", "hopper", "--seed", "-1"], "--seed: -1 is not allowed"),
    ("behavior", ["train", "hopper", "--top", "9"], "--top 9: the best directions kept must be at most"),
    ("behavior", ["train", "hopper", "--step-size", "0"], "--step-size 0: it must be positive"),
    ("behavior", ["train", "hopper", "--noise", "-0.1"], "--noise -0.1: it must be positive"),
    ("behavior", ["train", "hopper", "--action-noise", "-1"], "--action-noise: -1 is not allowed"),
    ("behavior", ["train", "hopper", "--speed-switch", "2"], "--speed-switch 2: a probability"),
    ("behavior", ["train", "hopper", "--speed-lo", "3", "--speed-hi", "2"], "--speed-lo 3 is above --speed-hi 2"),
    ("behavior", ["train", "hopper", "--step-size", "fast"], "'fast' is not a number"),
    ("behavior", ["train", "hopper", "--gait", "a/b", "--out", "{tmp}"], "--gait 'a/b'"),
    # behavior: outputs and resumption
    ("behavior", ["train", "hopper", "--out", "{file}"], "--out {file}: that is a file"),
    ("behavior", ["train", "hopper", "--out", "{ro}"], "cannot write there"),
    ("behavior", ["train", "hopper", "--resume", "--out", "{tmp}"], "--resume: nothing to resume in {tmp}"),
    ("behavior", ["train", "hopper", "--checkpoint", "{tmp}"], "unrecognized arguments: --checkpoint"),
    # coursework: unknown names
    ("coursework", ["grade", "cvar2", "{file}"], "unknown assignment 'cvar2'; choose one of cvar, design"),
    ("coursework", ["start", "nope", "{tmp}/new"], "unknown assignment 'nope'"),
    ("coursework", ["submit", "cvar"], "invalid choice: 'submit'"),
    # coursework: seeds, time limits, files
    ("coursework", ["grade", "cvar", "{file}", "--seed", "-1"], "--seed: -1 is not allowed"),
    ("coursework", ["grade", "cvar", "{file}", "--seed", "x"], "'x' is not a whole number"),
    ("coursework", ["grade", "cvar", "{file}", "--timeout", "0"], "--timeout 0: the time limit must be positive"),
    ("coursework", ["grade", "cvar", "{file}", "--timeout", "-3"], "--timeout -3: the time limit must be positive"),
    ("coursework", ["grade", "cvar", "{file}", "--timeout", "nan"], "--timeout nan"),
    ("coursework", ["grade", "cvar", "{tmp}/nope.py"], "solution file {tmp}/nope.py not found"),
    ("coursework", ["grade", "cvar", "{tmp}"], "SOLUTION {tmp}: that is a folder"),
    # coursework: the folder of start
    ("coursework", ["start", "cvar", "{file}"], "FOLDER {file}: that is a file"),
    ("coursework", ["start", "cvar", "{file}/hw"], "cannot write there"),
    ("coursework", ["start", "cvar", "{ro}/hw"], "cannot write there"),
    ("coursework", ["start", "cvar", "{hw}"], "{hw}/cvar.py already exist(s); nothing was copied"),
]


@pytest.mark.parametrize("command, argv, fragment", BAD, ids=[f"{c}-{' '.join(a)}" for c, a, _ in BAD])
def test_a_wrong_invocation_is_one_line_before_any_work(command, argv, fragment, paths, nothing_runs, capsys):
    argv = [a.format(**paths) for a in argv]
    assert MAINS[command](argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert fragment.format(**paths) in err and "Traceback" not in err
    assert 1 <= len(lines) <= 2 and "error: " in lines[-1], err      # argparse: its usage line, then the error
    assert len(lines) == 1 or lines[0].startswith("usage: "), err
    assert open(paths["hw"] + "/cvar.py").read() == "# the student's work\n"     # the stub was not copied over


def test_a_failed_check_stays_exit_1_and_the_grader_refusing_a_path_is_2(tmp_path, monkeypatch, capsys):
    solution = tmp_path / "cvar.py"
    solution.write_text("")
    failed = types.SimpleNamespace(results=[])
    monkeypatch.setattr(grader, "grade", lambda *a, **k: failed)
    monkeypatch.setattr(grader, "format_report", lambda g: "report")
    for verdict, status in (("failed", 1), ("incomplete", 3), ("passed", 0)):
        monkeypatch.setattr(grader, "verdict", lambda g, v=verdict: v)
        assert coursework_cli.main(["grade", "cvar", str(solution)]) == status
    def refuses(*args, **kwargs):
        raise coursework.TinyOraacError("no")
    monkeypatch.setattr(grader, "grade", refuses)
    assert coursework_cli.main(["grade", "cvar", str(solution)]) == 2
    assert capsys.readouterr().err.strip() == "python -m tinyoraac.coursework: error: no"


@pytest.mark.parametrize("module, argv, fragment", [
    ("tinyoraac.data", ["make", "hoper-medium", "--data-size", "500"], "unknown dataset 'hoper-medium'"),
    ("tinyoraac.behavior", ["show", "hoper-expert"], "no behaviour policy 'hoper-expert'"),
    ("tinyoraac.coursework", ["grade", "cvar2", "x.py"], "unknown assignment 'cvar2'"),
])
def test_the_real_entry_point_gives_one_line(module, argv, fragment, tmp_path):
    env = {**os.environ, "TINYORAAC_CACHE": str(tmp_path), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=60)
    assert out.returncode == 2 and out.stdout == "", out
    assert out.stderr.count("\n") == 1 and fragment in out.stderr and "Traceback" not in out.stderr
    assert out.stderr.startswith(f"python -m {module}: error: ")
    assert list(tmp_path.iterdir()) == []                                # nothing was made


def test_cache_option_and_the_environment_variable_are_the_same_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "not-this-one"))
    argv = ["make", "halfcheetah-expert", "--data-size", "500", "--workers", "1"]
    assert data_cli.main(argv + ["--cache", str(tmp_path / "root")]) == 0
    made = tmp_path / "root" / "datasets" / "halfcheetah-expert-n500-s0.npz"
    assert made.is_file() and not (tmp_path / "not-this-one" / "datasets").exists()
    capsys.readouterr()
    monkeypatch.setenv("TINYORAAC_CACHE", str(tmp_path / "root"))
    monkeypatch.setattr(generate, "make", _work_started)                # the file is found, not made again
    assert data_cli.main(argv) == 0
    assert str(made) in capsys.readouterr().out
    assert data_cli.main(["list", "--data-size", "500", "--cache", str(tmp_path / "root")]) == 0
    assert f"[made] {made}" in capsys.readouterr().out


def test_behavior_resumes_its_checkpoint_in_out_and_ctrl_c_says_add_resume(tmp_path, monkeypatch, capsys):
    from tinyoraac.training import checkpoint
    from tinyoraac.utils import TrainingInterrupted
    calls = []

    def interrupted(cfg, out_dir, checkpoint_dir, resume, gait):
        calls.append((out_dir, checkpoint_dir, resume, gait))
        raise TrainingInterrupted(40, checkpoint_dir)
    monkeypatch.setattr(ship, "train_and_ship", interrupted)
    argv = ["train", "hopper", "--seed", "3", "--gait", "hopper-x", "--out", str(tmp_path)]
    assert ship.main(argv) == 130
    folder = tmp_path / "checkpoints" / "hopper-x-s3"
    assert calls == [(tmp_path, folder, False, "hopper-x")]
    err = capsys.readouterr().err
    assert f"interrupted at iteration 40: saved to {folder}; add --resume" in err and "Traceback" not in err
    folder.mkdir(parents=True)
    (folder / checkpoint.FILE).write_bytes(b"")                           # a saved run: --resume continues it
    assert ship.main(argv + ["--resume"]) == 130 and calls[-1] == (tmp_path, folder, True, "hopper-x")


def _parsers(parser: argparse.ArgumentParser):
    """The parser and its subcommands' parsers."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


@pytest.mark.parametrize("parser", [data_cli.parser, ship.parser, coursework_cli.parser],
                         ids=["data", "behavior", "coursework"])
def test_every_option_has_a_help_line(parser, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "10000")
    for p in _parsers(parser()):
        for action in p._actions:
            assert action.help and action.help != argparse.SUPPRESS, (p.prog, action.option_strings or action.dest)
            if isinstance(action, argparse._SubParsersAction):
                assert all(c.help for c in action._choices_actions), p.prog
        with pytest.raises(SystemExit) as e:
            p.parse_args(["--help"])
        shown = " ".join(capsys.readouterr().out.split())
        assert e.value.code == 0
        for action in p._actions:
            assert " ".join(action.help.replace("%%", "%").split())[:40] in shown, (p.prog, action.help)
