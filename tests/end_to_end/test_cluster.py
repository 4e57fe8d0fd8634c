"""The sweep on a real Dask cluster started here (a scheduler and two workers on 127.0.0.1): a worker killed in the
middle of a run loses nothing, the results are the local pool's bit for bit; and the command's cluster errors are
one line, before any work. CI installs Dask with ``.[dev]``; without it these tests are skipped."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

for _module in ("distributed", "threadpoolctl"):
    pytest.importorskip(_module, reason=f"needs {_module}: pip install 'tinyoraac[cluster]' (CI installs it)")

from tinyoraac import data  # noqa: E402
from tinyoraac import table as command  # noqa: E402
from tinyoraac.experiments import cluster, table  # noqa: E402

from conftest import sweep_of  # tests/conftest.py

ROOT = Path(__file__).resolve().parents[2]
BLAS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
# Two short runs (a few seconds each on one core), with a checkpoint every 50 of their 600 steps.
TINY = dict(steps=600, eval_every=200, eval_episodes=1, final_episodes=2, data_size=2000,
            agent={"batch_size": 16, "vae_hidden": [16, 16], "critic_width": 16})
ROWS = ["O-RAAC_0.1", "O-D4PG"]
# The same sweep as the command's options.
OPTIONS = ["--datasets", "hopper-medium", "--rows", *ROWS, "--seeds", "0", "--checkpoint-every", "50", "--no-figures",
           "--no-share-critic-first",   # each run its own critic-first phase: a worker is killed in one of them
           *[x for k, v in TINY.items() if k != "agent" for x in (f"--{k.replace('_', '-')}", str(v))],
           *[x for k, v in TINY["agent"].items() for x in ("--set", f"{k}={json.dumps(v)}")]]


def environment(one_blas_thread: bool = True) -> dict:
    """This process's environment (its private cache), this checkout first on the path; BLAS pinned or not."""
    env = {k: v for k, v in os.environ.items() if one_blas_thread or k not in BLAS}
    env.update(PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]),
               TINYORAAC_QUIET="1", **({k: "1" for k in BLAS} if one_blas_thread else {}))
    return env


@pytest.fixture
def local_cluster(tmp_path):
    """``(client, address, {worker address: its process})``: ``dask scheduler`` and two ``dask worker`` processes
    (one thread each, no nanny, so a worker's process is the worker). Worker A starts with one BLAS thread, as
    docs/cluster.md says; worker B with the machine's default, which the runs must pin to one themselves."""
    procs, client = [], None
    logs = tmp_path / "cluster-logs"
    logs.mkdir()

    def start(name, module, *args, env):
        log = open(logs / f"{name}.log", "w")
        procs.append(subprocess.Popen([sys.executable, "-m", f"distributed.cli.{module}", *args], env=env,
                                      stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path))
        log.close()
        return procs[-1]
    try:
        file = tmp_path / "scheduler.json"
        start("scheduler", "dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
              "--scheduler-file", str(file), env=environment())
        worker = ["--scheduler-file", str(file), "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1",
                  "--no-nanny", "--no-dashboard", "--local-directory", str(tmp_path / "scratch")]
        a = start("worker-a", "dask_worker", *worker, env=environment())
        b = start("worker-b", "dask_worker", *worker, env=environment(one_blas_thread=False))
        client = cluster.connect(scheduler_file=file, timeout=60)
        client.wait_for_workers(2, timeout=60)
        by_pid = {pid: addr for addr, pid in client.run(os.getpid).items()}
        client.run(__import__, "tinyoraac.experiments.table")  # import the package before the runs start
        yield client, client.scheduler.address, {by_pid[a.pid]: a, by_pid[b.pid]: b}
    finally:
        if client is not None:
            client.close()
        for p in reversed(procs):  # the workers first: one closing while its scheduler goes can hang
            if p.poll() is None:
                p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def same_results(a: Path, b: Path) -> None:
    """The two runs' results.json (but the wall time) and parameter files are identical."""
    ra, rb = (json.loads((f / "results.json").read_text()) for f in (a, b))
    assert ra.pop("runtime_s") > 0 and rb.pop("runtime_s") > 0
    assert ra == rb, a
    for name in ("selected.npz", "final.npz"):
        pa, pb = np.load(a / name), np.load(b / name)
        assert sorted(pa) == sorted(pb) and all(np.array_equal(pa[k], pb[k]) for k in pa), (a, name)


def test_a_worker_killed_mid_run_loses_nothing_and_the_results_are_the_local_ones(local_cluster, tmp_path):
    client, address, workers = local_cluster
    (addr_a, proc_a), (addr_b, _) = workers.items()
    assert client.run(cluster.blas_threads)[addr_a] == 1   # B: the machine's default (2 threads on 2 cores)
    data.load("hopper-medium", size=TINY["data_size"], verbose=False)  # into the cache the workers read too

    local = table.make_jobs(["hopper-medium"], ROWS, 1, tmp_path / "local", **sweep_of(**TINY))
    table.sweep(local, workers=2, checkpoint_every=50, log=lambda *_: None)   # the local pool: the reference

    out = tmp_path / "dask"
    cmd = [sys.executable, "-m", "tinyoraac.table", "--executor", "dask", "--address", address, "--out", str(out),
           *OPTIONS]
    sweep = subprocess.Popen(cmd, env=environment(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    folders = [folder for _, _, folder in table.make_jobs(["hopper-medium"], ROWS, 1, out, **sweep_of(**TINY))]
    try:
        deadline = time.monotonic() + 120
        # Both runs under way (each worker has one thread, so each is on its own worker): kill worker A.
        while not all((f / "checkpoint.npz").exists() for f in folders):
            assert sweep.poll() is None and time.monotonic() < deadline, sweep.communicate()
            time.sleep(0.02)
        assert not any((f / "results.json").exists() for f in folders), "a run ended before both had started"
        os.kill(proc_a.pid, signal.SIGKILL)
        proc_a.wait(timeout=10)
        stdout, stderr = sweep.communicate(timeout=120)
    finally:
        if sweep.poll() is None:
            sweep.kill()
            sweep.communicate()
    assert sweep.returncode == 0, stderr
    assert "2 runs: 0 already done, 2 to run on the Dask cluster" in stdout
    resumed = [line for line in stdout.splitlines() if "resumed from its checkpoint at step" in line]
    assert len(resumed) == 1, stdout          # A's run went on from its checkpoint on B; B's own run was not stopped
    for mine, theirs in zip(folders, (f for _, _, f in local)):
        same_results(mine, theirs)
    rows = json.loads((out / "table.json").read_text())["datasets"]["hopper-medium"]["algorithms"]
    assert set(rows) == {table.row_key(r, c) for r, c, _ in local}
    assert list(client.run(cluster.blas_threads).values()) == [1]            # B pinned itself to one thread

    lines = []                                                                # again: everything is done
    table.sweep(table.make_jobs(["hopper-medium"], ROWS, 1, out, **sweep_of(**TINY)), executor=cluster.DaskExecutor(client),
                log=lines.append)
    assert lines == [f"2 runs: 2 already done, 0 to run on the Dask cluster at {address} (1 workers now)"]


# ------------------------------------------------------------------------------------------ errors, before work
def run_command(capsys, *args) -> tuple[int, str]:
    code = command.main(["--datasets", "hopper-medium", "--rows", "Behavior", "--seeds", "1", *args])
    return code, capsys.readouterr().err


def test_the_cluster_options_need_each_other(capsys, tmp_path):
    code, err = run_command(capsys, "--executor", "dask", "--out", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and "--address tcp://HOST:PORT" in err and "--scheduler-file" in err
    code, err = run_command(capsys, "--address", "tcp://127.0.0.1:8786", "--out", str(tmp_path))
    assert code == 2 and err == "python -m tinyoraac.table: error: --address and --scheduler-file are for --executor dask\n"
    assert not any(tmp_path.iterdir())                                      # nothing was made


def test_without_dask_the_error_names_the_install(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)                   # import distributed: ImportError
    code, err = run_command(capsys, "--executor", "dask", "--address", "tcp://127.0.0.1:8786", "--out", str(tmp_path))
    assert code == 2 and err.count("\n") == 1 and "pip install 'tinyoraac[cluster]'" in err


def test_an_unreachable_scheduler_is_a_one_line_error_within_the_timeout(tmp_path):
    with socket.socket() as s:                                              # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-m", "tinyoraac.table", "--executor", "dask", "--address",
                          f"tcp://127.0.0.1:{port}", "--connect-timeout", "1", "--rows", "Behavior", "--out",
                          str(tmp_path / "t")], capture_output=True, text=True, env=environment(), timeout=60)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert out.stderr.strip().splitlines() == [f"python -m tinyoraac.table: error: cannot reach a Dask scheduler at tcp://127.0.0.1:{port} "
                                               "within 1 s: is `dask scheduler` running there, and the port open? "
                                               "(docs/cluster.md)"]
    assert time.monotonic() - t0 < 30 and not (tmp_path / "t").exists()


def test_connect_refuses_a_bad_address_and_a_missing_scheduler_file(tmp_path):
    with pytest.raises(cluster.ClusterError, match="expected tcp://HOST:PORT"):
        cluster.connect("nonsense")
    with pytest.raises(cluster.ClusterError, match="not both"):
        cluster.connect("tcp://127.0.0.1:8786", tmp_path / "s.json")
    t0 = time.monotonic()
    with pytest.raises(cluster.ClusterError, match="dask scheduler --scheduler-file"):
        cluster.connect(scheduler_file=tmp_path / "s.json", timeout=0.5)
    assert time.monotonic() - t0 < 5


def test_a_run_whose_workers_kept_dying_is_one_line_that_says_what_to_do():
    from types import SimpleNamespace
    from distributed.scheduler import KilledWorker
    message = cluster.failure(KilledWorker("_on_worker-1", SimpleNamespace(address="tcp://10.0.0.7:4000"), 3))
    assert "\n" not in message and "tcp://10.0.0.7:4000" in message and "run the command again" in message
    assert cluster.failure(ValueError("a bug")) is None                     # anything else keeps its traceback
