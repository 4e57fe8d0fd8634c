"""Nothing lost, nothing silent: faults injected on purpose.

Part 1 — interruptions: SIGKILL at a random step, then ``--resume``, ends with the same parameters as an
uninterrupted run; Ctrl-C saves and says how to resume (in a sweep, Part 4: every running job, and no other
starts); a killed writer never leaves a half-written file.
Part 2 — divergence: a NaN or inf stops the run naming the network, the step and the last checkpoint.
Part 3 — THE CATALOGUE of bad inputs (counted in docs/reliability.md): each case gets a clear error that names the
problem, never a traceback from deep inside NumPy. Here: datasets, distortions, disks, and the ``offline`` and
``table`` commands; the other seven commands' wrong invocations are catalogued beside their command line, in
``tests/cli/test_cli_car.py`` (car, car_exact, owcpg, budget) and ``tests/cli/test_cli_data.py`` (data, behavior,
coursework), and the shared wrapper in ``tests/cli/test_cli.py``.
Part 4 — determinism across processes and across sweep worker counts.
"""
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tinyoraac import data, nn, oraac
from tinyoraac.experiments import offline, table
from tinyoraac.training import checkpoint, loop
from tinyoraac.distortions import DistortionError
from tinyoraac.utils import DivergenceError, TinyOraacError, atomic_write

from conftest import sweep_of  # tests/conftest.py

TINY_AGENT = ["--set", "batch_size=32", "--set", "vae_hidden=[16, 16]", "--set", "actor_hidden=[16]",
              "--set", "critic_width=16", "--set", "log_every=10"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A cache holding a small hopper-medium dataset (20k transitions) for the CLI runs."""
    folder = tmp_path_factory.mktemp("cache")
    ds = data.make("hopper-medium", size=20_000, seed=0, verbose=False)
    data.save(ds, data.dataset_path("hopper-medium", 20_000, 0, folder / "datasets"))
    return folder


def _env(cache):
    return {**os.environ, "TINYORAAC_CACHE": str(cache), "TINYORAAC_QUIET": "1", "OPENBLAS_NUM_THREADS": "1"}


def _offline_cmd(out, steps=160, extra=()):
    return [sys.executable, "-m", "tinyoraac.offline", "--dataset", "hopper-medium", "--data-size", "20000",
            "--steps", str(steps), "--eval-every", "80", "--eval-episodes", "2", "--final-episodes", "2",
            "--checkpoint-every", "10", *TINY_AGENT, "--out", str(out), *extra]


def _params(folder):
    return dict(nn.tree_leaves(nn.load(Path(folder) / "final.npz")))


def _same_params(a, b):
    pa, pb = _params(a), _params(b)
    return pa.keys() == pb.keys() and all(np.array_equal(pa[k], pb[k]) for k in pa)


def _saved_step(folder):
    try:
        return json.loads(str(np.load(Path(folder) / checkpoint.FILE)["meta.json"]))["step"]
    except Exception:
        return 0


def _finished(cmd_of, cache, tmp_path_factory, name: str):
    """The folder of a command ``cmd_of(folder)`` run to its end."""
    out = tmp_path_factory.mktemp(name)
    done = subprocess.run(cmd_of(out), env=_env(cache), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def uninterrupted(cache, tmp_path_factory):
    return _finished(_offline_cmd, cache, tmp_path_factory, "full")


# ------------------------------------------------------------------------------------------ 1. interruptions
def test_sigkill_then_resume_gives_exactly_the_uninterrupted_parameters(cache, uninterrupted, tmp_path):
    kill_after = int(np.random.default_rng().integers(20, 130))    # a random step, as a laptop dies anywhere
    proc = subprocess.Popen(_offline_cmd(tmp_path), env=_env(cache), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.time()
    while _saved_step(tmp_path) < kill_after and proc.poll() is None and time.time() - t0 < 300:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "results.json").exists(), "the run finished before it could be killed"
    resumed = subprocess.run([sys.executable, "-m", "tinyoraac.offline", "--out", str(tmp_path), "--resume"],
                             env=_env(cache), capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert _same_params(tmp_path, uninterrupted), f"killed after step ≥ {kill_after}"
    a = json.loads((tmp_path / "results.json").read_text())
    b = json.loads((uninterrupted / "results.json").read_text())
    assert a["evals"] == b["evals"] and a["selected"] == b["selected"] and a["final"] == b["final"]


def test_ctrl_c_saves_a_checkpoint_and_says_how_to_resume(cache, uninterrupted, tmp_path):
    proc = subprocess.Popen(_offline_cmd(tmp_path), env=_env(cache), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while _saved_step(tmp_path) < 30 and proc.poll() is None and time.time() - t0 < 300:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert f"saved to {tmp_path}; continue with the same command and --resume" in err and "Traceback" not in err
    resumed = subprocess.run([sys.executable, "-m", "tinyoraac.offline", "--out", str(tmp_path), "--resume"],
                             env=_env(cache), capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0 and _same_params(tmp_path, uninterrupted)


WRITER = """
import sys, numpy as np
from tinyoraac import nn
i = 0
while True:
    i += 1
    nn.save(sys.argv[1], {"w": np.full(2_000_000, i, np.float32), "i": np.array(i)})
"""


def test_a_killed_writer_leaves_the_old_file_or_the_new_one(tmp_path):
    target = tmp_path / "params.npz"
    nn.save(target, {"w": np.zeros(2_000_000, np.float32), "i": np.array(0)})
    rng = np.random.default_rng(0)
    for trial in range(6):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], env={**os.environ})
        time.sleep(0.3 + rng.uniform(0, 0.4))          # somewhere inside a write, most likely
        proc.kill()
        proc.wait()
        tree = nn.load(target)                         # never a half-written file that loads wrongly
        assert np.all(tree["w"] == tree["i"])
    assert not [p for p in tmp_path.iterdir() if p.name != "params.npz" and not p.name.startswith(".params")]


# ------------------------------------------------------------------------------------------ 2. divergence
def _bandit(T=200, reward=1.0):
    rng = np.random.default_rng(0)
    s = rng.normal(size=(T, 2)).astype("f4")
    return {"observations": s, "actions": rng.uniform(-1, 1, (T, 1)).astype("f4"),
            "rewards": np.full(T, reward, "f4"), "next_observations": s, "terminals": np.zeros(T, bool)}


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                            "ignore:invalid value encountered:RuntimeWarning")  # the divergence this test provokes
def test_divergence_names_the_network_the_step_and_the_checkpoint(tmp_path):
    cfg = oraac.Config(steps=50, batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,), log_every=5)
    with pytest.raises(DivergenceError, match=r"critic (loss|gradient) .* step 1\b.*none saved"):
        loop.train(oraac.AGENT, cfg, _bandit(reward=3e38), progress=False)
    ds = _bandit()
    loop.train(oraac.AGENT, cfg, ds, progress=False, checkpoint_dir=tmp_path, checkpoint_every=10)   # a good run
    ds["rewards"][:] = np.inf                                                              # then it goes bad
    with pytest.raises(DivergenceError, match=f"Last good checkpoint: {tmp_path}"):
        loop.train(oraac.AGENT, oraac.Config(**{**cfg.to_dict(), "steps": 60}), ds, progress=False,
                   checkpoint_dir=tmp_path, checkpoint_every=10, resume=False)


def test_offline_cli_reports_divergence_without_a_traceback(cache, tmp_path):
    out = subprocess.run(_offline_cmd(tmp_path, steps=20, extra=["--set", "reward_scale=1e38"]), env=_env(cache),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "diverged" in out.stderr and "Traceback" not in out.stderr


# ------------------------------------------------------------------------------------------ 3. the catalogue
def _cli_error(cache, *args):
    out = subprocess.run([sys.executable, "-m", "tinyoraac.offline", *args], env=_env(cache), capture_output=True,
                         text=True, timeout=300)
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
def test_catalogue_bad_distortions_through_the_cli(cache, tmp_path, name):
    code, message = BAD_DISTORTIONS[name]
    (tmp_path / name).write_text("import numpy as np\n" + code)
    assert message in _cli_error(cache, "--distortion", f"{tmp_path / name}:beta", "--steps", "5")


def _saved_dataset(tmp_path, mutate):
    ds = data.make("hopper-medium-paper", size=3000, seed=0, verbose=False)   # its hopper falls: terminals
    mutate(ds)
    return ds


@pytest.mark.parametrize("case, mutate, message", [
    ("missing key", lambda d: d.pop("terminals"), "missing the key 'terminals'"),
    ("wrong dtype", lambda d: d.__setitem__("rewards", d["rewards"].astype(np.float64)), "float32"),
    ("wrong shape", lambda d: d.__setitem__("actions", d["actions"][:, :1].ravel()), "dimensions"),
    ("mismatched lengths", lambda d: d.__setitem__("rewards", d["rewards"][:-5]), "rows"),
    ("NaN rewards", lambda d: d["rewards"].__setitem__(7, np.nan), "NaN"),
    ("boundary without its flag", lambda d: d["terminals"].__setitem__(np.flatnonzero(d["terminals"])[0], False),
     "boundary"),
])
def test_catalogue_bad_dataset_contents(case, mutate, message, tmp_path):
    ds = _saved_dataset(tmp_path, mutate)
    with pytest.raises(TinyOraacError, match=message):
        data.validate(ds)


def test_catalogue_truncated_dataset_file_is_regenerated(tmp_path, capsys):
    path = data.dataset_path("hopper-medium", 3000, 0, tmp_path / "datasets")
    data.save(data.make("hopper-medium", size=3000, seed=0, verbose=False), path)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 3])
    ds = data.load("hopper-medium", size=3000, seed=0, cache=tmp_path / "datasets", verbose=False)
    assert len(ds["rewards"]) == 3000 and "regenerating" in capsys.readouterr().err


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
def test_catalogue_bad_names_and_settings_through_the_cli(cache, args, message):
    assert message in _cli_error(cache, "--data-size", "20000", "--steps", "5", *args)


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
    (["--preset", "huge"], 2, "preset must be one of 'cpu', 'paper', got 'huge'"),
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
    (["--preset", "huge"], "preset must be one of 'cpu', 'paper', got 'huge'"),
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


def test_catalogue_full_disk_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "params.npz"
    nn.save(target, {"w": np.ones(3)})

    def full_disk(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(np, "savez", full_disk)
    with pytest.raises(TinyOraacError, match="No space left on device.*previous file.*unchanged"):
        nn.save(target, {"w": np.zeros(3)})
    monkeypatch.undo()
    np.testing.assert_array_equal(nn.load(target)["w"], np.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["params.npz"]                 # no temporary left behind


def test_catalogue_unwritable_output_folder(cache, tmp_path):
    (tmp_path / "a_file").write_text("not a folder")
    assert "cannot write there (Not a directory)" in _cli_error(cache, "--data-size", "20000", "--steps", "5",
                                                  "--out", str(tmp_path / "a_file" / "run"))


def test_catalogue_checkpoint_of_other_settings_is_refused_on_resume(tmp_path):
    cfg = oraac.Config(steps=10, batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,))
    loop.train(oraac.AGENT, cfg, _bandit(), progress=False, checkpoint_dir=tmp_path, checkpoint_every=5)
    other = oraac.Config(**{**cfg.to_dict(), "lr_actor": 0.5})
    with pytest.raises(checkpoint.CheckpointMismatch, match="lr_actor"):
        loop.train(oraac.AGENT, other, _bandit(), progress=False, checkpoint_dir=tmp_path, resume=True)



def test_catalogue_checkpoint_metadata_alone_and_a_truncated_checkpoint(tmp_path):
    """``load_meta`` (what the sweep reads to tell a finished run) gives ``load_raw``'s metadata without the arrays;
    a truncated or foreign file is a clear error either way."""
    cfg = oraac.Config(steps=10, batch_size=16, critic_width=8, actor_hidden=(8,), vae_hidden=(8,))
    loop.train(oraac.AGENT, cfg, _bandit(), progress=False, checkpoint_dir=tmp_path, checkpoint_every=5)
    meta = checkpoint.load_meta(tmp_path)
    assert meta == checkpoint.load_raw(tmp_path)[1] and meta["step"] == 10
    path = tmp_path / checkpoint.FILE
    path.write_bytes(path.read_bytes()[:200])
    for load in (checkpoint.load_meta, checkpoint.load_raw):
        with pytest.raises(TinyOraacError, match="truncated"):
            load(tmp_path)
    np.savez(path, w=np.zeros(2))                                      # an npz without metadata
    for load in (checkpoint.load_meta, checkpoint.load_raw):
        with pytest.raises(TinyOraacError, match="not a tinyoraac checkpoint"):
            load(tmp_path)

# ------------------------------------------------------------------------------------------ 4. determinism
def test_same_seed_same_results_across_processes_and_worker_counts(cache, tmp_path, monkeypatch):
    monkeypatch.setenv("TINYORAAC_CACHE", str(cache))
    kw = dict(steps=40, eval_every=20, eval_episodes=2, final_episodes=3, data_size=20_000,
              agent=dict(batch_size=32, vae_hidden=[16, 16], actor_hidden=[16], critic_width=16))
    results = {}
    for workers in (1, 2):
        jobs = table.make_jobs(["hopper-medium"], ["O-RAAC_0.1", "O-D4PG"], 2, tmp_path / f"w{workers}",
                               **sweep_of(**kw))
        table.sweep(jobs, workers=workers, log=lambda *_: None)
        results[workers] = {str(f.relative_to(tmp_path / f"w{workers}")): json.loads((f / "results.json").read_text())
                            for _, _, f in jobs}
    assert results[1].keys() == results[2].keys() and len(results[1]) == 4
    for key in results[1]:
        a, b = results[1][key], results[2][key]
        assert a["selected"] == b["selected"] and a["final"] == b["final"] and a["evals"] == b["evals"], key


def _children(pid):
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the workers")
def test_killing_the_sweep_stops_its_workers(cache, tmp_path):
    cmd = [sys.executable, "-m", "tinyoraac.table", "--datasets", "hopper-medium", "--rows", "O-RAAC_0.1",
           "--seeds", "0", "1", "--steps", "100000", "--data-size", "20000", "--workers", "2", "--no-figures",
           "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=_env(cache), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while len(_children(proc.pid)) < 3 and time.time() - t0 < 120:      # 2 workers + the resource tracker
        time.sleep(0.2)
    kids = _children(proc.pid)
    assert len(kids) >= 2
    proc.kill()
    proc.wait()
    t0 = time.time()
    alive = lambda: [k for k in kids if Path(f"/proc/{k}").exists() and "zombie" not in
                     Path(f"/proc/{k}/status").read_text().lower()]
    while alive() and time.time() - t0 < 30:
        time.sleep(0.2)
    assert not alive(), "workers kept running after the sweep was killed"


# A sweep of three jobs (one seed of three rows) on two workers, so that one waits in the pool's queue; a checkpoint
# only when a job is interrupted (every 100,000 steps otherwise).
SWEEP = ["--datasets", "hopper-medium", "--rows", "O-RAAC_0.1", "O-D4PG", "RAAC", "--seeds", "0", "--steps", "150",
         "--eval-every", "50", "--eval-episodes", "2", "--final-episodes", "2", "--data-size", "20000",
         "--workers", "2", "--checkpoint-every", "100000", "--no-figures", *TINY_AGENT]


def _sweep_cmd(out):
    return [sys.executable, "-m", "tinyoraac.table", *SWEEP, "--out", str(out)]


@pytest.fixture(scope="module")
def uninterrupted_sweep(cache, tmp_path_factory):
    return _finished(_sweep_cmd, cache, tmp_path_factory, "sweep")


def _training_workers(pid):
    """The pool workers of process ``pid``, and whether all are inside a training loop (their SIGINT caught: a
    worker, once set up, ignores it elsewhere)."""
    workers, training = [], True
    for kid in _children(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{kid}/cmdline").read_bytes():
                caught = Path(f"/proc/{kid}/status").read_text().split("SigCgt:")[1].split()[0]
                workers.append(kid)
                training = training and bool(int(caught, 16) & 1 << (signal.SIGINT - 1))
        except (OSError, IndexError):
            continue
    return workers, training


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs /proc to find the workers")
@pytest.mark.parametrize("whom", ["one worker", "the process group"])
def test_ctrl_c_stops_the_whole_sweep_which_then_resumes_exactly(cache, uninterrupted_sweep, tmp_path, whom):
    """SIGINT to one worker of a sweep started in the background (SIGINT ignored, as ``nohup ... &`` does), or to
    all its processes (a terminal's Ctrl-C): each running job saves a checkpoint and stops (no second SIGINT that
    would abort it), the queued one never starts, the command exits 130 at once; run again, it ends as if never
    interrupted."""
    ignore = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if whom == "one worker" else None
    proc = subprocess.Popen(_sweep_cmd(tmp_path), env=_env(cache), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=ignore)
    try:
        t0, started, workers, training = time.time(), [], [], False
        while not (len(started) == len(workers) == 2 and training) and proc.poll() is None and time.time() - t0 < 120:
            time.sleep(0.05)
            started = sorted(f.parent for f in tmp_path.glob("**/run.json"))  # first: both workers are set up then
            workers, training = _training_workers(proc.pid)
        assert len(started) == 2 and training, "the two workers never trained at once"
        t0 = time.time()
        if ignore:
            os.kill(workers[0], signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)     # its own session: the main process, its workers, its tracker
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()                            # its workers follow within a second
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert "interrupted: finished runs are kept and stopped ones saved in their checkpoints; run the same command " \
           "again to continue" in err and time.time() - t0 < 30
    assert sorted(f.parent for f in tmp_path.glob("**/run.json")) == started, "a job started after the interrupt"
    assert all(checkpoint.exists(f) and not (f / "results.json").exists() for f in started)
    again = subprocess.run(_sweep_cmd(tmp_path), env=_env(cache), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and again.stdout.count("resumed from its checkpoint") == 2, again.stderr
    done = sorted(f.relative_to(uninterrupted_sweep) for f in uninterrupted_sweep.glob("**/results.json"))
    assert len(done) == 3 and sorted(f.relative_to(tmp_path) for f in tmp_path.glob("**/results.json")) == done
    for name in done:
        a, b = (json.loads((out / name).read_text()) for out in (tmp_path, uninterrupted_sweep))
        assert a.pop("runtime_s") >= 0 and b.pop("runtime_s") >= 0 and a == b, name


def test_a_stopping_pool_starts_no_call_and_one_interrupted_call_stops_it(monkeypatch):
    import threading

    from tinyoraac.lib import process
    from tinyoraac.utils import TrainingInterrupted
    monkeypatch.setattr(process, "_STOP", threading.Event())   # as in a worker of a process.Pool

    def interrupted():
        raise TrainingInterrupted(7)
    assert process.unless_stopped(sum, [1, 2]) == 3 and not process._STOP.is_set()
    with pytest.raises(TrainingInterrupted):
        process.unless_stopped(interrupted)
    assert process._STOP.is_set()
    with pytest.raises(KeyboardInterrupt, match="not started"):
        process.unless_stopped(pytest.fail, "a call started after the pool was stopped")


def test_behaviour_training_resumes_exactly_after_ctrl_c(tmp_path, monkeypatch):
    from dataclasses import replace

    from tinyoraac.data import ars as behavior
    from tinyoraac.utils import TrainingInterrupted
    cfg = replace(behavior.PRESETS["hopper"], iterations=12, eval_every=4, n_directions=4, top=2, workers=1,
                  eval_episodes=2)
    full = behavior.train(cfg, verbose=False)
    real_save = behavior._save

    def save_then_ctrl_c(*args):
        real_save(*args)
        os.kill(os.getpid(), signal.SIGINT)            # as if the user pressed Ctrl-C during iteration 5
    monkeypatch.setattr(behavior, "_save", save_then_ctrl_c)
    with pytest.raises(TrainingInterrupted, match="interrupted at step 5"):
        behavior.train(cfg, verbose=False, checkpoint_dir=tmp_path, checkpoint_every=5)
    monkeypatch.setattr(behavior, "_save", real_save)
    resumed = behavior.train(cfg, verbose=False, checkpoint_dir=tmp_path, checkpoint_every=5, resume=True)
    assert len(resumed["snapshots"]) == len(full["snapshots"]) == 4
    for a, b in zip(full["snapshots"], resumed["snapshots"]):
        np.testing.assert_array_equal(a[0], b[0])                                   # the weights M
        assert a[3] == b[3]                                                         # their evaluation
    with pytest.raises(checkpoint.CheckpointMismatch):
        behavior.train(replace(cfg, step_size=0.5), verbose=False, checkpoint_dir=tmp_path, resume=True)


@pytest.mark.parametrize("recipe", [{}, dict(warmup_mode="prefix", prefix_prob=0.5, explore_len=15, n_step=5)])
def test_the_online_car_loop_resumes_exactly_after_ctrl_c(tmp_path, monkeypatch, recipe):
    import dataclasses
    from tinyoraac.experiments import car
    from tinyoraac.training import online
    from tinyoraac.envs import car as car_env
    from tinyoraac.utils import TrainingInterrupted
    cfg = online.OnlineConfig(agent=car.agent_config("raac", settings={"batch_size": 32}), env_steps=700, warmup=300,
                              log_every=50, **recipe)
    raac = car.agent_of(cfg)
    full = online.train(raac, cfg, car_env.make, progress=False)
    real_save, saves = checkpoint.save_raw, []

    def save_then_ctrl_c(*args):
        real_save(*args)
        saves.append(1)
        if len(saves) == 2:
            os.kill(os.getpid(), signal.SIGINT)        # Ctrl-C just after the checkpoint of step 400
    monkeypatch.setattr(checkpoint, "save_raw", save_then_ctrl_c)
    with pytest.raises(TrainingInterrupted, match="interrupted at step 400"):
        online.train(raac, cfg, car_env.make, progress=False, checkpoint_dir=tmp_path, checkpoint_every=200)
    monkeypatch.setattr(checkpoint, "save_raw", real_save)
    with pytest.raises(checkpoint.CheckpointMismatch, match=r"agent\.lr_critic differ"):   # the agent's count too
        other = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, lr_critic=3e-3))
        online.train(raac, other, car_env.make, progress=False, checkpoint_dir=tmp_path, resume=True)
    resumed = online.train(raac, cfg, car_env.make, progress=False, checkpoint_dir=tmp_path, checkpoint_every=200,
                           resume=True)
    for (path, x), (_, y) in zip(nn.tree_leaves(full["state"].params), nn.tree_leaves(resumed["state"].params)):
        np.testing.assert_array_equal(x, y, err_msg=path)
    assert resumed["episodes"] == full["episodes"] and resumed["log"] == full["log"]
