"""lib/cli.py, the one command-line language: options from a config's fields and their help lines, ``--set`` converted
by field type, output checks, the error wrapper (exit 2 usage, 1 runtime, 130 Ctrl-C), files others can read."""
import concurrent.futures as cf
import multiprocessing
import os
import stat
from dataclasses import dataclass

import pytest

from tinyoraac.lib import cli, fields
from tinyoraac.lib.fields import setting
from tinyoraac.utils import DivergenceError, TinyOraacError, TrainingInterrupted, write_json


@dataclass
class Toy:
    """A config as the package writes them."""
    steps: int = setting(100, "gradient steps")
    rate: float = setting(0.5, "a rate in (0, 1]")
    name: str = setting("cvar:0.1", "a spec")
    hidden: tuple = setting((64, 64), "hidden layers")
    levels: tuple[float, ...] = setting((), "λ values")
    width: int | None = setting(None, "a width (None: the default one)")
    fast: bool = setting(False, "go fast")
    extra: dict = setting(help="overrides", factory=dict)


def test_the_fields_help_lines_are_the_help_of_every_option():
    assert fields.help_of(Toy) == {"steps": "gradient steps", "rate": "a rate in (0, 1]", "name": "a spec",
                                   "hidden": "hidden layers", "levels": "λ values",
                                   "width": "a width (None: the default one)", "fast": "go fast", "extra": "overrides"}


def _parser(**kw):
    p = cli.Parser(prog="toy")
    cli.add_fields(p, Toy, ["steps", "rate", "name", "hidden", "levels", "width", "fast"], **kw)
    return p


def test_options_parse_by_the_field_type_and_only_given_ones_are_returned():
    a = _parser().parse_args(["--steps", "7", "--hidden", "32", "16", "--levels", "0.1", "0.5", "--width", "none",
                              "--fast"])
    assert cli.given(a, Toy, ["steps", "rate", "hidden", "levels", "width", "fast"]) == {
        "steps": 7, "hidden": (32, 16), "levels": (0.1, 0.5), "fast": True}   # width=None reads as not given
    assert cli.given(_parser().parse_args([]), Toy, ["steps", "rate"]) == {}
    text = _parser().format_help()
    assert "gradient steps (default: 100)" in text and "(default: the default one)" in text and "--no-fast" in text


@pytest.mark.parametrize("argv, message", [
    (["--steps", "64.5"], "argument --steps: '64.5' is not a whole number"),
    (["--rate", "nan"], "'nan' is not a finite number"),
    (["--steps", "0"], "argument --steps: 0 is not allowed: it must be at least 1"),
    (["--levels", "0.1", "-1"], "argument --levels: -1 is not allowed: it must be ≥ 0"),
])
def test_a_wrong_value_is_one_line_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        _parser(positive=("steps",), nonnegative=("levels",)).parse_args(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and message in err and err.startswith("toy: error:")


def test_set_converts_by_field_type_and_lists_the_keys():
    assert cli.settings(["steps=5", "hidden=[8,8]", "width=null", "fast=false", "name=wang:0.7",
                         'extra={"a": 1}'], Toy) == {"steps": 5, "hidden": (8, 8), "width": None, "fast": False,
                                                     "name": "wang:0.7", "extra": {"a": 1}}
    with pytest.raises(cli.UsageError, match=r"--set steps=abc: steps takes a whole number \(its default is 100\)"):
        cli.settings(["steps=abc"], Toy)
    with pytest.raises(cli.UsageError, match="'stepz' is not a field of .*valid keys: extra, fast, hidden"):
        cli.settings(["stepz=1"], Toy)
    with pytest.raises(cli.UsageError, match="write KEY=VALUE"):
        cli.settings(["steps"], Toy)


def test_check_out_refuses_a_file_and_an_unmakeable_folder(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(cli.UsageError, match="that is a file"):
        cli.check_out(tmp_path / "f")
    with pytest.raises(cli.UsageError, match=r"cannot write there \(Not a directory\)"):
        cli.check_out(tmp_path / "f" / "run")
    with pytest.raises(cli.UsageError, match="cannot write there"):
        cli.check_out("/proc/tinyoraac-out")              # not writable even for root
    assert cli.check_out(tmp_path / "new" / "run").is_dir() and not list((tmp_path / "new" / "run").iterdir())
    with pytest.raises(cli.UsageError, match="that is a folder"):
        cli.check_file_out(tmp_path)


def _raise(kind):
    raise {"usage": cli.UsageError("bad --steps 0"), "runtime": TinyOraacError("the dataset is\nbroken"),
           "diverged": DivergenceError("critic loss is nan"), "ctrl-c": TrainingInterrupted(5, "runs/x")}[kind]


@pytest.mark.parametrize("kind, status, line", [
    ("usage", 2, "p: error: bad --steps 0"), ("runtime", 1, "p: error: the dataset is broken"),
    ("diverged", 1, "p: error: critic loss is nan"),
    ("ctrl-c", 130, "p: interrupted at step 5: saved to runs/x; continue with the same command and --resume"),
])
def test_the_wrapper_gives_one_line_and_the_exit_status(kind, status, line, capsys):
    assert cli.command(lambda argv: _raise(kind), prog="p") == status
    err = capsys.readouterr().err
    assert err.strip() == line and "Traceback" not in err


def test_an_error_raised_in_a_worker_process_reads_the_same(capsys):
    def body(argv):
        with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as ex:
            ex.submit(_raise, "runtime").result()
    assert cli.command(body, prog="p") == 1
    assert capsys.readouterr().err.strip() == "p: error: the dataset is broken"


def test_usage_turns_a_config_error_into_a_usage_error():
    with pytest.raises(cli.UsageError, match="lam"):
        with cli.usage():
            raise TinyOraacError("lam (λ) must be ≥ 0")


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664)])
def test_written_files_follow_the_users_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        path = write_json(tmp_path / "r.json", {"a": 1})
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == mode       # not mkstemp's 0600: a class can share a cache


def test_use_cache_sets_the_one_cache_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("TINYORAAC_CACHE", "elsewhere")
    cli.use_cache(tmp_path / "c")
    assert os.environ["TINYORAAC_CACHE"] == str((tmp_path / "c").resolve())
