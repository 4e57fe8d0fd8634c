"""Interrupted and diverged runs, from the command line (part of the reliability catalogue, docs/reliability.md).

A run killed (SIGKILL) at a random step and then ``--resume``d ends with the same parameters as an uninterrupted
run; Ctrl-C saves and says how to resume; in a sweep, Ctrl-C (to one worker or to all its processes) stops every
running job, starts no other, and the same command then ends as if never interrupted; a killed sweep leaves no worker
running; a diverged run stops in one line, without a traceback; the same seed gives the same results across processes
and across sweep worker counts. The same faults inside one process: ``tests/components/test_checkpoints_and_files.py``.
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tinyoraac import nn
from tinyoraac.experiments import table
from tinyoraac.training import checkpoint

from conftest import cli_env, sweep_of  # tests/conftest.py


TINY_AGENT = ["--set", "batch_size=32", "--set", "vae_hidden=[16, 16]", "--set", "actor_hidden=[16]",
              "--set", "critic_width=16", "--set", "log_every=10"]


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


def _finished(cmd_of, hopper_cache, tmp_path_factory, name: str):
    """The folder of a command ``cmd_of(folder)`` run to its end."""
    out = tmp_path_factory.mktemp(name)
    done = subprocess.run(cmd_of(out), env=cli_env(hopper_cache), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def uninterrupted(hopper_cache, tmp_path_factory):
    return _finished(_offline_cmd, hopper_cache, tmp_path_factory, "full")


def test_sigkill_then_resume_gives_exactly_the_uninterrupted_parameters(hopper_cache, uninterrupted, tmp_path):
    kill_after = int(np.random.default_rng().integers(20, 130))    # a random step, as a laptop dies anywhere
    proc = subprocess.Popen(_offline_cmd(tmp_path), env=cli_env(hopper_cache), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.time()
    while _saved_step(tmp_path) < kill_after and proc.poll() is None and time.time() - t0 < 300:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "results.json").exists(), "the run finished before it could be killed"
    resumed = subprocess.run([sys.executable, "-m", "tinyoraac.offline", "--out", str(tmp_path), "--resume"],
                             env=cli_env(hopper_cache), capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert _same_params(tmp_path, uninterrupted), f"killed after step ≥ {kill_after}"
    a = json.loads((tmp_path / "results.json").read_text())
    b = json.loads((uninterrupted / "results.json").read_text())
    assert a["evals"] == b["evals"] and a["selected"] == b["selected"] and a["final"] == b["final"]


def test_ctrl_c_saves_a_checkpoint_and_says_how_to_resume(hopper_cache, uninterrupted, tmp_path):
    proc = subprocess.Popen(_offline_cmd(tmp_path), env=cli_env(hopper_cache), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while _saved_step(tmp_path) < 30 and proc.poll() is None and time.time() - t0 < 300:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert f"saved to {tmp_path}; continue with the same command and --resume" in err and "Traceback" not in err
    resumed = subprocess.run([sys.executable, "-m", "tinyoraac.offline", "--out", str(tmp_path), "--resume"],
                             env=cli_env(hopper_cache), capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0 and _same_params(tmp_path, uninterrupted)


def test_offline_cli_reports_divergence_without_a_traceback(hopper_cache, tmp_path):
    out = subprocess.run(_offline_cmd(tmp_path, steps=20, extra=["--set", "reward_scale=1e38"]),
                         env=cli_env(hopper_cache), capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "diverged" in out.stderr and "Traceback" not in out.stderr


def test_same_seed_same_results_across_processes_and_worker_counts(hopper_cache, tmp_path, monkeypatch):
    monkeypatch.setenv("TINYORAAC_CACHE", str(hopper_cache))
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
def test_killing_the_sweep_stops_its_workers(hopper_cache, tmp_path):
    cmd = [sys.executable, "-m", "tinyoraac.table", "--datasets", "hopper-medium", "--rows", "O-RAAC_0.1",
           "--seeds", "0", "1", "--steps", "100000", "--data-size", "20000", "--workers", "2", "--no-figures",
           "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=cli_env(hopper_cache), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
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
         "--workers", "2", "--checkpoint-every", "100000", "--no-figures", *TINY_AGENT,
         "--no-share-critic-first"]   # three runs at once from the start (test_critic_first.py tests the phase)


def _sweep_cmd(out):
    return [sys.executable, "-m", "tinyoraac.table", *SWEEP, "--out", str(out)]


@pytest.fixture(scope="module")
def uninterrupted_sweep(hopper_cache, tmp_path_factory):
    return _finished(_sweep_cmd, hopper_cache, tmp_path_factory, "sweep")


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
def test_ctrl_c_stops_the_whole_sweep_which_then_resumes_exactly(hopper_cache, uninterrupted_sweep, tmp_path, whom):
    """SIGINT to one worker of a sweep started in the background (SIGINT ignored, as ``nohup ... &`` does), or to
    all its processes (a terminal's Ctrl-C): each running job saves a checkpoint and stops (no second SIGINT that
    would abort it), the queued one never starts, the command exits 130 at once; run again, it ends as if never
    interrupted."""
    ignore = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if whom == "one worker" else None
    proc = subprocess.Popen(_sweep_cmd(tmp_path), env=cli_env(hopper_cache), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=ignore)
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
    again = subprocess.run(_sweep_cmd(tmp_path), env=cli_env(hopper_cache), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and again.stdout.count("resumed from its checkpoint") == 2, again.stderr
    done = sorted(f.relative_to(uninterrupted_sweep) for f in uninterrupted_sweep.glob("**/results.json"))
    assert len(done) == 3 and sorted(f.relative_to(tmp_path) for f in tmp_path.glob("**/results.json")) == done
    for name in done:
        a, b = (json.loads((out / name).read_text()) for out in (tmp_path, uninterrupted_sweep))
        assert a.pop("runtime_s") >= 0 and b.pop("runtime_s") >= 0 and a == b, name
