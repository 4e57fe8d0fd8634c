"""Bad input to ``python -m tinyoraac.offline`` and ``python -m tinyoraac.table`` (the reliability catalogue,
counted in docs/reliability.md): every case is refused with a clear error that names the problem, never a traceback
from deep inside NumPy; the in-process cases also show that nothing ran (the work is made to fail the test), with
exit status 2 and one line. Unknown names, counts and settings outside their domain, wrong types, unknown ``--set``
keys, a batch larger than the dataset, distortions that return NaN, the wrong shape, values outside [0, 1] or
decreasing ones, or raise; output folders that are files or cannot be written, ``--resume`` with nothing to resume;
and every option has a help line. The other seven commands' wrong invocations are catalogued beside their command
line, in ``test_cli_car.py`` (car, car_exact, owcpg, budget) and ``test_cli_data.py`` (data, behavior,
coursework), the shared wrapper in ``test_cli.py``, the first hour's edges in ``test_reliability_cli.py``.
"""
import subprocess
import sys
from pathlib import Path

import pytest

from tinyoraac.experiments import table
from tinyoraac.utils import TinyOraacError

from conftest import cli_env  # tests/conftest.py


def _cli_error(hopper_cache, *args):
    out = subprocess.run([sys.executable, "-m", "tinyoraac.offline", *args], env=cli_env(hopper_cache),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "Traceback" not in out.stderr, out.stderr
    return out.stderr


BAD_DISTORTIONS = {
    "nan.py": ("def beta(u):\n    return u * float('nan')\n", "NaN"),
    "shape.py": ("def beta(u):\n    return u.ravel()[:3]\n", "shape"),
    "range.py": ("def beta(u):\n    return 2 * u\n", "must lie in"),
    "decreasing.py": ("def beta(u):\n    return 1 - u\n", "decreasing"),
    "raises.py": ("def beta(u):\n    raise RuntimeError('oops')\n", "raised RuntimeError"),
}


@pytest.mark.parametrize("name", sorted(BAD_DISTORTIONS))
def test_catalogue_bad_distortions_through_the_cli(hopper_cache, tmp_path, name):
    code, message = BAD_DISTORTIONS[name]
    (tmp_path / name).write_text("import numpy as np\n" + code)
    assert message in _cli_error(hopper_cache, "--distortion", f"{tmp_path / name}:beta", "--steps", "5")


@pytest.mark.parametrize("args, message", [
    (["--dataset", "hopper-easy"], "unknown dataset 'hopper-easy'; choose one of"),
    (["--algo", "bcq"], "unknown algorithm 'bcq'; choose one of"),
    (["--set", "lr_critic=-0.001"], "lr_critic must be positive"),
    (["--distortion", "cvar:1.5"], "alpha must be in (0, 1]"),
    (["--lam", "-0.5"], "--lam: -0.5 is not allowed: it must be ≥ 0"),
    (["--set", "batch_size=50000"], "larger than the dataset"),
    (["--set", "critic_merge=0"], "critic_merge must be a whole number of at least 1, got 0"),
    (["--set", "vae_hidden=[0, 5]"], "vae_hidden must be a list of layer widths"),
    (["--algo", "bear", "--set", "critic_hidden=[64, 0]"], "critic_hidden must be a list of layer widths"),
    (["--set", "reward_scale=0"], "reward_scale must be positive"),
    (["--resume", "--out", "/nonexistent/run"], "nothing to resume in /nonexistent/run"),
])
def test_catalogue_bad_names_and_settings_through_the_cli(hopper_cache, args, message):
    assert message in _cli_error(hopper_cache, "--data-size", "20000", "--steps", "5", *args)


def test_catalogue_unknown_table_row_lists_the_valid_ones():
    with pytest.raises(TinyOraacError, match="O-D4PG"):
        table.make_jobs(["hopper-medium"], ["BCQ"], 1, Path("/tmp"))


def _refused(command, argv, monkeypatch, capsys, work):
    """``command.main(argv)`` in this process, with ``work`` (the function that would train) made to fail the
    test if it is reached: the exit status and the one line of stderr."""
    monkeypatch.setattr(command, work, lambda *a, **k: pytest.fail(f"{argv} started work"))
    status = command.main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return status, err


OFFLINE_CASES = [   # (argv, exit status, fragment): every category of issue 21, for python -m tinyoraac.offline
    (["--dataset", "hopper-easy"], 2, "unknown dataset 'hopper-easy'; choose one of"),
    (["--algo", "bcq"], 2, "unknown algorithm 'bcq'; choose one of"),
    (["--preset", "huge"], 2, "preset must be one of 'cpu', 'cpu-6k', 'paper', got 'huge'"),
    (["--steps", "-5"], 2, "--steps: -5 is not allowed: it must be at least 1"),
    (["--steps", "0"], 2, "--steps: 0 is not allowed"),
    (["--eval-episodes", "0"], 2, "--eval-episodes: 0 is not allowed"),
    (["--final-episodes", "-1"], 2, "--final-episodes: -1 is not allowed"),
    (["--data-size", "0"], 2, "--data-size: 0 is not allowed"),
    (["--checkpoint-every", "0"], 2, "--checkpoint-every 0: must be at least 1"),
    (["--seed", "-1"], 2, "--seed: -1 is not allowed: it must be ≥ 0"),
    (["--steps", "ten"], 2, "--steps: 'ten' is not a whole number"),
    (["--set", "batch_size=abc"], 2, "--set batch_size=abc: batch_size takes a whole number"),
    (["--set", "batch_size=64.5"], 2, "--set batch_size=64.5: batch_size takes a whole number"),
    (["--set", "gamma=1.5"], 2, "gamma must be in [0, 1], got 1.5"),
    (["--set", "batch_sise=64"], 2, "'batch_sise' is not a setting of oraac's Config; valid keys: actor_every"),
    (["--distortion", "cvar:0"], 2, "alpha must be in (0, 1]"),
    (["--lam", "-0.5"], 2, "--lam: -0.5 is not allowed"),
    (["--resume"], 2, "--resume continues the run saved in --out: give --out DIR"),
]


@pytest.mark.parametrize("argv, status, message", OFFLINE_CASES)
def test_catalogue_offline_refuses_before_any_work(argv, status, message, monkeypatch, capsys):
    from tinyoraac import offline as command
    got, err = _refused(command, argv, monkeypatch, capsys, "run")
    assert got == status and message in err and err.startswith("python -m tinyoraac.offline: error:")


def test_catalogue_offline_output_and_resume(tmp_path, monkeypatch, capsys):
    from tinyoraac import offline as command
    (tmp_path / "file").write_text("x")
    for argv, message in [(["--out", str(tmp_path / "file")], "that is a file"),
                          (["--out", "/proc/tinyoraac-run"], "cannot write there"),
                          (["--out", str(tmp_path / "empty"), "--resume"], "nothing to resume in"),
                          (["--cache", str(tmp_path / "file")], "--cache")]:
        status, err = _refused(command, argv, monkeypatch, capsys, "run")
        assert status == 2 and message in err, (argv, err)


TABLE_CASES = [     # the same for python -m tinyoraac.table (``--seeds`` is a list there too)
    (["--datasets", "hopper-easy"], "unknown dataset 'hopper-easy'"),
    (["--rows", "BCQ"], "unknown row 'BCQ'; choose from"),
    (["--seeds", "-1"], "--seeds: -1 is not allowed"),
    (["--seeds", "0", "0"], "seeds are numbers ≥ 0, each once"),
    (["--workers", "0"], "--workers: 0 is not allowed"),
    (["--steps", "-5"], "--steps: -5 is not allowed"),
    (["--lambdas", "-0.1"], "--lambdas: -0.1 is not allowed"),
    (["--set", "batch_size=64.5"], "batch_size takes a whole number"),
    (["--set", "bogus=1"], "'bogus' is not a field of oraac.Config"),
    (["--distortion", "cvar:2"], "alpha must be in (0, 1]"),
    (["--preset", "huge"], "preset must be one of 'cpu', 'cpu-6k', 'paper', got 'huge'"),
    (["--address", "tcp://x:1"], "--address and --scheduler-file are for --executor dask"),
]


@pytest.mark.parametrize("argv, message", TABLE_CASES)
def test_catalogue_table_refuses_before_any_work(argv, message, tmp_path, monkeypatch, capsys):
    from tinyoraac import table as command
    status, err = _refused(command, [*argv, "--out", str(tmp_path / "t")], monkeypatch, capsys, "run")
    assert status == 2 and message in err and err.startswith("python -m tinyoraac.table: error:")


def test_catalogue_table_output_and_resume(tmp_path, monkeypatch, capsys):
    from tinyoraac import table as command
    (tmp_path / "file").write_text("x")
    for argv, message in [(["--out", str(tmp_path / "file")], "that is a file"),
                          (["--out", "/proc/tinyoraac-sweep"], "cannot write there"),
                          (["--out", str(tmp_path / "empty"), "--resume"], "nothing to resume in")]:
        status, err = _refused(command, ["--rows", "Behavior", *argv], monkeypatch, capsys, "run")
        assert status == 2 and message in err, (argv, err)


def test_catalogue_every_option_has_a_help_line():
    from tinyoraac import offline as offline_cli, table as table_cli
    for p in (offline_cli.parser(), table_cli.parser()):
        bare = [a.option_strings for a in p._actions if a.option_strings and not (a.help or "").strip()]
        assert not bare, f"{p.prog}: options without help: {bare}"


def test_catalogue_unwritable_output_folder(hopper_cache, tmp_path):
    (tmp_path / "a_file").write_text("not a folder")
    assert "cannot write there (Not a directory)" in _cli_error(hopper_cache, "--data-size", "20000", "--steps", "5",
                                                  "--out", str(tmp_path / "a_file" / "run"))
