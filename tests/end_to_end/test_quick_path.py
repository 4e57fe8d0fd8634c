"""The README's one-minute path runs as written: every command of the ``bash`` block under ``## The one-minute
path``, in a fresh working folder with a fresh cache and one BLAS thread, exits 0 and does what the block says:
the car trains RAAC, D4PG and WCPG (their actors move, their rows differ), the dataset is made, the offline run
writes its results. ``python`` is this test's interpreter (the venv's under ``make test``)."""
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tinyoraac import offline as offline_cli
from tinyoraac.data.generate import QUICK_SIZE, dataset_path
from tinyoraac.envs import car as car_env
from tinyoraac.experiments.car import CarConfig

ROOT = Path(__file__).parents[2]
HEADING = "## The one-minute path"


def one_minute_path() -> list[list[str]]:
    """The commands of the README's one-minute path, each as an argument list (comments dropped)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert HEADING in text.splitlines(), f"README.md has no section {HEADING!r}"
    section = text.split(HEADING + "\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, f"{HEADING} should hold one bash block, it holds {len(blocks)}"
    return [words for line in blocks[0].splitlines() if (words := shlex.split(line, comments=True))]


def _module(words: list[str]) -> str:
    assert words[:2] == ["python", "-m"], f"not a python -m command: {shlex.join(words)}"
    return words[2]


@pytest.mark.long(60)   # seconds on a loaded 2-core machine: car ~11, data ~4, offline ~8
def test_the_one_minute_path_runs_as_written(tmp_path):
    commands = one_minute_path()
    modules = [_module(words) for words in commands]
    assert modules == ["tinyoraac.car", "tinyoraac.data", "tinyoraac.offline"], modules
    work, cache = tmp_path / "work", tmp_path / "cache"
    work.mkdir()
    env = {**os.environ, "TINYORAAC_CACHE": str(cache), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1"}
    outputs, seconds = {}, {}
    for words, module in zip(commands, modules):
        t0 = time.time()
        res = subprocess.run([sys.executable, *words[1:]], cwd=work, env=env, capture_output=True, text=True,
                             timeout=300)
        seconds[module] = round(time.time() - t0, 1)
        assert res.returncode == 0, f"{shlex.join(words)} exited {res.returncode}:\n{res.stderr[-2000:]}"
        outputs[module] = res.stdout
    print("one-minute path, seconds per command:", seconds)

    # the car: three algorithms, each actor trained (a coasting car, a ≡ 0, never leaves rest in MAX_STEPS)
    car = json.loads((work / "runs" / "car" / "results.json").read_text())
    rows = {name: e["per_seed"] for name, e in car["algorithms"].items()}
    assert set(rows) == {"RAAC", "D4PG", "WCPG"} and car["config"]["env_steps"] < CarConfig.env_steps
    for name, per_seed in rows.items():
        for r in per_seed:
            assert r["updates"] > car["config"]["online_defaults"]["actor_delay"], (name, r)  # the actor trained
            assert r["total_steps"] < car_env.MAX_STEPS + 1 and r["mean"] > car_env.MAX_STEPS * car_env.STEP_REWARD, \
                (name, r)                                                                  # ... and drove off
    columns = ("cvar_0.1", "mean", "risky_steps", "total_steps")
    assert len({tuple(r[c] for r in per_seed for c in columns) for per_seed in rows.values()}) > 1, rows
    assert "pipeline check" in outputs["tinyoraac.car"] and "not the paper's numbers" in outputs["tinyoraac.car"]

    # the dataset: the quick size, in a file of its own (not the full dataset's name)
    name = commands[1][commands[1].index("make") + 1]
    made = dataset_path(name, QUICK_SIZE, 0, cache / "datasets")
    assert made.is_file() and made != dataset_path(name, cache=cache / "datasets")
    assert f"{QUICK_SIZE} transitions" in outputs["tinyoraac.data"]

    # the offline run: trained on that dataset for its steps, selected and final policies evaluated, written
    found = list((work / "runs" / "offline").rglob("results.json"))
    assert len(found) == 1, found
    off = json.loads(found[0].read_text())
    assert off["config"]["data_size"] == QUICK_SIZE and off["dataset"]["size"] == QUICK_SIZE
    assert off["config"]["agent"]["steps"] == offline_cli.QUICK_AGENT["steps"] and off["log"] and off["evals"]
    assert all(off[k]["duration"] >= 1 and "cvar_0.1" in off[k] for k in ("selected", "final"))
    assert (found[0].parent / "final.npz").is_file() and (found[0].parent / "selected.npz").is_file()
    assert "pipeline check" in outputs["tinyoraac.offline"]


def test_quick_options_given_win_and_a_quick_run_has_a_folder_of_its_own(tmp_path, monkeypatch):
    from tinyoraac.data import cli as data_cli
    monkeypatch.chdir(tmp_path)
    cfg, out, _ = offline_cli.setup(["--dataset", "hopper-medium", "--quick"])
    assert (cfg.agent.steps, cfg.agent.eval_every, cfg.data_size) == (offline_cli.QUICK_AGENT["steps"],
                                                                      cfg.agent.steps // 3, QUICK_SIZE)
    assert out.name == f"seed{cfg.seed}-quick"                      # never the folder of a full run
    full_cfg, full_out, _ = offline_cli.setup(["--dataset", "hopper-medium"])
    assert full_out == out.with_name(f"seed{cfg.seed}") and full_cfg.data_size > QUICK_SIZE
    cfg, _, _ = offline_cli.setup(["--dataset", "hopper-medium", "--quick", "--steps", "600", "--data-size", "5000",
                                   "--final-episodes", "2", "--out", str(tmp_path / "mine")])
    assert (cfg.agent.steps, cfg.agent.eval_every, cfg.data_size, cfg.final_episodes) == (600, 200, 5000, 2)
    seen = []
    monkeypatch.setattr(data_cli, "_run", lambda a, opts, names, out: seen.append(opts.data_size))
    for argv in (["make", "hopper-medium", "--quick"], ["make", "hopper-medium", "--quick", "--data-size", "3000"],
                 ["make", "hopper-medium"]):
        assert data_cli.main(argv) == 0
    assert seen == [QUICK_SIZE, 3000, data_cli.DEFAULT_SIZE]
